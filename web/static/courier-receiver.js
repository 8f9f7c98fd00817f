// The receiver's phone (thesis §9.2.1, "Receiver App"): who you are (from the directory, or #receiver=<id>),
// a notification for each visitor with Accept / Decline and the time-out counting down, the visit's progress
// (robot on its way, escorting, arrived) with what the robot serving it does (its `robot.*` events), and the
// help requests (`visit.help`: the robot cannot reach the office, it is blocked or lost its connection, and
// the visitor needs you). Everything shown comes from the channel's snapshot and events.

import { $, apiJson, boot, el, hashParams } from "./common.js";
import { ROBOT_STATE, VISIT_TERMINAL, channel, countdown, peopleList, post, serverNow } from "./courier.js";

const KEEP_ENDED_S = 180;   // an ended visit stays on screen this long
const st = { me: null, people: [], visits: new Map(), robots: new Map(), alerts: [], stream: null, stops: [] };

const STATE_TEXT = {
  registered: "is at the reception", awaiting_receiver: "is at the reception and asks for you",
  accepted: "is coming to you on their own", waiting_for_robot: "is waiting at the reception for the robot",
  escorting: "is following the robot to your office", arrived: "has arrived at your office",
  declined: "was told you are not available", no_answer: "was told you are not available (no answer in time)",
  cancelled: "no longer waits: the visit was cancelled", failed: "could not be brought by the robot",
};

// ---------------------------------------------------------------------------------------- who am I
function receiverId() { return hashParams().get("receiver"); }

async function showPicker(why = "") {
  $("pick").hidden = false; $("inbox").hidden = true; $("change-me").hidden = true;
  $("me").textContent = "";
  $("pick-error").hidden = !why; $("pick-error").textContent = why;
  try {
    const d = await apiJson("/api/v1/courier/directory");
    st.people = d.people || [];
    const list = peopleList($("me-list"), st.people, (p) => setMe(p.id));
    $("me-search").oninput = () => list.render($("me-search").value);
  } catch (e) {
    if (e.name !== "AuthError") { $("pick-error").hidden = false; $("pick-error").textContent = `The directory could not be read: ${e.message || e}`; }
  }
}

function setMe(id) {
  const h = hashParams();
  h.set("receiver", id);
  history.replaceState(null, "", `${location.pathname}${location.search}#${h}`);
  start();
}

// -------------------------------------------------------------------------------------------- render
const ENDED = { declined: "declined", no_answer: "no answer", cancelled: "cancelled", failed: "failed" };

function progress(v) {
  if (ENDED[v.state]) {   // it ended before the office: asked, then how it ended
    const ol = el("ol", "", { className: "progress", "aria-label": "progress of the visit" });
    ol.append(el("li", "asked", { className: "done" }), el("li", ENDED[v.state], { className: "bad" }));
    return ol;
  }
  const steps = v.alone
    ? [["asked", "asked"], ["accepted", "accepted"]]
    : [["asked", "asked"], ["waiting_for_robot", v.robot_id ? "robot on its way" : "waiting for a robot"],
       ["escorting", "escorting"], ["arrived", "arrived"]];
  const order = v.alone ? ["awaiting_receiver", "accepted"] : ["awaiting_receiver", "waiting_for_robot", "escorting", "arrived"];
  const at = Math.max(0, order.indexOf(v.state === "registered" ? "awaiting_receiver" : v.state));
  const failed = ["declined", "no_answer", "cancelled", "failed"].includes(v.state);
  const ol = el("ol", "", { className: "progress", "aria-label": "progress of the visit" });
  steps.forEach(([, label], i) => {
    const cls = failed ? (i === 0 ? "done" : "") : i < at ? "done" : i === at ? (VISIT_TERMINAL.has(v.state) ? "done" : "now") : "";
    const li = el("li", label, { className: cls });
    if (cls === "now") li.setAttribute("aria-current", "step");
    ol.append(li);
  });
  return ol;
}

function card(v) {
  const li = el("li", "", { className: "card", dataset: { visit: v.id, state: v.state } });
  li.append(el("h3", v.state === "awaiting_receiver" || v.state === "registered"
    ? "A visitor is at the reception" : v.visitor_name));
  let text = STATE_TEXT[v.state] || v.state;
  if (v.state === "awaiting_receiver") text = `asks for you${v.alone ? " and can walk to your office alone" : " and would like the robot to bring them"}`;
  if (v.state === "waiting_for_robot" && v.robot_id) {
    const r = st.robots.get(v.robot_id);
    text = `is waiting at the reception: the robot is ${r ? ROBOT_STATE[r.state] || r.state : "on its way"}`;
  }
  text = `${v.visitor_name} ${text}${VISIT_TERMINAL.has(v.state) && v.reason ? ` (${v.reason})` : ""}.`;
  li.append(el("p", text, { className: "state", "data-testid": "visit-state" }));
  const robot = v.robot_id && !VISIT_TERMINAL.has(v.state) ? st.robots.get(v.robot_id) : null;
  if (robot && v.state !== "waiting_for_robot") {   // waiting: the robot's state is in the sentence above
    li.append(el("p", `The robot is ${ROBOT_STATE[robot.state] || robot.state}.`,
                 { className: "robot-state", "data-testid": "robot-state", dataset: { robotState: robot.state } }));
  }
  if (v.state === "awaiting_receiver") {
    const cd = el("div", "", { className: "countdown", "data-testid": "answer-countdown" });
    li.append(cd);
    if (v.deadline_unix_s) st.stops.push(countdown(cd, v.deadline_unix_s, v.deadline_unix_s - v.since_unix_s));
    const row = el("div", "", { className: "answer" });
    const ok = el("button", "Accept", { type: "button", className: "accept primary", "data-testid": "accept",
                                        "aria-label": `Accept ${v.visitor_name}` });
    const no = el("button", "Decline", { type: "button", className: "decline secondary", "data-testid": "decline",
                                         "aria-label": `Decline ${v.visitor_name}` });
    ok.addEventListener("click", () => answer(v, "accept", li));
    no.addEventListener("click", () => answer(v, "decline", li));
    row.append(ok, no);
    li.append(row);
  } else {
    li.append(progress(v));
  }
  li.append(el("p", "", { className: "field-error", role: "alert", hidden: "" }));
  return li;
}

function render() {
  for (const stop of st.stops) stop();
  st.stops = [];
  const now = serverNow();
  const vs = [...st.visits.values()]
    .filter((v) => !VISIT_TERMINAL.has(v.state) || now - v.updated_unix_s < KEEP_ENDED_S)
    .sort((a, b) => (a.state === "awaiting_receiver" ? 0 : 1) - (b.state === "awaiting_receiver" ? 0 : 1) || b.created_unix_s - a.created_unix_s);
  $("visits").replaceChildren(...vs.map(card));
  $("no-visits").hidden = vs.length > 0;
  $("alerts").replaceChildren(...st.alerts.map((a, i) => {
    const li = el("li", "", { className: "alert", dataset: { seq: String(a.seq) }, "data-testid": "alert" });
    const v = a.visit_id ? st.visits.get(a.visit_id) : null;
    const text = el("span", "");
    text.append(el("strong", `Help needed${v ? ` — ${v.visitor_name}` : ""}`), el("br"),
                `${a.message.charAt(0).toUpperCase()}${a.message.slice(1)} `,
                el("small", `(${new Date(a.t_unix_s * 1000).toLocaleTimeString([], { hour: "2-digit", minute: "2-digit" })})`));
    li.append(text);
    const x = el("button", "OK", { type: "button", "aria-label": "dismiss this alert" });
    x.addEventListener("click", () => { st.alerts.splice(i, 1); render(); });
    li.append(x);
    return li;
  }));
}

async function answer(v, what, li) {
  for (const b of li.querySelectorAll("button")) b.disabled = true;
  const r = await post(`/api/v1/courier/visits/${encodeURIComponent(v.id)}/${what}`).catch((e) => ({ ok: false, body: null, err: e }));
  if (r.ok) { st.visits.set(r.body.id, r.body); render(); return; }
  if (r.err && r.err.name === "AuthError") return;
  const p = li.querySelector(".field-error");
  p.hidden = false;
  p.textContent = r.body && r.body.error ? r.body.error.message : `not sent (${r.status || r.err})`;
  for (const b of li.querySelectorAll("button")) b.disabled = false;
}

// ------------------------------------------------------------------------------------------- channel
function onSnapshot(msg) {
  st.robots = new Map((msg.robots || []).map((r) => [r.robot_id, r]));
  const open = new Map((msg.visits || []).map((v) => [v.id, v]));
  for (const [id, v] of st.visits) if (!open.has(id) && VISIT_TERMINAL.has(v.state)) open.set(id, v);
  st.visits = open;
  render();
}

function onEvent(msg) {
  if (msg.robot) st.robots.set(msg.robot.robot_id, msg.robot);
  const isNew = msg.visit && !st.visits.has(msg.visit.id);
  if (msg.visit) st.visits.set(msg.visit.id, msg.visit);
  const e = msg.event;
  if (e.name === "visit.help" || e.name === "courier.alert") {
    st.alerts.unshift(e);
    if (navigator.vibrate) navigator.vibrate([300, 150, 300]);
  } else if (isNew && navigator.vibrate) {
    navigator.vibrate(200);
  }
  render();
}

function start() {
  if (st.stream) { st.stream.close(); st.stream = null; }
  const id = receiverId();
  if (!id) { showPicker(); return; }
  st.me = id; st.visits = new Map(); st.alerts = [];
  $("pick").hidden = true; $("inbox").hidden = false; $("change-me").hidden = false;
  $("me").textContent = id;
  apiJson("/api/v1/courier/directory").then((d) => {
    const p = (d.people || []).find((x) => x.id === id);
    if (p && st.me === id) $("me").textContent = `${p.name} · ${p.office}`;
  }).catch(() => {});
  st.stream = channel("receiver", { receiver_id: id }, {
    onSnapshot, onEvent,
    onEnd: (ev) => { if (ev.code === 4404) showPicker(`'${id}' is not in the directory: pick your name.`); },
  });
}

$("change-me").addEventListener("click", () => {
  if (st.stream) { st.stream.close(); st.stream = null; }
  const h = hashParams(); h.delete("receiver");
  history.replaceState(null, "", `${location.pathname}${location.search}${h.toString() ? "#" + h : ""}`);
  showPicker();
});
window.addEventListener("hashchange", () => { if (receiverId() !== st.me) start(); });
setInterval(() => { if (!$("inbox").hidden) render(); }, 30_000);   // ended visits leave after a while
boot(start);
