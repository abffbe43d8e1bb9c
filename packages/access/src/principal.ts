/** Who is asking: a user (session cookie or API token), a share link, or nobody. */
export interface UserInfo {
  id: string;
  username: string;
  displayName: string;
  role: 'user' | 'admin';
}

export interface ShareLinkInfo {
  id: string;
  workspaceId: string;
  scope: 'view' | 'edit';
  /** The user who made the link: a link never grants more than this user has. */
  createdBy: string;
}

export interface Principal {
  user: UserInfo | null;
  /** A share link presented with the request (header `X-Vantage-Share`), when valid. */
  link: ShareLinkInfo | null;
  /** How the user was authenticated; CSRF checks apply to 'session' only. */
  via: 'session' | 'token' | 'anonymous';
  /** The session's CSRF token (via === 'session'). */
  csrf?: string;
}

export const ANONYMOUS: Principal = { user: null, link: null, via: 'anonymous' };
