// The robot's tablet (thesis §9.2.1, "Robot Courier App", Fig. 9.6b): #robot=<id>. The service state
// (Fig. 9.7), where we are going (receiver, office), Start / Pause / Resume / Home enabled only in the states
// that take them (the API's `commands`), and the robot's light signals (§9.2.1: turn left/right before a
// sharp bend, all blinking when rotating in place, stop lights when braking, hazard when blocked), drawn as the
// robot's lights. The service comes from the Courier channel; the lights, which change many times a second,
// from the robot's navigation stream (/api/v1/robots/{id}/nav, its `control` topic, computed on board).

import { $, apiJson, boot, el, hashParams, stream } from "./common.js";
import { UNAVAILABLE, channel, post } from "./courier.js";

const st = { id: null, robot: null, visit: null, lights: [], courier: null, nav: null, msg: "" };

const STATE = {
  docked: ["At the dock", "The robot is charging, waiting for a visitor."],
  going_to_ready: ["Coming to the reception", "The robot is on its way to the visitor."],
  ready: ["Ready — press Start", "Press Start and follow the robot."],
  escorting: ["On our way", "Follow the robot. Press Pause to stop it."],
  paused: ["Paused", "Press Resume to go on, or Home to send the robot back."],
  arrived: ["We have arrived", "Thank you for your visit."],
  returning: ["Going back", "The robot returns to its dock."],
  docking: ["Docking", "The robot is parking at its charger."],
  recovery: ["Finding a way…", "The robot is trying to get around an obstacle."],
  blocked: ["Blocked", "The robot cannot move. Help has been called."],
  unavailable: ["Unavailable", ""],
};
const LIGHTS = {
  turn_left: "turning left", turn_right: "turning right", rotate: "rotating in place", brake: "braking",
  hazard: "hazard: the robot is blocked",
};

// --------------------------------------------------------------------------------------------- render
function render() {
  const r = st.robot;
  $("robot-name").textContent = st.id || "";
  if (!r) return;
  const [title, sub] = STATE[r.state] || [r.state, ""];
  const why = r.state === "unavailable" || r.state === "blocked"
    ? (UNAVAILABLE[r.reason] || UNAVAILABLE[r.unavailable_reason] || r.reason || "") : "";
  $("state").textContent = title;
  $("state").dataset.state = r.state;
  // the state's own words; a notification of the service adds to them unless it says the same ("press Start")
  const note = st.msg && r.state !== "ready" ? ` ${st.msg.charAt(0).toUpperCase()}${st.msg.slice(1)}.` : "";
  $("tablet-msg").textContent = (why ? `${sub ? sub + " " : ""}(${why})` : sub) + note;
  const v = st.visit && st.visit.id === r.visit_id ? st.visit : null;
  if (v) {
    $("dest").textContent = `${v.receiver_name || v.receiver_id}${v.office ? ", " + v.office : ""}`;
    $("dest-sub").textContent = `with ${v.visitor_name}`;
  } else if (["returning", "docking"].includes(r.state)) {
    $("dest").textContent = "the dock"; $("dest-sub").textContent = "";
  } else if (r.state === "going_to_ready") {
    $("dest").textContent = "the reception"; $("dest-sub").textContent = "";
  } else {
    $("dest").textContent = ""; $("dest-sub").textContent = "";
  }
  $("dest-box").hidden = !$("dest").textContent;
  // a button only where the state takes it, and only while the state shown is live
  const live = document.body.dataset.live === "1";
  for (const b of document.querySelectorAll("button.cmd")) b.disabled = !live || !(r.commands || []).includes(b.dataset.cmd);
  $("battery").textContent = r.battery_pct == null ? "battery –" : `battery ${Math.round(r.battery_pct)} %`;
  $("link").textContent = !live ? "robot link: unknown" : r.link_ok ? "robot link OK" : "robot link problem";
  $("link").dataset.ok = r.link_ok ? "1" : "0";
  drawLights();
}

function drawLights() {
  const on = new Set(st.lights || []);
  const lamp = (k) => document.querySelector(`[data-lamp="${k}"]`);
  for (const l of document.querySelectorAll(".lamp")) l.className = `lamp ${l.dataset.lamp}`;
  const set = (keys, cls) => { for (const k of keys) lamp(k).classList.add(...cls); };
  if (on.has("rotate")) set(["fl", "fr", "rl", "rr"], ["on-amber", "blink"]);
  else {
    if (on.has("turn_left")) set(["fl", "rl"], ["on-amber", "blink"]);
    if (on.has("turn_right")) set(["fr", "rr"], ["on-amber", "blink"]);
  }
  if (on.has("hazard")) set(["sl", "sr"], ["on-red", "blink"]);
  else if (on.has("brake")) set(["sl", "sr"], ["on-red"]);
  const words = [...on].map((k) => LIGHTS[k] || k);
  $("lights-text").textContent = words.length ? words.join(", ") : "lights off";
  const top = $("robot-top");
  top.dataset.lights = [...on].sort().join(" ");
  top.setAttribute("aria-label", `the robot's lights: ${words.length ? words.join(", ") : "off"}`);
}

// ------------------------------------------------------------------------------------------- commands
async function command(name) {
  const err = $("cmd-error");
  err.hidden = true;
  for (const b of document.querySelectorAll("button.cmd")) b.disabled = true;
  try {
    const r = await post(`/api/v1/courier/robots/${encodeURIComponent(st.id)}/${name}`);
    if (r.ok) { st.robot = r.body; st.msg = ""; }
    else { err.hidden = false; err.textContent = r.body && r.body.error ? r.body.error.message : `refused (${r.status})`; }
  } catch (e) {
    if (e.name !== "AuthError") { err.hidden = false; err.textContent = `not sent: ${e.message || e}`; }
  }
  render();
}

// -------------------------------------------------------------------------------------------- streams
function onSnapshot(msg) {
  st.robot = (msg.robots || []).find((r) => r.robot_id === st.id) || st.robot;
  st.visit = (msg.visits || []).find((v) => st.robot && v.id === st.robot.visit_id) || null;
  if (st.robot && !st.nav) st.lights = st.robot.lights || [];
  render();
}

function onEvent(msg) {
  const before = st.robot ? st.robot.state : null;
  if (msg.robot && msg.robot.robot_id === st.id) st.robot = msg.robot;
  if (msg.visit && (!st.robot || msg.visit.id === st.robot.visit_id || msg.visit.robot_id === st.id)) st.visit = msg.visit;
  const e = msg.event;
  if (e.name === "courier.notify" || e.name === "courier.alert") st.msg = e.message;
  else if (st.robot && st.robot.state !== before) st.msg = "";
  render();
}

function onNav(msg) {
  const control = msg.type === "snapshot" ? msg.control : msg.type === "delta" && msg.topic === "control" ? msg.data : undefined;
  if (control === undefined) return;
  st.lights = (control && control.lights) || [];
  drawLights();
}

async function showPicker(why = "") {
  $("pick").hidden = false; $("robot-view").hidden = true;
  $("pick-error").hidden = !why; $("pick-error").textContent = why;
  try {
    const robots = await apiJson("/api/v1/courier/robots");
    $("robot-list").replaceChildren(...robots.map((r) => {
      const b = el("button", "", { type: "button", className: "person", dataset: { robot: r.robot_id } });
      b.append(el("span", r.robot_id, { className: "person-name" }), el("span", r.state, { className: "person-office" }));
      b.addEventListener("click", () => {
        const h = hashParams(); h.set("robot", r.robot_id);
        history.replaceState(null, "", `${location.pathname}${location.search}#${h}`);
        start();
      });
      const li = el("li"); li.append(b); return li;
    }));
    if (!robots.length) $("robot-list").append(el("li", "No Courier robot is connected.", { className: "empty" }));
  } catch (e) {
    if (e.name !== "AuthError") { $("pick-error").hidden = false; $("pick-error").textContent = `${e.message || e}`; }
  }
}

function start() {
  for (const s of [st.courier, st.nav]) if (s) s.close();
  st.courier = st.nav = null;
  st.id = hashParams().get("robot");
  if (!st.id) { showPicker(); return; }
  $("pick").hidden = true; $("robot-view").hidden = false;
  st.robot = null; st.visit = null; st.msg = "";
  render();
  st.courier = channel("tablet", { robot_id: st.id }, {
    onSnapshot, onEvent, onState: render,
    onEnd: (ev) => { if (ev.code === 4404) showPicker(`'${st.id}' is not a Courier robot: pick this tablet's robot.`); },
  });
  st.nav = stream(`/api/v1/robots/${encodeURIComponent(st.id)}/nav`, { onMessage: onNav, onEnd: () => { st.nav = null; } });
}

for (const b of document.querySelectorAll("button.cmd")) b.addEventListener("click", () => command(b.dataset.cmd));
window.addEventListener("hashchange", () => { if (hashParams().get("robot") !== st.id) start(); });
boot(start);
