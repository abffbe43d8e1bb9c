/**
 * The top bar: Vantage (on phones it folds the bar away), Library, the workspace shown, Upload, Processes,
 * Share, the Globe / 3D switch and Panorama (the phone viewer at this camera), and the user menu (sign in /
 * change password / users / sign out).
 */
import { VIEWER_STYLE_PARAMS } from '@vantage/panorama/names';
import { compassLook, formatLink, thinUrl } from '../panorama/link.ts';
import { formatView } from '../state.ts';
import type { Viewer } from '../viewer.ts';
import { changePasswordDialog, signInDialog } from './account.ts';
import { toast } from './dialog.ts';
import { button, h } from './dom.ts';
import { processesDialog } from './processes.ts';
import { isAdmin, onSessionChange, session, signOut } from './session.ts';
import { shareDialog } from './share.ts';
import type { AppContext } from './types.ts';
import { uploadDialog } from './upload.ts';
import { onUploadsChange, uploadJobs } from './uploader.ts';
import { usersDialog } from './users.ts';

/**
 * The phone viewer (/thin) where the viewer's camera is: its position (real coordinates), the compass heading
 * (clockwise from +y) and pitch it looks along, its vertical field of view, and the style parameters the
 * panorama API shares with the viewer's hash (VIEWER_STYLE_PARAMS, as `formatView` writes them).
 */
export function panoramaHref(viewer: Viewer): string {
  const v = viewer.view, { position: p, target: t } = viewer.getCamera();
  const look = compassLook([t[0] - p[0], t[1] - p[1], t[2] - p[2]]);
  const hash = new URLSearchParams(formatView(v).slice(1)), style: Record<string, string> = {};
  for (const k of VIEWER_STYLE_PARAMS) { const s = hash.get(k); if (s !== null) style[k] = s; }
  return thinUrl(formatLink(
    { ds: v.ds ? v.ds.split(',') : [], ws: v.ws, share: v.share, pos: p, heading: look.heading, style },
    { pitch: look.pitch, fov: viewer.camera.fov },
  ));
}

export function buildTopBar(ctx: AppContext): () => void {
  const bar = h('header', { className: 'vt-topbar', id: 'topbar' });
  const brand = button('Vantage', () => brand.setAttribute('aria-expanded', String(bar.classList.toggle('open'))), { className: 'vt-brand', id: 'brand', title: 'Show / hide the menu' });
  brand.setAttribute('aria-controls', 'topbar-items');
  brand.setAttribute('aria-expanded', 'false');
  const items = h('nav', { className: 'vt-items', id: 'topbar-items' });
  items.setAttribute('aria-label', 'Main');
  bar.append(brand, items);
  ctx.root.append(bar);

  const menu = h('div', { className: 'vt-menu', id: 'user-menu', hidden: true });
  menu.setAttribute('role', 'menu');
  const closeMenu = () => { menu.hidden = true; userBtn.setAttribute('aria-expanded', 'false'); };
  const userBtn = button('', () => {
    if (!session.user) return signInDialog();
    menu.hidden = !menu.hidden;
    userBtn.setAttribute('aria-expanded', String(!menu.hidden));
    if (!menu.hidden) menu.querySelector('button')?.focus();
  }, { id: 'user-button' });
  menu.addEventListener('keydown', (e) => { if (e.key === 'Escape') { closeMenu(); userBtn.focus(); } });
  document.addEventListener('mousedown', (e) => { if (!menu.hidden && !menu.contains(e.target as Node) && e.target !== userBtn) closeMenu(); });

  const item = (text: string, id: string, run: () => void) => {
    const b = button(text, () => { closeMenu(); run(); }, { id, className: 'vt-menu-item' });
    b.setAttribute('role', 'menuitem');
    return b;
  };

  // The upload button says how far the uploads are while its dialog is closed (they go on meanwhile).
  const uploadBtn = button('Upload', () => uploadDialog(ctx), { id: 'nav-upload' });
  onUploadsChange(() => {
    const busy = uploadJobs().filter((j) => ['waiting', 'uploading', 'offline', 'processing'].includes(j.phase));
    const bytes = busy.reduce((s, j) => s + (j.phase === 'processing' ? 0 : j.file.size), 0);
    const sent = busy.reduce((s, j) => s + (j.phase === 'processing' ? 0 : j.sent), 0);
    uploadBtn.textContent = !busy.length ? 'Upload' : bytes > sent ? `Upload ${Math.floor((100 * sent) / bytes)} %` : 'Upload (ingesting)';
  });
  const libraryLink = h('a', { href: '#library', textContent: 'Library', id: 'nav-library' });
  // The href follows the view: when the camera moves or the hash changes, and before a click or a copy.
  const panoramaLink = h('a', { textContent: 'Panorama', id: 'nav-panorama', title: 'Open this view in the phone viewer (server-rendered panoramas)' });
  const followView = () => { if (ctx.dataset()) panoramaLink.href = panoramaHref(ctx.viewer); };
  ctx.viewer.onCamera(followView);
  addEventListener('hashchange', followView);
  for (const e of ['pointerenter', 'pointerdown', 'focus', 'contextmenu']) panoramaLink.addEventListener(e, followView);
  libraryLink.onclick = (e) => { e.preventDefault(); bar.classList.remove('open'); ctx.showLibrary(); };

  const render = () => {
    const u = session.user;
    brand.setAttribute('aria-expanded', String(bar.classList.contains('open')));
    const ws = ctx.workspace;
    const ds = ctx.dataset();
    const owner = !!u && !!ws && (ws.ownerId === u.id || isAdmin());
    items.replaceChildren(...[
      libraryLink,
      ws ? h('span', { className: 'vt-ws', id: 'nav-workspace', textContent: ws.name, title: 'the workspace shown' }) : null,
      u ? uploadBtn : null,
      u && ds ? button('Process', () => processesDialog(ctx, ds), { id: 'nav-process', title: 'run a pipeline on this dataset' }) : null,
      owner ? button('Share', () => shareDialog(ctx, ws!), { id: 'nav-share' }) : null,
      ds && ctx.viewSwitch ? ctx.viewSwitch : null,
      ds ? panoramaLink : null,
      h('span', { className: 'vt-user' }, userBtn, menu),
    ].filter((x): x is HTMLElement => !!x));
    followView();
    userBtn.textContent = u ? `${u.displayName || u.username} ▾` : 'Sign in';
    userBtn.setAttribute('aria-haspopup', u ? 'menu' : 'dialog');
    menu.replaceChildren(...(u ? [
      item('Change password', 'menu-password', changePasswordDialog),
      isAdmin() ? item('Users', 'menu-users', usersDialog) : null,
      item('Sign out', 'menu-signout', () => {
        void signOut().then(() => toast('Signed out'), (e: Error) => toast(e.message, 'error'));
      }),
    ].filter((x): x is HTMLButtonElement => !!x) : []));
  };
  onSessionChange(() => { render(); ctx.refresh(); });
  render();
  return render;
}
