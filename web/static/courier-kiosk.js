// The reception kiosk (thesis §9.2.1, Fig. 9.6a): a wizard — the visitor's name, the person visited (from the
// directory, searchable), "can you reach the office alone?" — then what happens next and where to wait: the
// receiver's answer with its time-out counting down; accepted → go alone, or wait at the reception for the
// robot; declined / no answer → a clear message and back to the start. The escort is shown unavailable (with
// the reason) when no robot can take a visitor. A `service` token, no person's account. Checks of the form
// (empty name, unknown person) are the API's: its error is shown next to the field it names.

import { $, apiJson, boot, el } from "./common.js";
import {
  ROBOT_STATE, UNAVAILABLE, VISIT_TERMINAL, channel, clearErrors, countdown, peopleList, post, showError,
} from "./courier.js";

const VISIT_KEY = "cloudnav.courier.kiosk.visit";
const RESET_AFTER_S = { accepted: 30, escorting: 30, arrived: 15, declined: 25, no_answer: 25, failed: 30, cancelled: 15 };

const st = {
  step: "name", people: [], receiver: null, robots: new Map(), visit: null,
  stopCountdown: null, resetTimer: null, stream: null, list: null, sending: false,
};
//: the API's error codes in a visitor's words (the code stays on the element as data-code)
const KIOSK_WORDS = {
  empty_name: "Please type your name.",
  unknown_receiver: "This person is no longer in the directory: please choose again, or ask at the reception desk.",
};
const fields = () => ({ visitor_name: $("err-visitor-name"), receiver_id: $("err-receiver-id") });

// ------------------------------------------------------------------------------------------ the steps
function show(step) {
  st.step = step;
  document.body.dataset.step = step;
  for (const s of ["name", "receiver", "alone", "wait"]) $(`step-${s}`).hidden = s !== step;
  for (const li of document.querySelectorAll(".steps li")) {
    if (li.dataset.step === step) li.setAttribute("aria-current", "step"); else li.removeAttribute("aria-current");
  }
  const focus = { name: "visitor-name", receiver: "receiver-search" }[step];
  if (focus) $(focus).focus({ preventScroll: true });
}

function restart() {
  if (st.stopCountdown) st.stopCountdown();
  clearTimeout(st.resetTimer);
  st.visit = null; st.receiver = null;
  sessionStorage.removeItem(VISIT_KEY);
  $("visitor-name").value = "";
  $("receiver-search").value = "";
  if (st.list) st.list.render("");
  clearErrors(fields(), $("err-form"));
  show("name");
}

function pickReceiver(p) {
  st.receiver = p;
  $("err-receiver-id").hidden = true;
  $("alone-office").textContent = p.office;
  $("alone-who").textContent = `${p.name} works in ${p.office}.`;
  clearErrors({}, $("err-form"));
  show("alone");
}

// -------------------------------------------------------------------------------- the escort service
function escort() {
  const robots = [...st.robots.values()];
  if (!robots.length) return { ok: false, why: "no escort robot is connected" };
  if (robots.some((r) => r.available)) return { ok: true, why: "" };
  const reasons = [...new Set(robots.map((r) => r.unavailable_reason || "busy"))];
  return { ok: false, why: reasons.map((r) => UNAVAILABLE[r] || r).join("; "), reasons };
}

function showService() {
  const s = $("service");
  if (document.body.dataset.live !== "1") {   // what the robots do is not known while the channel is down
    s.className = "service service-unknown"; s.dataset.available = ""; s.textContent = "Escort robot: not connected";
    return;
  }
  const e = escort();
  s.className = "service " + (e.ok ? "service-on" : "service-off");
  s.dataset.available = e.ok ? "1" : "0";
  s.textContent = e.ok ? "Escort robot available" : `Escort robot unavailable: ${e.why}`;
  const why = $("escort-why");
  why.hidden = e.ok;
  why.textContent = e.ok ? "" : `The robot cannot take you now: ${e.why}. You can still go on your own.`;
  $("alone-no").disabled = !e.ok;
}

// ----------------------------------------------------------------------------------------- register
async function register(alone) {
  if (st.sending) return;
  st.sending = true;
  clearErrors(fields(), $("err-form"));
  try {
    const body = { visitor_name: $("visitor-name").value, receiver_id: st.receiver ? st.receiver.id : "", alone };
    const r = await post("/api/v1/courier/visits", body);
    if (r.status === 202) { follow(r.body); return; }
    const at = showError(r.body, fields(), $("err-form"), KIOSK_WORDS);
    if (at === "visitor_name") show("name");
    else if (at === "receiver_id") show("receiver");
    else if (r.status === 503 && r.body && r.body.error) {
      // no robot available: say why, in people's words, next to the question
      const e = r.body.error;
      $("err-form").textContent = `No robot can take you now (${e.reason || e.message}). You can still go on your own.`;
    }
  } catch (e) {
    if (e.name !== "AuthError") { $("err-form").textContent = `Could not reach the service: ${e.message || e}`; $("err-form").hidden = false; }
  } finally {
    st.sending = false;
  }
}

// ------------------------------------------------------------------------------- what happens next
function follow(visit) {
  st.visit = visit;
  sessionStorage.setItem(VISIT_KEY, visit.id);
  show("wait");
  renderVisit();
}

function renderVisit() {
  const v = st.visit;
  if (!v) return;
  const who = v.receiver_name || "the person you visit", office = v.office || "the office";
  const name = v.visitor_name;
  const box = $("step-wait");
  box.dataset.state = v.state;
  box.dataset.visit = v.id;
  let title = "", text = "", cancel = false, done = false, timer = false;
  const robot = v.robot_id ? st.robots.get(v.robot_id) : null;
  let robotLine = "";
  switch (v.state) {
    case "registered": case "awaiting_receiver":
      title = `Thank you, ${name}. We have told ${who}.`;
      text = `Please wait here while ${who} answers.`;
      cancel = true; timer = true; break;
    case "accepted":
      title = `${who} is expecting you`;
      text = `Please go to ${office}.`;
      done = true; break;
    case "waiting_for_robot":
      title = `${who} is expecting you`;
      text = `A robot will take you to ${office}. Please wait at the reception, next to this kiosk: the robot stops here.`;
      robotLine = !v.robot_id ? "Waiting for a free robot…"
        : robot && robot.state === "ready" ? "The robot is here: press Start on its screen."
          : "The robot is on its way to the reception.";
      cancel = true; break;
    case "escorting":
      title = "Follow the robot";
      text = `The robot is taking you to ${office}. You can pause it on its screen.`;
      done = true; break;
    case "arrived":
      title = "You have arrived"; text = `Welcome to ${office}.`; done = true; break;
    case "declined":
      title = `Sorry, ${who} is not available`;
      text = "Please ask at the reception desk."; done = true; break;
    case "no_answer":
      title = `${who} did not answer in time`;
      text = "Please ask at the reception desk, or try again."; done = true; break;
    case "failed":
      title = "No robot could take you";
      text = `${v.reason ? v.reason + ". " : ""}Please ask at the reception desk, or go on your own to ${office}.`;
      done = true; break;
    case "cancelled":
      title = "Your request is cancelled";
      text = v.reason ? `(${v.reason})` : ""; done = true; break;
    default:
      title = v.state; text = v.reason || "";
  }
  $("wait-title").textContent = title;
  $("wait-text").textContent = text;
  $("wait-robot").hidden = !robotLine;
  $("wait-robot").textContent = robotLine;
  $("wait-robot").dataset.robotState = robot ? robot.state : "";
  $("wait-cancel").hidden = !cancel;
  $("wait-done").hidden = !done;
  $("wait-done").textContent = VISIT_TERMINAL.has(v.state) && !["accepted", "arrived"].includes(v.state) ? "Start again" : "Done";
  const cd = $("wait-countdown");
  if (st.stopCountdown) { st.stopCountdown(); st.stopCountdown = null; }
  cd.hidden = !(timer && v.deadline_unix_s);
  if (timer && v.deadline_unix_s) {
    st.stopCountdown = countdown(cd, v.deadline_unix_s, v.deadline_unix_s - v.since_unix_s);
  }
  clearTimeout(st.resetTimer);
  const after = RESET_AFTER_S[v.state];
  if (after) st.resetTimer = setTimeout(restart, after * 1000);
  $("wait-reset").hidden = !after;
  $("wait-reset").textContent = after ? `This screen starts again by itself in ${after} seconds.` : "";
}

async function cancelVisit() {
  if (!st.visit) return;
  const r = await post(`/api/v1/courier/visits/${encodeURIComponent(st.visit.id)}/cancel`);
  if (r.ok) { st.visit = r.body; renderVisit(); }
  else if (r.body) { $("wait-text").textContent = `Could not cancel: ${r.body.error ? r.body.error.message : r.status}`; }
}

// ------------------------------------------------------------------------------------------ the channel
function onSnapshot(msg) {
  st.robots = new Map((msg.robots || []).map((r) => [r.robot_id, r]));
  if (msg.directory) setPeople(msg.directory.people || []);
  showService();
  const mine = sessionStorage.getItem(VISIT_KEY);
  if (mine) {
    const v = (msg.visits || []).find((x) => x.id === mine);
    if (v) follow(v);
    else if (!st.visit || !VISIT_TERMINAL.has(st.visit.state)) {
      // no longer open (it ended while the kiosk was offline, or before a reload): ask for it
      apiJson(`/api/v1/courier/visits/${encodeURIComponent(mine)}`)
        .then((x) => { if (sessionStorage.getItem(VISIT_KEY) === x.id) follow(x); })
        .catch(() => sessionStorage.removeItem(VISIT_KEY));
    }
  }
  renderVisit();
}

function onEvent(msg) {
  if (msg.robot) st.robots.set(msg.robot.robot_id, msg.robot);
  if (msg.visit && st.visit && msg.visit.id === st.visit.id) st.visit = msg.visit;
  showService();
  renderVisit();
}

function setPeople(people) {
  st.people = people;
  st.list = peopleList($("receiver-list"), people, pickReceiver);
  st.list.render($("receiver-search").value);
}

// ----------------------------------------------------------------------------------------------- start
function start() {
  if (st.stream) st.stream.close();
  st.stream = channel("kiosk", {}, { onSnapshot, onEvent, onState: showService });
}

$("name-form").addEventListener("submit", (e) => {
  e.preventDefault();
  $("err-visitor-name").hidden = true;
  show("receiver");   // the name is checked by the API when the visit is registered
});
$("receiver-search").addEventListener("input", () => { if (st.list) st.list.render($("receiver-search").value); });
$("receiver-back").addEventListener("click", () => show("name"));
$("alone-back").addEventListener("click", () => show("receiver"));
$("alone-yes").addEventListener("click", () => register(true));
$("alone-no").addEventListener("click", () => register(false));
$("wait-cancel").addEventListener("click", cancelVisit);
$("wait-done").addEventListener("click", restart);
// a visitor who walks away mid-wizard: after IDLE_S without a touch or a key the kiosk starts again
const IDLE_S = 90;
let idleTimer = null;
function touched() {
  clearTimeout(idleTimer);
  idleTimer = setTimeout(() => { if (st.step !== "wait" && (st.step !== "name" || $("visitor-name").value)) restart(); }, IDLE_S * 1000);
}
for (const ev of ["pointerdown", "keydown", "input"]) document.addEventListener(ev, touched, { passive: true });
show("name");
boot(start);
