// CloudNav robots view: each robot on its map with the scan, the people it sees, the cloud's path and the
// controller's predicted trajectory. Click the map to send a goal; Stop cancels it. No external libraries.
"use strict";

const $ = (id) => document.getElementById(id);
const canvas = $("robot-map");
const ctx = canvas.getContext("2d");
const st = { robot: null, nav: {}, events: [], map: null, mapImage: null, mapId: null, ws: null,
             view: null, zoom: 1 };

function token() {
  const m = location.hash.match(/token=([^&]+)/);
  if (m) { sessionStorage.setItem("cloudnav.token", decodeURIComponent(m[1])); history.replaceState(null, "", location.pathname + location.search); }
  return sessionStorage.getItem("cloudnav.token");
}
function askToken() {
  $("token-form").hidden = false;
  $("token-form").onsubmit = (e) => {
    e.preventDefault();
    sessionStorage.setItem("cloudnav.token", $("token-input").value.trim());
    $("token-form").hidden = true;
    start();
  };
}
function banner(text, kind) {
  const b = $("banner");
  b.textContent = text; b.hidden = !text; b.className = "banner" + (kind ? " " + kind : "");
}
async function api(path, opts = {}) {
  const r = await fetch(path, { ...opts, headers: { ...(opts.headers || {}), Authorization: `Bearer ${token()}` } });
  if (r.status === 401) { sessionStorage.removeItem("cloudnav.token"); askToken(); throw new Error("unauthorised"); }
  return r;
}
function detail(body) {
  if (!body) return "";
  if (typeof body.detail === "string") return body.detail;
  if (Array.isArray(body.detail)) return body.detail.map((d) => `${(d.loc || []).slice(1).join(".")}: ${d.msg}`).join("; ");
  return JSON.stringify(body);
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
  const d = canvas.dataset;
  d.pathPoints = String(path.length); d.scanPoints = String(scan.length); d.people = String(people.length);
  d.predictedPoints = String(pred.length);
  d.pathStatus = nav.path ? nav.path.status : ""; d.pathSeq = nav.path ? String(nav.path.seq) : "";
  d.pathId = nav.path ? nav.path.path_id : ""; d.mapId = st.mapId || "";
  d.mapLoaded = st.mapImage ? "1" : "0";
  panel();
}
function panel() {
  const nav = st.nav;
  $("nav-map").textContent = st.mapId || "–";
  $("nav-pose").textContent = nav.scan ? `${nav.scan.pose.x_m.toFixed(2)}, ${nav.scan.pose.y_m.toFixed(2)} m, ${(nav.scan.pose.theta_rad * 180 / Math.PI).toFixed(0)}°` : "–";
  $("nav-path").textContent = nav.path ? `${nav.path.status} · ${nav.path.waypoints_xy_m.length} states · seq ${nav.path.seq}${nav.path.replanned ? " · replanned" : ""}` : "–";
  $("nav-chi").textContent = nav.path && nav.path.invalid_ratio !== null && nav.path.invalid_ratio !== undefined ? nav.path.invalid_ratio.toFixed(3) : "–";
  $("nav-control").textContent = nav.control ? `${nav.control.planner} · ${nav.control.state}${nav.control.recovery ? " · " + nav.control.recovery : ""}` : "–";
  $("nav-people").textContent = nav.scan ? String(nav.scan.people.length) : "–";
  const ul = $("nav-events");
  ul.replaceChildren(...st.events.slice(0, 30).map((e) => {
    const li = document.createElement("li");
    li.className = "sev-" + e.severity;
    li.textContent = `${new Date(e.t_unix_s * 1000).toLocaleTimeString()} ${e.name}: ${e.message}`;
    li.dataset.name = e.name;
    return li;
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
  } catch (e) { banner(`map '${mapId}': ${e}`, "warn"); }
}
function apply(topic, data) {
  st.nav[topic] = data;
  if (topic === "scan" && data) {
    loadMap(data.map_id);
    if (!st.map && !st.view) fitView();
  }
}
function connect() {
  if (st.ws) { st.ws.onclose = null; st.ws.close(); }
  const proto = location.protocol === "https:" ? "wss" : "ws";
  const ws = new WebSocket(`${proto}://${location.host}/api/v1/robots/${encodeURIComponent(st.robot)}/nav?token=${encodeURIComponent(token())}`);
  st.ws = ws;
  ws.onopen = () => { $("stream-state").textContent = "live"; $("stream-state").className = "pill pill-on"; };
  ws.onclose = (ev) => {
    $("stream-state").textContent = "offline"; $("stream-state").className = "pill pill-off";
    if (ev.code === 4401 || ev.code === 4403) { sessionStorage.removeItem("cloudnav.token"); askToken(); return; }
    setTimeout(() => { if (st.ws === ws) connect(); }, 1000);
  };
  ws.onmessage = (m) => {
    const msg = JSON.parse(m.data);
    if (msg.type === "snapshot") {
      st.nav = {}; st.events = msg.events || [];
      for (const t of ["scan", "control", "path", "goal"]) apply(t, msg[t]);
    } else if (msg.type === "delta") {
      apply(msg.topic, msg.data);
    } else if (msg.type === "event") {
      st.events.unshift(msg.event);
    } else { return; }
    scheduleDraw();
  };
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
}
async function sendStop() {
  const r = await api(`/api/v1/robots/${encodeURIComponent(st.robot)}/stop`, { method: "POST" });
  if (r.status !== 202) banner(`stop refused (${r.status}): ${detail(await r.json())}`, "warn");
  canvas.dataset.lastStopStatus = String(r.status);
}

canvas.addEventListener("click", (e) => {
  if (!st.robot || !st.view) return;
  const rect = canvas.getBoundingClientRect();
  const px = (e.clientX - rect.left) * canvas.width / rect.width, py = (e.clientY - rect.top) * canvas.height / rect.height;
  const [x, y] = toWorld(px, py);
  sendGoal(x, y);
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
$("stop").addEventListener("click", () => { if (st.robot) sendStop(); });
$("robot-select").addEventListener("change", (e) => selectRobot(e.target.value));

function selectRobot(id) {
  st.robot = id; st.nav = {}; st.events = []; st.map = null; st.mapImage = null; st.mapId = null; st.view = null;
  const u = new URL(location.href); u.searchParams.set("robot", id); history.replaceState(null, "", u.pathname + u.search);
  connect(); draw();
}
async function start() {
  if (!token()) { askToken(); return; }
  const r = await api("/api/v1/robots");
  const robots = (await r.json()).map((v) => v.id);
  const sel = $("robot-select");
  sel.replaceChildren(...robots.map((id) => { const o = document.createElement("option"); o.value = id; o.textContent = id; return o; }));
  const want = new URLSearchParams(location.search).get("robot");
  const id = robots.includes(want) ? want : (want || robots[0]);
  if (!id) { banner("no robot is registered yet", "warn"); setTimeout(start, 2000); return; }
  if (!robots.includes(id)) { const o = document.createElement("option"); o.value = id; o.textContent = id; sel.appendChild(o); }
  sel.value = id;
  selectRobot(id);
}
start();
