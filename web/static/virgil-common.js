// Virgil pages (guide device, wide screen): what both share — the robot from `#robot=<id>`, the camera stream
// drawn into an <img>, a multimedia item rendered from the catalogue, the streams' "connection lost" notice.
// Every string from the API, the robot or the catalogue is written as text, never parsed as HTML.
import { $, api, detail, el, hashParams, stream } from "/static/common.js";

/** The robot of the page: `#robot=<id>` (or `?robot=<id>`); null if none. */
export function robotId() {
  return hashParams().get("robot") || new URLSearchParams(location.search).get("robot") || null;
}

/** No `#robot=` in the address: list the registered robots in `box` as links that open the page on one. */
export async function pickRobot(box) {
  let robots = [];
  try {
    const r = await api("/api/v1/robots");
    if (r.ok) robots = (await r.json()).map((v) => v.id);
  } catch (e) { if (e.name === "AuthError") return; }
  box.replaceChildren(el("h2", robots.length ? "Which robot?" : "No robot is registered yet."));
  for (const id of robots) {
    const a = el("a", id, { href: `#robot=${encodeURIComponent(id)}`, className: "vg-pick-robot", dataset: { robot: id } });
    a.addEventListener("click", () => setTimeout(() => location.reload(), 0));
    box.append(a);
  }
  box.hidden = false;
}

export const V = "/api/v1/virgil";
export const enc = encodeURIComponent;

/**
 * Which streams are live; `el` shows "connection lost" plainly while any is down (after it was up, or when
 * it never came up within 3 s). `onChange(allLive)` is called on every change.
 */
export class Links {
  constructor(lostEl, pillEl, names) {
    this.lostEl = lostEl; this.pillEl = pillEl;
    this.live = Object.fromEntries(names.map((n) => [n, false]));
    this.started = Date.now();
    setTimeout(() => this.show(), 3000);
  }
  set(name, live) { this.live[name] = live; this.show(); }
  show() {
    const down = Object.entries(this.live).filter(([, v]) => !v).map(([k]) => k);
    const all = down.length === 0;
    if (this.pillEl) {
      this.pillEl.textContent = all ? "live" : "offline";
      this.pillEl.className = "pill " + (all ? "pill-on" : "pill-off");
    }
    if (this.lostEl) {
      const show = !all && Date.now() - this.started > 2500;
      this.lostEl.hidden = !show;
      if (show) this.lostEl.textContent = `Connection lost (${down.join(", ")}) — reconnecting…`;
    }
    document.body.dataset.links = all ? "live" : "down";
  }
}

/**
 * Follow the robot's camera WebSocket into `img`: each frame's JPEG as a data: URL; `img.dataset.seq` and
 * `img.dataset.t` carry the frame's sequence number and capture time. `ageEl` shows how old the frame is.
 * Returns the stream (close()).
 */
export function followCamera(rid, img, { ageEl = null, waitEl = null, onState = () => {} } = {}) {
  let last = null;
  function show(frame) {
    if (!frame || !frame.jpeg_b64) return;
    last = frame;
    img.src = `data:image/jpeg;base64,${frame.jpeg_b64}`;
    img.dataset.seq = String(frame.seq);
    img.dataset.t = String(frame.t_unix_s);
    img.hidden = false;
    if (waitEl) waitEl.hidden = true;
    tick();
  }
  function tick() {
    if (!ageEl) return;
    if (!last) { ageEl.textContent = "no frame yet"; return; }
    const age = Math.max(0, Date.now() / 1000 - last.t_unix_s);
    ageEl.textContent = `frame ${last.seq} · ${age < 10 ? age.toFixed(1) : Math.round(age)} s old`;
    ageEl.classList.toggle("vg-age-old", age > 2);
    ageEl.dataset.ageS = age.toFixed(2);
  }
  setInterval(tick, 250);
  return stream(`/api/v1/robots/${enc(rid)}/camera`, {
    onMessage: (m) => { if (m.type === "snapshot" || m.type === "frame") show(m.frame); },
    onState,
    onEnd: (ev) => { if (waitEl) { waitEl.hidden = false; waitEl.textContent = `no camera: ${ev.reason || ev.code}`; } },
  });
}

/** A readable error of a refused request: "HTTP 409 robot_offline: …" from the API's one error body. */
export async function refusal(r) {
  let body = null;
  try { body = await r.json(); } catch (e) { /* not JSON */ }
  const code = body && body.error && body.error.code ? ` ${body.error.code}` : "";
  return `HTTP ${r.status}${code}: ${detail(body) || r.statusText}`;
}

const objectUrls = new Map();   // href -> blob: URL (the media files need the token: fetched, then shown)

/**
 * Render a multimedia item (`{media_id, title, kind, href, url, credit}` as the API sends it) into `box`:
 * an image, a text, or — for what this server does not serve (an outside address, a video) — its title and
 * address as text. Returns a promise; `box.dataset.media` is the item's id once shown.
 */
export async function renderMedia(box, item) {
  box.replaceChildren();
  box.dataset.media = "";
  if (!item) return;
  const title = el("h2", item.title || item.media_id, { className: "media-title" });
  const body = el("div", "", { className: "media-body" });
  box.append(title, body);
  if (item.url || !item.href) {
    body.append(el("p", `This item is at ${item.url || "(no address)"}; it is not served by this server.`));
  } else if (item.kind === "image") {
    let url = objectUrls.get(item.href);
    if (!url) {
      const r = await api(item.href);
      if (!r.ok) throw new Error(`${item.title}: ${await refusal(r)}`);
      url = URL.createObjectURL(await r.blob());
      objectUrls.set(item.href, url);
    }
    body.append(el("img", "", { src: url, alt: item.title || item.media_id, className: "media-img" }));
  } else if (item.kind === "text") {
    const r = await api(item.href);
    if (!r.ok) throw new Error(`${item.title}: ${await refusal(r)}`);
    for (const para of (await r.text()).split(/\n\s*\n/)) {
      if (para.trim()) body.append(el("p", para.trim(), { className: "media-text" }));
    }
  } else {
    body.append(el("p", `A ${item.kind} item (${item.media_id}): shown on the wide screen by its title only.`));
  }
  if (item.credit) box.append(el("p", item.credit, { className: "media-credit" }));
  box.dataset.media = item.media_id;
}

export { $, api, el, stream };
