// CloudNav pages: the one place for the API token, the REST calls and the WebSocket streams.
//
// Token: `#token=...` in the URL is read once, kept in sessionStorage and removed from the address bar (the
// other hash parameters, e.g. #plan= or #version=, stay). It is never written to the console.
// A 401/403 from the API, a WebSocket closed with 4401/4403, or a WebSocket refused before it opened (1006
// without onopen, how a browser sees a refused handshake) whose token the REST API also refuses: the token
// form is shown instead of retrying with a bad token. No external resources.

const KEY = "cloudnav.token";

export const $ = (id) => document.getElementById(id);

// ---------------------------------------------------------------------------------------------- token
function takeTokenFromHash() {
  const h = new URLSearchParams(location.hash.replace(/^#/, ""));
  const t = h.get("token");
  if (t === null) return;
  if (t.trim()) sessionStorage.setItem(KEY, t.trim());
  h.delete("token");
  const rest = h.toString();
  history.replaceState(null, "", location.pathname + location.search + (rest ? `#${rest}` : ""));
}
takeTokenFromHash();
window.addEventListener("hashchange", takeTokenFromHash);   // registered before any page's own listener

/** The stored token, or null. */
export function token() {
  return sessionStorage.getItem(KEY);
}

/** The other parameters of the URL hash (`#plan=...&version=...`); the token is already gone from it. */
export function hashParams() {
  return new URLSearchParams(location.hash.replace(/^#/, ""));
}

let restart = () => {};
let asking = false;

/** Show the token form; `why` says what went wrong (a refused token, or none yet). */
export function askToken(why = "") {
  const form = $("token-form");
  if (!form) return;
  const hint = $("token-hint");
  if (hint) hint.textContent = why || "Enter an API token to connect.";
  form.hidden = false;
  if (!asking) {
    asking = true;
    const input = $("token-input");
    if (input) { input.value = ""; input.focus({ preventScroll: true }); }
  }
}

function onTokenSubmit(e) {
  e.preventDefault();
  const value = $("token-input").value.trim();
  if (!value) return;
  sessionStorage.setItem(KEY, value);
  $("token-input").value = "";
  $("token-form").hidden = true;
  asking = false;
  restart();
}

/** The page's entry point: `start` runs now if a token is stored, and again after a new token is entered. */
export function boot(start) {
  restart = start;
  const form = $("token-form");
  if (form) form.addEventListener("submit", onTokenSubmit);
  if (token()) start();
  else askToken();
}

/** The API refused the token (HTTP 401/403, WebSocket 4401/4403). */
export class AuthError extends Error {
  constructor(status) {
    super(status === 403 ? "this token may not do that" : "the API did not accept the token");
    this.name = "AuthError";
    this.status = status;
  }
}

function refused(status) {
  if (status === 401) sessionStorage.removeItem(KEY);   // unknown or revoked: a new one is needed
  askToken(status === 403
    ? "This token is not allowed to do that: enter a token with more rights."
    : "The API did not accept the token: enter a valid one.");
}

// ----------------------------------------------------------------------------------------------- REST
/** fetch() with the token; 401/403 ask for a new token and throw AuthError. Returns the Response. */
export async function api(path, opts = {}) {
  const r = await fetch(path, { ...opts, headers: { ...(opts.headers || {}), Authorization: `Bearer ${token()}` } });
  if (r.status === 401 || r.status === 403) { refused(r.status); throw new AuthError(r.status); }
  return r;
}

/** api(), and any non-2xx answer is an Error naming the path and the status. */
export async function apiOk(path, opts = {}) {
  const r = await api(path, opts);
  if (!r.ok) throw new Error(`${path}: HTTP ${r.status}`);
  return r;
}

/** GET `path` and parse the JSON body. */
export async function apiJson(path, opts = {}) { return (await apiOk(path, opts)).json(); }

/** GET `path` as a Blob. */
export async function apiBlob(path) { return (await apiOk(path)).blob(); }

/** Save a file fetched with the token (a blob: URL, so nothing but this server is asked). */
export async function download(path, name) {
  const blob = await apiBlob(path);
  const url = URL.createObjectURL(blob);
  const a = document.createElement("a");
  a.href = url; a.download = name; a.click();
  setTimeout(() => URL.revokeObjectURL(url), 5000);
}

/** A readable text of an API error body: `{"error": {code, field, reason, message}}` (older: `detail`). */
export function detail(body) {
  if (!body) return "";
  const e = body.error;
  if (e && typeof e === "object") return [e.field, e.message || e.reason || e.code].filter(Boolean).join(": ");
  if (typeof body.detail === "string") return body.detail;
  if (Array.isArray(body.detail)) return body.detail.map((d) => `${(d.loc || []).slice(1).join(".")}: ${d.msg}`).join("; ");
  return JSON.stringify(body);
}

// ----------------------------------------------------------------------------------------- WebSocket
/**
 * Follow the WebSocket stream at `path` (e.g. "/api/v1/fleet"): JSON messages go to `onMessage`,
 * `onState(true|false)` tells whether it is live. It reconnects with backoff (0.5 s doubling to 10 s) until
 * `close()`; a refused token stops it and shows the token form (boot's `start` then opens a new stream);
 * 4404 (no such resource) or 1008 (bad parameters) stop it and go to `onEnd(closeEvent)`.
 */
export function stream(path, { onMessage, onState = () => {}, onEnd = () => {} }) {
  let ws = null, retry = 0, timer = null, closed = false;

  function later() {
    if (closed) return;
    const delay = Math.min(10000, 500 * 2 ** retry++);
    timer = setTimeout(open, delay);
  }

  async function checkTokenThenRetry() {
    // a WebSocket refused before it opened (1006: a server or proxy that refuses the handshake instead of
    // accepting and closing with 4401) says nothing of why: ask the REST API whether the token is good
    try {
      await api("/api/v1/fleet");
    } catch (e) {
      if (e instanceof AuthError) { closed = true; return; }
    }
    later();
  }

  function open() {
    timer = null;
    if (closed) return;
    const t = token();
    if (!t) { closed = true; askToken(); return; }
    const proto = location.protocol === "https:" ? "wss" : "ws";
    let opened = false;
    const sep = path.includes("?") ? "&" : "?";   // a path may carry its own query (?app=...&robot_id=...)
    ws = new WebSocket(`${proto}://${location.host}${path}${sep}token=${encodeURIComponent(t)}`);
    ws.onopen = () => { opened = true; retry = 0; onState(true); };
    ws.onmessage = (ev) => onMessage(JSON.parse(ev.data));
    ws.onclose = (ev) => {
      onState(false);
      if (closed) return;
      if (ev.code === 4401 || ev.code === 4403) {
        closed = true;
        refused(ev.code === 4403 ? 403 : 401);
        return;
      }
      if (ev.code === 4404 || ev.code === 1008) { closed = true; onEnd(ev); return; }   // no such thing, bad request
      if (!opened) checkTokenThenRetry();
      else later();
    };
  }

  open();
  return {
    close() {
      closed = true;
      clearTimeout(timer);
      if (ws) { ws.onclose = null; ws.close(); onState(false); }
    },
  };
}

/** Show a stream's state in a `.pill` element: "live" or "offline". */
export function showStreamState(el, live) {
  el.textContent = live ? "live" : "offline";
  el.className = "pill " + (live ? "pill-on" : "pill-off");
}

// ------------------------------------------------------------------------------------------- canvas
/**
 * Give `canvas` a backing store of its CSS size times the device pixel ratio (so text and lines stay sharp
 * on a phone); returns the 2D context with a transform in CSS pixels and the size `{w, h}` in CSS pixels.
 * The CSS decides the size (e.g. `width: 100%; aspect-ratio: 3 / 2`).
 */
export function fitCanvas(canvas) {
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  const bw = Math.max(1, Math.round(w * dpr)), bh = Math.max(1, Math.round(h * dpr));
  if (canvas.width !== bw || canvas.height !== bh) { canvas.width = bw; canvas.height = bh; }
  const ctx = canvas.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  return { ctx, w, h };
}

/** An element with text content (never parsed as HTML) and optional attributes. */
export function el(tag, text = "", attrs = {}) {
  const e = document.createElement(tag);
  if (text !== "") e.textContent = text;
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "className") e.className = v;
    else if (k === "dataset") Object.assign(e.dataset, v);
    else e.setAttribute(k, v);
  }
  return e;
}
