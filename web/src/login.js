/**
 * @module login
 * The login form of a team server: shown when the API answers 401, it posts
 * `{name, password}` to `/api/login` (which sets an HttpOnly session cookie) and reloads the
 * page.  A one-person server (no accounts) never shows it.
 */
import * as api from './api/client.js';

/** @type {HTMLFormElement | null} The form, while it is shown. */
let form = null;

/**
 * Show the login form (once; later calls while it is open do nothing).
 * @param {string} [message]  Why (default: "Log in to the team server").
 */
export function showLogin(message = 'Log in to the team server') {
  if (form || typeof document === 'undefined') {
    return;
  }
  const f = document.createElement('form');
  f.id = 'login';
  f.setAttribute('role', 'dialog');
  f.setAttribute('aria-label', 'Log in');
  f.style.cssText = 'position:fixed;inset:0;margin:auto;width:18rem;height:fit-content;' +
    'padding:1rem;background:#fff;border:1px solid #888;border-radius:6px;z-index:10000;' +
    'font:14px sans-serif;display:flex;flex-direction:column;gap:0.5rem;' +
    'box-shadow:0 4px 24px rgba(0,0,0,0.35)';
  const title = document.createElement('strong');
  title.textContent = message;
  const name = document.createElement('input');
  name.name = 'name';
  name.placeholder = 'Name';
  name.autocomplete = 'username';
  name.required = true;
  const password = document.createElement('input');
  password.name = 'password';
  password.type = 'password';
  password.placeholder = 'Password';
  password.autocomplete = 'current-password';
  password.required = true;
  const error = document.createElement('div');
  error.className = 'login-error';
  error.style.color = '#b00';
  const submit = document.createElement('button');
  submit.type = 'submit';
  submit.textContent = 'Log in';
  f.append(title, name, password, error, submit);
  f.addEventListener('submit', (ev) => {
    ev.preventDefault();
    submit.disabled = true;
    error.textContent = '';
    api.login(name.value, password.value).then(() => {
      window.location.reload();
    }, (/** @type {Error} */ err) => {
      error.textContent = err.message;
      submit.disabled = false;
      password.select();
    });
  });
  document.body.append(f);
  form = f;
  name.focus();
}

/** Log out and show the form again. */
export async function logOut() {
  await api.logout();
  showLogin('Logged out');
}
