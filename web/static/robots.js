// CloudNav robots view: each robot on its map with the scan, the people it sees, the cloud's path and the
// controller's predicted trajectory. Click the map to send a goal; Stop cancels it. A goal or Stop of an operator
// holds the robot (automatic goals, such as the demo errands, are refused) until Release. No external libraries.
// Every string from the robot, the navigator or the API is written as text, never parsed as HTML.
import { $, api, boot, detail, el, showStreamState, stream } from "/static/common.js";

const canvas = $("robot-map");
const ctx = canvas.getContext("2d");
const st = { robot: null, nav: {}, events: [], map: null, mapImage: null, mapId: null, stream: null,
             view: null, zoom: 1 };

function banner(text, kind) {
  const b = $("banner");
  b.textContent = text; b.hidden = !text; b.className = "banner" + (kind ? " " + kind : "");
}

// ---------------------------------------------------------------- view transform (map frame metres <-> px)
function fitView() {
  let xs = [], ys = [];
  if (st.map) { for (const [x, y] of st.map.corners_xy_m) { xs.push(x); ys.push(y); } }
  else if (st.nav.scan) { const p = st.nav.scan.pose; xs = [p.x_m - 8, p.x_m + 8]; ys = [p.y_m - 6, p.y_m + 6]; }
  else { xs = [-10, 10]; ys = [-7, 7]; }
  const x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(...ys), y1 = Math.max(...ys);
  const s = Math.min(canvas.width / (x1 - x0), canvas.height / (y1 - y0)) * 0.98;
  st.view = { s, cx: (x0 + x1) / 2, cy: (y0 + y1) / 2 };
}
function toPx(x, y) {
  const v = st.view, s = v.s * st.zoom;
  return [canvas.width / 2 + (x - v.cx) * s, canvas.height / 2 - (y - v.cy) * s];
}
function toWorld(px, py) {
  const v = st.view, s = v.s * st.zoom;
  return [v.cx + (px - canvas.width / 2) / s, v.cy - (py - canvas.height / 2) / s];
}
window.robotsView = { toPx: (x, y) => toPx(x, y), toWorld: (px, py) => toWorld(px, py) };

// ------------------------------------------------------------------------------------------------- draw
function scanPoints(scan) {
  const pts = [];
  if (!scan) return pts;
  const p = scan.pose;
  scan.ranges_m.forEach((r, i) => {
    if (r === null || !(r > 0) || r > scan.range_max_m) return;
    const a = p.theta_rad + scan.angle_min_rad + i * scan.angle_increment_rad;
    pts.push([p.x_m + r * Math.cos(a), p.y_m + r * Math.sin(a)]);
  });
  return pts;
}
function polyline(pts, color, width) {
  if (pts.length < 2) return;
  ctx.strokeStyle = color; ctx.lineWidth = width; ctx.beginPath();
  pts.forEach(([x, y], i) => { const [u, v] = toPx(x, y); if (i) ctx.lineTo(u, v); else ctx.moveTo(u, v); });
  ctx.stroke();
}
function draw() {
  if (!st.view) fitView();
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.fillStyle = "#cdcdcd"; ctx.fillRect(0, 0, canvas.width, canvas.height);
  const s = st.view.s * st.zoom;
  if (st.map && st.mapImage) {
    const o = st.map.origin, [u, v] = toPx(o.x_m, o.y_m);
    ctx.save();
    ctx.translate(u, v); ctx.rotate(-o.theta_rad);
    ctx.imageSmoothingEnabled = false;
    const w = st.map.width_m * s, h = st.map.height_m * s;
    ctx.drawImage(st.mapImage, 0, -h, w, h);
    ctx.restore();
  }
  const nav = st.nav;
  const path = nav.path && nav.path.status !== "cancelled" ? nav.path.waypoints_xy_m : [];
  polyline(path, "#1565c0", 3);
  const pred = nav.control ? nav.control.predicted_xy_m : [];
  polyline(pred, "#2e9d3a", 2);
  const scan = scanPoints(nav.scan);
  ctx.fillStyle = "#e0261b";
  for (const [x, y] of scan) { const [u, v] = toPx(x, y); ctx.fillRect(u - 1.5, v - 1.5, 3, 3); }
  const people = nav.scan ? nav.scan.people : [];
  for (const p of people) {
    const [u, v] = toPx(p.x_m, p.y_m);
    ctx.fillStyle = "rgba(243,156,18,0.85)"; ctx.beginPath(); ctx.arc(u, v, Math.max(3, 0.25 * s), 0, 2 * Math.PI); ctx.fill();
    ctx.strokeStyle = "#8a5a00"; ctx.lineWidth = 1;
    ctx.beginPath(); ctx.moveTo(u, v); ctx.lineTo(u + p.vx_mps * s, v - p.vy_mps * s); ctx.stroke();
  }
  const goal = nav.path && nav.path.status === "active" ? nav.path.goal : (nav.goal && nav.goal.goal) || null;
  if (goal) {
    const [u, v] = toPx(goal.x_m, goal.y_m);
    ctx.strokeStyle = "#6a1b9a"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(u - 7, v - 7); ctx.lineTo(u + 7, v + 7); ctx.moveTo(u + 7, v - 7); ctx.lineTo(u - 7, v + 7); ctx.stroke();
  }
  if (nav.scan) {
    const p = nav.scan.pose, [u, v] = toPx(p.x_m, p.y_m), r = Math.max(6, 0.3 * s);
    ctx.save(); ctx.translate(u, v); ctx.rotate(-p.theta_rad);
    ctx.fillStyle = "#263238"; ctx.beginPath(); ctx.moveTo(r * 1.4, 0); ctx.lineTo(-r, r * 0.8); ctx.lineTo(-r, -r * 0.8); ctx.closePath(); ctx.fill();
    ctx.restore();
  }
  if (!nav.scan) {
    ctx.fillStyle = "#444"; ctx.font = "24px system-ui, sans-serif"; ctx.textAlign = "center";
    ctx.fillText(st.robot ? `waiting for a laser scan from ${st.robot}…` : "no robot selected", canvas.width / 2, canvas.height / 2);
    ctx.textAlign = "start";
  }
  const d = canvas.dataset;
  d.pathPoints = String(path.length); d.scanPoints = String(scan.length); d.people = String(people.length);
  d.predictedPoints = String(pred.length);
  d.pathStatus = nav.path ? nav.path.status : ""; d.pathSeq = nav.path ? String(nav.path.seq) : "";
  d.pathId = nav.path ? nav.path.path_id : ""; d.mapId = st.mapId || "";
  d.mapLoaded = st.mapImage ? "1" : "0";
  panel();
}
// plain words next to the navigator's and the robot's own names (those are shown too, as sent)
const PATH_STATUS = { active: "being followed", reached: "goal reached", no_path: "no path to the goal",
                      cancelled: "cancelled (stopped)" };
const CONTROLLER = { pfmpepc: "PF-MPEPC: steers around people it predicts (Ch. 8)", vfh: "VFH+: steers around obstacles",
                     follower: "path follower", docking: "docking", teleop: "remote control", idle: "idle" };
const CONTROL_STATE = { following: "following the path", goal_reached: "goal reached", blocked: "blocked",
                        recovering: "recovering", stopped: "stopped", idle: "idle" };
const RECOVERY = { clear_outside: "clearing the map outside the robot", rotate: "turning on the spot to look around",
                   clear_all: "clearing the whole map", rotate_again: "turning on the spot again" };
const EVENT = { "nav.goal_accepted": "goal accepted", "nav.goal_rejected": "goal refused",
                "nav.path_found": "path found", "nav.no_path": "no path to the goal",
                "nav.path_recovered": "a valid path again", "nav.replanned": "planned again from scratch",
                "nav.goal_reached": "goal reached", "nav.cancelled": "stopped", "nav.map_unknown": "map not known" };
const words = (table, name) => (name in table && table[name] !== name ? `${table[name]} (${name})` : name);

function pathText(p) {
  if (!p) return "–";
  const n = p.waypoints_xy_m.length;
  const parts = [words(PATH_STATUS, p.status)];
  parts.push(p.status === "no_path" ? `path still valid: ${n} states kept` : `${n} states`);
  parts.push(`revision ${p.seq}`);
  if (p.replanned) parts.push("planned again from scratch");
  return parts.join(" · ");
}

function chiText(p) {
  const chi = p ? p.invalid_ratio : null;
  if (chi === null || chi === undefined) return "–";
  const verdict = chi === 0 ? "all clear, path kept" : "part of it blocked: repaired or planned again";
  return `${(100 * chi).toFixed(1)} % (χ = ${chi.toFixed(3)}) · ${verdict}`;
}

function controlText(c) {
  if (!c) return "–";
  const parts = [CONTROLLER[c.planner] ? `${CONTROLLER[c.planner]}` : c.planner];
  if (c.recovery) parts.push(`recovering: ${words(RECOVERY, c.recovery)}`);
  else parts.push(words(CONTROL_STATE, c.state));
  return parts.join(" · ");
}

function panel() {
  const nav = st.nav;
  $("nav-map").textContent = st.mapId || "–";
  $("nav-pose").textContent = nav.scan ? `x ${nav.scan.pose.x_m.toFixed(2)} m, y ${nav.scan.pose.y_m.toFixed(2)} m, heading ${(nav.scan.pose.theta_rad * 180 / Math.PI).toFixed(0)}°` : "–";
  $("nav-path").textContent = pathText(nav.path);
  $("nav-chi").textContent = chiText(nav.path);
  $("nav-control").textContent = controlText(nav.control);
  $("nav-people").textContent = nav.scan ? String(nav.scan.people.length) : "–";
  const ul = $("nav-events");
  if (!st.events.length) { ul.replaceChildren(el("li", "none yet", { className: "none" })); return; }
  ul.replaceChildren(...st.events.slice(0, 30).map((e) => {
    const text = `${new Date(e.t_unix_s * 1000).toLocaleTimeString()} ${words(EVENT, e.name)}: ${e.message}`;
    return el("li", text, { className: "sev-" + e.severity, dataset: { name: e.name } });
  }));
}

// ------------------------------------------------------------------------------------------------ data
async function loadMap(mapId) {
  if (!mapId || mapId === st.mapId) return;
  st.mapId = mapId; st.map = null; st.mapImage = null;
  try {
    const r = await api(`/api/v1/maps/${encodeURIComponent(mapId).replace(/%2F/g, "/")}`);
    if (!r.ok) { banner(`map '${mapId}': ${detail(await r.json())}`, "warn"); return; }
    st.map = await r.json();
    const img = await api(`/api/v1/maps/${encodeURIComponent(mapId).replace(/%2F/g, "/")}/image.png`);
    st.mapImage = await createImageBitmap(await img.blob());
    st.view = null; draw();
  } catch (e) { if (e.name !== "AuthError") banner(`map '${mapId}': ${e.message || e}`, "warn"); }
}
function apply(topic, data) {
  st.nav[topic] = data;
  if (topic === "scan" && data) {
    loadMap(data.map_id);
    if (!st.map && !st.view) fitView();
  }
}
function onMessage(msg) {
  if (msg.type === "snapshot") {
    st.nav = {}; st.events = msg.events || [];
    for (const t of ["scan", "control", "path", "goal"]) apply(t, msg[t]);
  } else if (msg.type === "delta") {
    apply(msg.topic, msg.data);
  } else if (msg.type === "event") {
    st.events.unshift(msg.event);
  } else { return; }
  scheduleDraw();
}
function connect() {
  if (st.stream) st.stream.close();
  st.stream = stream(`/api/v1/robots/${encodeURIComponent(st.robot)}/nav`,
                     { onMessage, onState: (live) => showStreamState($("stream-state"), live),
                       onEnd: (ev) => banner(`no live view of ${st.robot}: ${ev.reason || `closed (${ev.code})`}`, "warn") });
}
let drawPending = false;
function scheduleDraw() {
  if (drawPending) return;
  drawPending = true;
  requestAnimationFrame(() => { drawPending = false; draw(); });
}
async function sendGoal(x, y) {
  const body = { x_m: x, y_m: y, theta_rad: 0, planner: $("planner-select").value };
  const r = await api(`/api/v1/robots/${encodeURIComponent(st.robot)}/goal`, {
    method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
  if (r.status === 202) banner(""); else banner(`goal refused (${r.status}): ${detail(await r.json())}`, "warn");
  canvas.dataset.lastGoalStatus = String(r.status);
  refreshHold();
}
async function sendStop() {
  const r = await api(`/api/v1/robots/${encodeURIComponent(st.robot)}/stop`, { method: "POST" });
  if (r.status !== 202) banner(`stop refused (${r.status}): ${detail(await r.json())}`, "warn");
  canvas.dataset.lastStopStatus = String(r.status);
  refreshHold();
}

// ------------------------------------------------------------------- the operator hold (REST, every 3 s)
function showHold(hold) {
  const pill = $("hold"), btn = $("release");
  pill.hidden = btn.hidden = !hold;
  pill.textContent = hold
    ? `held by ${hold.holder} since ${new Date(hold.since_unix_s * 1000).toLocaleTimeString()} (${hold.command}): automatic goals refused`
    : "";
  canvas.dataset.hold = hold ? hold.holder : "";
}
async function refreshHold() {
  if (!st.robot) return;
  const id = st.robot;
  try {
    const r = await api(`/api/v1/robots/${encodeURIComponent(id)}`);
    if (r.ok && id === st.robot) showHold((await r.json()).hold || null);
  } catch (e) { /* the next refresh tries again */ }
}
async function sendRelease() {
  const r = await api(`/api/v1/robots/${encodeURIComponent(st.robot)}/release`, { method: "POST" });
  if (r.status !== 200) banner(`release refused (${r.status}): ${detail(await r.json())}`, "warn");
  else banner("");
  canvas.dataset.lastReleaseStatus = String(r.status);
  refreshHold();
}
setInterval(refreshHold, 3000);

const failed = (what) => (e) => { if (e.name !== "AuthError") banner(`${what} not sent: ${e.message || e}`, "warn"); };
canvas.addEventListener("click", (e) => {
  if (!st.robot || !st.view) return;
  const rect = canvas.getBoundingClientRect();
  const px = (e.clientX - rect.left) * canvas.width / rect.width, py = (e.clientY - rect.top) * canvas.height / rect.height;
  const [x, y] = toWorld(px, py);
  sendGoal(x, y).catch(failed("goal"));
});
canvas.addEventListener("wheel", (e) => {
  e.preventDefault();
  if (!st.view) return;
  const rect = canvas.getBoundingClientRect();
  const [x, y] = toWorld((e.clientX - rect.left) * canvas.width / rect.width, (e.clientY - rect.top) * canvas.height / rect.height);
  st.zoom = Math.min(20, Math.max(0.5, st.zoom * (e.deltaY < 0 ? 1.2 : 1 / 1.2)));
  st.view.cx = x; st.view.cy = y;
  scheduleDraw();
}, { passive: false });
$("stop").addEventListener("click", () => { if (st.robot) sendStop().catch(failed("stop")); });
$("release").addEventListener("click", () => { if (st.robot) sendRelease().catch(failed("release")); });
$("robot-select").addEventListener("change", (e) => selectRobot(e.target.value));

function selectRobot(id) {
  st.robot = id; st.nav = {}; st.events = []; st.map = null; st.mapImage = null; st.mapId = null; st.view = null;
  const u = new URL(location.href); u.searchParams.set("robot", id); history.replaceState(null, "", u.pathname + u.search);
  showHold(null); connect(); draw(); refreshHold();
}
let startTimer = null;
async function start() {
  clearTimeout(startTimer);
  let robots;
  try {
    const r = await api("/api/v1/robots");
    if (!r.ok) throw new Error(`/api/v1/robots: HTTP ${r.status}`);
    robots = (await r.json()).map((v) => v.id);
  } catch (e) {
    if (e.name !== "AuthError") { banner(`robots: ${e.message || e}`, "warn"); startTimer = setTimeout(start, 2000); }
    return;
  }
  const sel = $("robot-select");
  sel.replaceChildren(...robots.map((id) => el("option", id, { value: id })));
  const want = new URLSearchParams(location.search).get("robot");
  const id = robots.includes(want) ? want : (want || robots[0]);
  if (!id) { banner("no robot is registered yet", "warn"); startTimer = setTimeout(start, 2000); return; }
  banner("");
  if (!robots.includes(id)) sel.appendChild(el("option", id, { value: id }));
  sel.value = id;
  selectRobot(id);
}
boot(start);
