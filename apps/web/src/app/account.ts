/** Sign in, change password: dialogs over the session client. */
import { openDialog, toast } from './dialog.ts';
import { field, h } from './dom.ts';
import { ApiError, api, signIn } from './session.ts';

/** The line a failed sign-in shows: wrong credentials and the rate limit in plain words. */
function signInError(e: unknown): Error {
  if (e instanceof ApiError && e.status === 401) return new Error('Wrong username or password.');
  if (e instanceof ApiError && e.status === 429) return new Error(`Too many failed sign-ins: ${e.message.replace(/^.*?; /, '')}.`);
  return e as Error;
}

export function signInDialog(onDone?: () => void): void {
  const user = h('input', { id: 'signin-user', autocomplete: 'username', required: true });
  const pass = h('input', { id: 'signin-password', type: 'password', autocomplete: 'current-password', required: true });
  openDialog({
    title: 'Sign in', id: 'signin-dialog',
    body: h('div', { className: 'vt-form' }, field('Username', user), field('Password', pass)),
    actions: [
      { label: 'Cancel' },
      {
        label: 'Sign in', primary: true, id: 'signin-submit',
        async run() {
          if (!user.value.trim() || !pass.value) throw new Error('Enter your username and password.');
          try {
            const u = await signIn(user.value.trim(), pass.value);
            toast(`Signed in as ${u.displayName || u.username}`);
            onDone?.();
          } catch (e) {
            pass.value = '';
            pass.focus();
            throw signInError(e);
          }
        },
      },
    ],
  });
}

export function changePasswordDialog(): void {
  const current = h('input', { id: 'pw-current', type: 'password', autocomplete: 'current-password' });
  const next = h('input', { id: 'pw-new', type: 'password', autocomplete: 'new-password', minLength: 10 });
  const again = h('input', { id: 'pw-again', type: 'password', autocomplete: 'new-password' });
  openDialog({
    title: 'Change password', id: 'password-dialog',
    body: h('div', { className: 'vt-form' }, field('Current password', current), field('New password', next, 'at least 10 characters'), field('New password again', again),
      h('p', { className: 'vt-note', textContent: 'Your other sessions and your API tokens end; this one goes on.' })),
    actions: [
      { label: 'Cancel' },
      {
        label: 'Change', primary: true, id: 'pw-submit',
        async run() {
          if (next.value.length < 10) throw new Error('The new password needs at least 10 characters.');
          if (next.value !== again.value) throw new Error('The two new passwords differ.');
          try {
            await api('/api/auth/password', { method: 'PUT', body: { current: current.value, password: next.value } });
          } catch (e) {
            if (e instanceof ApiError && e.status === 401) throw new Error('The current password is wrong.');
            throw e;
          }
          toast('Password changed');
        },
      },
    ],
  });
}
