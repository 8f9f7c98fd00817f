// Courier apps (thesis §9.2): what the kiosk, the receiver's phone and the robot's tablet share.
//
// The apps show only what the API says: the channel /api/v1/courier/channel?app=... sends a snapshot, then
// one message per service event with the visit and robot it concerns as they are after it (common.js'
// stream() reconnects by itself; each reconnection starts with a fresh snapshot). The API's one error body
// ({"error": {code, field, reason, message}}) is shown next to the field it names.

import { $, api, detail, el, stream } from "./common.js";
import { courierShell } from "./shell.js";

courierShell();   // the three apps' token form and #conn, before any page script looks them up

export const VISIT_TERMINAL = new Set(["accepted", "declined", "no_answer", "arrived", "cancelled", "failed"]);

/** Words for the robot service's states (Fig. 9.7), for people. */
export const ROBOT_STATE = {
  docked: "at its dock", going_to_ready: "on its way to the reception", ready: "waiting at the reception",
  escorting: "escorting the visitor", paused: "paused", arrived: "arrived at the office",
  returning: "returning to its dock", docking: "docking", recovery: "finding its way again",
  blocked: "blocked: it needs help", unavailable: "unavailable",
};

/** Why a robot is not available, for people. */
export const UNAVAILABLE = {
  battery: "its battery is low (charging)", link: "its connection to the cloud is lost or too slow",
  busy: "it is busy with another visitor", blocked: "it is blocked and needs an operator",
  operator_hold: "an operator is holding it",
};

/**
 * The server's clock minus this browser's (s), from the snapshot's `t_unix_s`: the time-outs count down
 * against the server's deadlines, whatever this device's clock says.
 */
let clockOffsetS = 0;
export function serverNow() { return Date.now() / 1000 + clockOffsetS; }

/**
 * Follow the Courier channel of `app` (with `params`, e.g. {receiver_id}): `onSnapshot(msg)` then
 * `onEvent(msg)` for every event, `onState(live)` when it connects or drops; the connection banner `#conn`
 * says plainly when it is lost (and `body[data-live]` is "1" only while connected).
 */
export function channel(app, params, { onSnapshot, onEvent, onEnd, onState }) {
  const q = new URLSearchParams({ app, ...params });
  let everLive = false;
  const s = stream(`/api/v1/courier/channel?${q}`, {
    onMessage(msg) {
      if (msg.type === "snapshot") {
        if (typeof msg.t_unix_s === "number") clockOffsetS = msg.t_unix_s - Date.now() / 1000;
        onSnapshot(msg);
      } else if (msg.type === "event") {
        onEvent(msg);
      }
    },
    onState(live) {
      if (live) everLive = true;
      showConnection(live, everLive);
      if (onState) onState(live);
    },
    onEnd(ev) {
      showConnection(false, everLive, ev.reason || `closed (${ev.code})`);
      if (onEnd) onEnd(ev);
    },
  });
  return s;
}

/** The connection banner: hidden while live, "Connection lost" (or why it ended) otherwise. */
export function showConnection(live, everLive, ended = "") {
  const c = $("conn");
  if (!c) return;
  document.body.dataset.live = live ? "1" : "0";
  c.hidden = live;
  c.textContent = ended
    ? `Not connected: ${ended}`
    : everLive ? "Connection lost — reconnecting…" : "Connecting to the service…";
}

/**
 * Put the API's error body next to the field it names: `fields` maps an error `field` to the element that
 * shows it (`aria-describedby` of its input points there); anything else goes to `fallback`. `words` may put
 * an error `code` in people's words (a kiosk visitor needs no API path); else the API's reason is shown.
 * Returns the field it was shown at (or null).
 */
export function showError(body, fields, fallback, words = {}) {
  for (const box of Object.values(fields)) { box.textContent = ""; box.hidden = true; }
  if (fallback) { fallback.textContent = ""; fallback.hidden = true; }
  if (!body) return null;
  const e = body.error || {};
  const box = (e.field && fields[e.field]) || fallback;
  if (!box) return null;
  box.textContent = words[e.code] || (box === fallback ? detail(body) : (e.reason || e.message || e.code || detail(body)));
  box.hidden = false;
  box.dataset.code = e.code || "";
  return box === fallback ? null : e.field;
}

/** Clear what showError wrote. */
export function clearErrors(fields, fallback) { showError(null, fields, fallback); }

/** POST `path` with a JSON body; `{ok, status, body}` (the body parsed when it is JSON). */
export async function post(path, body) {
  const opts = { method: "POST" };
  if (body !== undefined) { opts.headers = { "Content-Type": "application/json" }; opts.body = JSON.stringify(body); }
  const r = await api(path, opts);
  let parsed = null;
  try { parsed = await r.json(); } catch { parsed = null; }
  return { ok: r.ok, status: r.status, body: parsed };
}

/**
 * A countdown to `deadline` (server time, s) in `box`: a bar and "N s left"; `onZero` when it reaches 0.
 * Returns a function that stops it.
 */
export function countdown(box, deadline, totalS, onZero) {
  box.replaceChildren();
  const bar = el("div", "", { className: "cd-bar", role: "progressbar", "aria-valuemin": "0",
                                 "aria-valuemax": String(Math.round(totalS)), "aria-label": "time left" });
  const fill = el("div", "", { className: "cd-fill" });
  bar.append(fill);
  const text = el("span", "", { className: "cd-text" });
  box.append(bar, text);
  let done = false;
  function tick() {
    const left = Math.min(totalS, Math.max(0, deadline - serverNow()));   // the clock offset is an estimate
    const share = totalS > 0 ? Math.min(1, left / totalS) : 0;
    fill.style.width = `${(share * 100).toFixed(1)}%`;   // CSSOM, allowed by the CSP (no inline style attribute)
    bar.setAttribute("aria-valuenow", String(Math.ceil(left)));
    const m = Math.floor(Math.ceil(left) / 60), s = Math.ceil(left) % 60;
    text.textContent = left > 0 ? (m ? `${m} min ${String(s).padStart(2, "0")} s left` : `${s} s left`) : "time is up";
    box.dataset.left = String(Math.ceil(left));
    if (left <= 0 && !done) { done = true; if (onZero) onZero(); }
  }
  tick();
  const t = setInterval(tick, 250);
  return () => clearInterval(t);
}

/** Case- and accent-insensitive text for searching names and offices. */
export function fold(s) {
  return String(s || "").normalize("NFD").replace(/[\u0300-\u036f]/g, "").toLowerCase();
}

/** A searchable list of people as big buttons: `onPick(person)`; returns {render(filter)}. */
export function peopleList(list, people, onPick) {
  function render(filter = "") {
    const f = fold(filter.trim());
    const shown = people.filter((p) => !f || fold(p.name).includes(f) || fold(p.office).includes(f));
    list.replaceChildren(...shown.map((p) => {
      const b = el("button", "", { type: "button", className: "person", dataset: { person: p.id },
                                   "aria-label": `${p.name}, ${p.office}` });
      b.append(el("span", p.name, { className: "person-name" }), el("span", p.office, { className: "person-office" }));
      b.addEventListener("click", () => onPick(p));
      return el("li", "", {}).appendChild(b).parentNode;
    }));
    if (!shown.length) list.append(el("li", "No one matches — try part of the name or the room.", { className: "empty" }));
    list.dataset.count = String(shown.length);
  }
  render();
  return { render };
}
