// Virgil guide device (thesis §9.3.1, Fig. 9.15): the robot's live camera, its laser view and obstacle panel,
// the museum map with the robot pose (tap: send it there; "Set initial pose": press where it is and drag
// towards where it faces), the tour's stops, hold-to-move teleoperation, STOP, and the multimedia buttons of the
// current stop that put content on the wide screen. `#robot=<id>&token=<operator token>`.
// Streams: the Virgil channel (session, obstacles), the robot's nav stream (scan, pose, path) and its camera;
// each reconnects by itself, and "connection lost" is shown while one is down.
import { $, api, boot, el, fitCanvas, stream } from "/static/common.js";
import { guideShell } from "/static/shell.js";
import { Links, V, enc, followCamera, pickRobot, refusal, robotId } from "/static/virgil-common.js";

guideShell();   // the token form, #lost and #error, before anything below looks them up

const rid = robotId();
const st = {
  catalogue: null, session: null, obstacles: null, obstaclesAt: 0, nav: {}, map: null, mapImage: null,
  mapId: null, view: null, zoom: 1, centre: null, stopId: null, poseMode: false, drag: null, streams: [],
};
const links = new Links($("lost"), $("link"), ["guide channel", "robot view", "camera"]);
const mapCanvas = $("map"), laserCanvas = $("laser");

// ------------------------------------------------------------------------------------------ messages
let errorTimer = null;
function showError(text) {
  $("error-text").textContent = text;
  $("error").hidden = !text;
  document.body.dataset.lastError = text || "";
  clearTimeout(errorTimer);
  if (text) errorTimer = setTimeout(() => { $("error").hidden = true; }, 15000);
}
$("error-close").addEventListener("click", () => showError(""));

const RATE_LIMITED = { rateLimited: true };   // command()'s answer to a 429 (the token's bucket is empty)

/** POST a guide command; the new session on success, the API's error shown on refusal. */
async function command(what, path, body) {
  let r;
  try {
    r = await api(`${V}/sessions/${enc(rid)}/${path}`, {
      method: "POST", headers: { "Content-Type": "application/json" },
      body: body === undefined ? undefined : JSON.stringify(body),
    });
  } catch (e) {
    if (e.name !== "AuthError") showError(`${what} not sent: ${e.message || e}`);
    return null;
  }
  document.body.dataset[`last${path.replace(/(^|-)(\w)/g, (_, __, c) => c.toUpperCase())}Status`] = String(r.status);
  if (!r.ok) {
    showError(`${what} refused — ${await refusal(r)}`);
    return r.status === 429 ? RATE_LIMITED : null;
  }
  const s = await r.json();
  setSession(s);
  return s;
}

// ------------------------------------------------------------------------------------------ session
const MODE = { idle: "idle", autonomous: "driving itself", teleop: "driven by hand", stopped: "stopped" };
function setSession(s) {
  if (!s) return;
  if (st.session && s.seq < st.session.seq) return;   // an older answer than the channel's event
  st.session = s;
  if (s.obstacles) setObstacles(s.obstacles);
  const m = $("mode");
  m.textContent = MODE[s.mode] || s.mode;
  m.className = `pill pill-${s.mode}`;
  m.dataset.mode = s.mode;
  const g = s.goal;
  const stop = g && g.stop_id && st.catalogue ? st.catalogue.stops.find((x) => x.stop_id === g.stop_id) : null;
  const where = g ? (stop ? stop.name : `x ${g.x_m.toFixed(1)} m, y ${g.y_m.toFixed(1)} m`) : "";
  const STATUS = { active: "going to", reached: "arrived at", cancelled: "stopped before" };
  $("goal").textContent = g ? `${STATUS[g.status] || g.status} ${where}` : "no goal";
  $("goal").dataset.status = g ? g.status : "";
  if (g && g.stop_id && g.stop_id !== st.stopId) { st.stopId = g.stop_id; renderMediaButtons(); }
  const sc = s.screen || {};
  $("screen-now").textContent = sc.media_id ? `The wide screen shows “${sc.title || sc.media_id}” beside the live video.`
    : "The wide screen shows the live video.";
  $("screen-now").dataset.media = sc.media_id || "";
  for (const b of $("media").querySelectorAll("button[data-media]")) {
    b.setAttribute("aria-pressed", String(b.dataset.media === (sc.media_id || "")));
  }
  for (const b of $("stops").querySelectorAll("button[data-stop]")) {
    b.setAttribute("aria-pressed", String(!!g && g.stop_id === b.dataset.stop && g.status === "active"));
  }
  scheduleDraw();
}

// ------------------------------------------------------------------------------------------ catalogue
function renderStops() {
  const stops = st.catalogue ? st.catalogue.stops : [];
  $("stops").replaceChildren(...stops.map((s) => {
    const b = el("button", "", { type: "button", className: "vg-btn", dataset: { stop: s.stop_id },
                                 "aria-pressed": "false", title: s.description || s.name });
    b.append(el("span", s.name, { className: "vg-btn-title" }));
    if (s.description) b.append(el("span", s.description, { className: "vg-btn-sub" }));
    b.addEventListener("click", () => {
      st.stopId = s.stop_id; renderMediaButtons();
      command(`going to ${s.name}`, "goal", { stop_id: s.stop_id });
    });
    return b;
  }));
  if (!stops.length) $("stops").append(el("p", "no stops in the catalogue", { className: "vg-hint" }));
}
function renderMediaButtons() {
  const c = st.catalogue;
  if (!c) return;
  const stop = c.stops.find((s) => s.stop_id === st.stopId);
  const ids = stop ? stop.media_ids : c.media.map((m) => m.media_id);
  $("media-stop").textContent = stop ? `· ${stop.name}` : "· all items";
  const current = st.session && st.session.screen ? st.session.screen.media_id : null;
  const buttons = ids.map((id) => c.media.find((m) => m.media_id === id)).filter(Boolean).map((m) => {
    const b = el("button", "", { type: "button", className: "vg-btn", dataset: { media: m.media_id },
                                 "aria-pressed": String(m.media_id === current),
                                 "aria-label": `Show “${m.title}” on the wide screen` });
    b.append(el("span", m.title, { className: "vg-btn-title" }), el("span", m.kind, { className: "vg-btn-sub" }));
    b.addEventListener("click", () => command(`showing ${m.title}`, "screen", { media_id: m.media_id }));
    return b;
  });
  const clear = el("button", "Live video only", { type: "button", className: "vg-btn vg-btn-clear", dataset: { media: "" },
                                                  "aria-pressed": String(!current),
                                                  "aria-label": "Clear the wide screen: the live video only" });
  clear.addEventListener("click", () => command("clearing the wide screen", "screen", { media_id: null }));
  $("media").replaceChildren(...buttons, clear);
}
async function loadCatalogue() {
  const r = await api(`${V}/stops`);
  if (!r.ok) throw new Error(`the museum's stops: ${await refusal(r)}`);
  st.catalogue = await r.json();
  renderStops(); renderMediaButtons();
  loadMap(st.catalogue.map_id);
}

// ------------------------------------------------------------------------------------------ map
async function loadMap(mapId) {
  if (!mapId || mapId === st.mapId) return;
  st.mapId = mapId;
  const path = `/api/v1/maps/${enc(mapId).replace(/%2F/g, "/")}`;
  try {
    const r = await api(path);
    if (!r.ok) { showError(`map ${mapId}: ${await refusal(r)}`); return; }
    st.map = await r.json();
    const img = await api(`${path}/image.png`);
    if (img.ok) st.mapImage = await createImageBitmap(await img.blob());
    st.view = null; scheduleDraw();
  } catch (e) { if (e.name !== "AuthError") showError(`map ${mapId}: ${e.message || e}`); }
}
function fitView(w, h) {
  let xs, ys;
  const stops = st.catalogue ? st.catalogue.stops : [];
  if (st.map && stops.length) {
    // the tour's part of the museum: the stops and the robot, with a margin
    xs = stops.map((p) => p.x_m); ys = stops.map((p) => p.y_m);
    if (st.nav.scan) { xs.push(st.nav.scan.pose.x_m); ys.push(st.nav.scan.pose.y_m); }
    xs = [Math.min(...xs) - 4, Math.max(...xs) + 4]; ys = [Math.min(...ys) - 4, Math.max(...ys) + 4];
  } else if (st.map) { xs = st.map.corners_xy_m.map((c) => c[0]); ys = st.map.corners_xy_m.map((c) => c[1]); }
  else if (st.nav.scan) { const p = st.nav.scan.pose; xs = [p.x_m - 8, p.x_m + 8]; ys = [p.y_m - 6, p.y_m + 6]; }
  else { xs = [-10, 10]; ys = [-7, 7]; }
  const x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(...ys), y1 = Math.max(...ys);
  st.view = { s: Math.min(w / (x1 - x0), h / (y1 - y0)) * 0.98, cx: (x0 + x1) / 2, cy: (y0 + y1) / 2, w, h };
}
const mapScale = () => st.view.s * st.zoom;
function toPx(x, y) {
  const v = st.view, s = mapScale();
  return [v.w / 2 + (x - v.cx) * s, v.h / 2 - (y - v.cy) * s];
}
function toWorld(u, v) {
  const w = st.view, s = mapScale();
  return [w.cx + (u - w.w / 2) / s, w.cy - (v - w.h / 2) / s];
}
// for the tests: map metres <-> CSS pixels of the map canvas
window.virgilGuide = { toPx: (x, y) => toPx(x, y), toWorld: (u, v) => toWorld(u, v) };

function arrow(ctx, u, v, th, r, fill) {
  ctx.save(); ctx.translate(u, v); ctx.rotate(-th);
  ctx.fillStyle = fill; ctx.strokeStyle = "#fff"; ctx.lineWidth = 1.5;
  ctx.beginPath(); ctx.moveTo(r * 1.4, 0); ctx.lineTo(-r, r * 0.8); ctx.lineTo(-r * 0.5, 0); ctx.lineTo(-r, -r * 0.8);
  ctx.closePath(); ctx.fill(); ctx.stroke(); ctx.restore();
}
function drawMap() {
  const { ctx, w, h } = fitCanvas(mapCanvas);
  if (!st.view || st.view.w !== w || st.view.h !== h) {
    const keep = st.view && st.map ? { cx: st.view.cx, cy: st.view.cy } : null;
    fitView(w, h);
    if (keep && st.zoom !== 1) Object.assign(st.view, keep);
  }
  ctx.fillStyle = "#9aa3ab"; ctx.fillRect(0, 0, w, h);
  const s = mapScale();
  if (st.map && st.mapImage) {
    const o = st.map.origin, [u, v] = toPx(o.x_m, o.y_m);
    ctx.save(); ctx.translate(u, v); ctx.rotate(-o.theta_rad); ctx.imageSmoothingEnabled = false;
    ctx.drawImage(st.mapImage, 0, -st.map.height_m * s, st.map.width_m * s, st.map.height_m * s);
    ctx.restore();
  }
  // the stops
  const nav = st.nav;
  // the stops: a dot each, and its name where it overlaps no other name (right, left, above, below; else none)
  const boxes = [];
  if (nav.scan) { const [u, v] = toPx(nav.scan.pose.x_m, nav.scan.pose.y_m); boxes.push([u - 12, v - 12, 24, 24]); }
  ctx.font = "600 12px system-ui, sans-serif";
  for (const sp of st.catalogue ? st.catalogue.stops : []) {
    const [u, v] = toPx(sp.x_m, sp.y_m);
    ctx.fillStyle = "rgba(21,101,192,0.9)"; ctx.beginPath(); ctx.arc(u, v, 6, 0, 2 * Math.PI); ctx.fill();
    const tw = ctx.measureText(sp.name).width + 6, th = 17;
    const spots = [[u + 9, v - 9], [u - 9 - tw, v - 9], [u - tw / 2, v - 28], [u - tw / 2, v + 10]];
    const free = spots.find(([x, y]) => x >= 0 && y >= 0 && x + tw <= w && y + th <= h &&
      !boxes.some((b) => x < b[0] + b[2] && b[0] < x + tw && y < b[1] + b[3] && b[1] < y + th));
    if (!free) continue;
    boxes.push([free[0], free[1], tw, th]);
    ctx.fillStyle = "rgba(255,255,255,0.85)"; ctx.fillRect(free[0], free[1], tw, th);
    ctx.fillStyle = "#0d2740"; ctx.fillText(sp.name, free[0] + 3, free[1] + 13);
  }
  const path = nav.path && nav.path.status === "active" ? nav.path.waypoints_xy_m : [];
  if (path.length > 1) {
    ctx.strokeStyle = "#1565c0"; ctx.lineWidth = 3; ctx.beginPath();
    path.forEach(([x, y], i) => { const [u, v] = toPx(x, y); if (i) ctx.lineTo(u, v); else ctx.moveTo(u, v); });
    ctx.stroke();
  }
  const g = st.session && st.session.goal && st.session.goal.status === "active" ? st.session.goal : null;
  if (g) {
    const [u, v] = toPx(g.x_m, g.y_m);
    ctx.strokeStyle = "#6a1b9a"; ctx.lineWidth = 3;
    ctx.beginPath(); ctx.moveTo(u - 8, v - 8); ctx.lineTo(u + 8, v + 8); ctx.moveTo(u + 8, v - 8); ctx.lineTo(u - 8, v + 8); ctx.stroke();
  }
  if (nav.scan) {
    const p = nav.scan.pose, [u, v] = toPx(p.x_m, p.y_m);
    arrow(ctx, u, v, p.theta_rad, Math.max(9, 0.3 * s), "#c62828");
  }
  if (st.drag && st.poseMode) {
    const [u, v] = toPx(st.drag.x, st.drag.y);
    arrow(ctx, u, v, st.drag.th, 12, "rgba(46,125,50,0.9)");
  }
  if (!nav.scan) {
    ctx.fillStyle = "#1b2631"; ctx.font = "16px system-ui, sans-serif"; ctx.textAlign = "center";
    ctx.fillText(`waiting for ${rid || "the robot"}'s position…`, w / 2, h / 2); ctx.textAlign = "start";
  }
  const d = mapCanvas.dataset;
  d.mapLoaded = st.mapImage ? "1" : "0";
  d.pathPoints = String(path.length);
  d.pathStatus = nav.path ? nav.path.status : "";
  if (nav.scan) { d.x = nav.scan.pose.x_m.toFixed(3); d.y = nav.scan.pose.y_m.toFixed(3); }
}

// the map's pointer: a tap sends a goal; in pose mode, press where the robot is and drag towards its heading
function canvasXY(e) {
  const r = mapCanvas.getBoundingClientRect();
  return [e.clientX - r.left, e.clientY - r.top];
}
mapCanvas.addEventListener("pointerdown", (e) => {
  if (!st.view || !rid) return;
  const [u, v] = canvasXY(e);
  const [x, y] = toWorld(u, v);
  st.drag = { x, y, th: 0, u, v, moved: false, id: e.pointerId };
  if (st.poseMode) mapCanvas.setPointerCapture(e.pointerId);
  scheduleDraw();
});
mapCanvas.addEventListener("pointermove", (e) => {
  if (!st.drag || st.drag.id !== e.pointerId || !st.poseMode) return;
  const [u, v] = canvasXY(e);
  if (Math.hypot(u - st.drag.u, v - st.drag.v) > 6) { st.drag.moved = true; st.drag.th = Math.atan2(-(v - st.drag.v), u - st.drag.u); }
  scheduleDraw();
});
function endDrag(e, cancelled) {
  const d = st.drag;
  if (!d || d.id !== e.pointerId) return;
  st.drag = null;
  scheduleDraw();
  if (cancelled) return;
  if (st.poseMode) {
    setPoseMode(false);
    command("initial pose", "initial-pose", { x_m: d.x, y_m: d.y, theta_rad: d.th });
  } else {
    const [u, v] = canvasXY(e);
    if (Math.hypot(u - d.u, v - d.v) > 12) return;   // a drag, not a tap
    st.stopId = null; renderMediaButtons();
    command("goal", "goal", { x_m: d.x, y_m: d.y, theta_rad: 0 });
  }
}
mapCanvas.addEventListener("pointerup", (e) => endDrag(e, false));
mapCanvas.addEventListener("pointercancel", (e) => endDrag(e, true));
mapCanvas.addEventListener("wheel", (e) => {
  e.preventDefault();
  if (!st.view) return;
  const [u, v] = canvasXY(e), [x, y] = toWorld(u, v);
  st.zoom = Math.min(20, Math.max(0.3, st.zoom * (e.deltaY < 0 ? 1.25 : 0.8)));
  st.view.cx = x; st.view.cy = y;
  scheduleDraw();
}, { passive: false });
function setPoseMode(on) {
  st.poseMode = on;
  $("pose-mode").setAttribute("aria-pressed", String(on));
  $("pose-mode").textContent = on ? "Cancel" : "Initial pose";
  mapCanvas.classList.toggle("vg-posing", on);
  $("map-hint").textContent = on ? "Press where the robot really is and drag towards where it faces."
    : "Tap the map to send the robot there.";
}
$("pose-mode").addEventListener("click", () => setPoseMode(!st.poseMode));
function zoomBy(k) {
  if (!st.view) return;
  st.zoom = Math.min(20, Math.max(0.3, st.zoom * k));
  if (st.nav.scan) { st.view.cx = st.nav.scan.pose.x_m; st.view.cy = st.nav.scan.pose.y_m; }
  scheduleDraw();
}
$("zoom-in").addEventListener("click", () => zoomBy(1.5));
$("zoom-out").addEventListener("click", () => zoomBy(1 / 1.5));
$("zoom-fit").addEventListener("click", () => { st.zoom = 1; st.view = null; scheduleDraw(); });

// ------------------------------------------------------------------------------------------ laser + obstacles
const SECTOR = { front: "ahead", left: "left", right: "right", back: "behind" };
function localPanel(scan) {
  // the same sectors as the service's panel, from the nav scan (used only while the channel sends none)
  const best = {};
  scan.ranges_m.forEach((r, i) => {
    if (r === null || !(r > 0) || r > scan.range_max_m) return;
    const b = Math.atan2(Math.sin(scan.angle_min_rad + i * scan.angle_increment_rad), Math.cos(scan.angle_min_rad + i * scan.angle_increment_rad));
    const a = Math.abs(b);
    const name = a <= Math.PI / 4 ? "front" : a >= 3 * Math.PI / 4 ? "back" : b > 0 ? "left" : "right";
    if (!best[name] || r < best[name]) best[name] = r;
  });
  const sectors = ["front", "left", "right", "back"].map((n) => {
    const c = best[n] === undefined ? null : Math.round((best[n] - 0.25) * 1000) / 1000;
    return { sector: n, clearance_m: c, too_close: c !== null && c < 0.5 };
  });
  return { sectors, too_close: sectors.some((s) => s.too_close), local: true };
}
function setObstacles(panel) {
  if (!panel) return;
  st.obstacles = panel;
  if (!panel.local) st.obstaclesAt = Date.now();
  const front = panel.sectors.find((s) => s.sector === "front");
  const ahead = front && front.too_close;
  const b = $("blocked");
  const text = ahead ? "Blocked ahead: obstacle in front"
    : panel.too_close ? "Obstacle close by — drive with care" : "Clear around the robot";
  if (b.textContent !== text) b.textContent = text;   // a status region: announced only when it changes
  b.className = "vg-blocked " + (ahead ? "bad" : panel.too_close ? "warn" : "ok");
  b.dataset.blocked = ahead ? "1" : "0";
  $("obstacles").dataset.source = panel.local ? "scan" : "channel";
  $("obstacles").replaceChildren(...panel.sectors.map((s) => el("li",
    `${SECTOR[s.sector] || s.sector}: ${s.clearance_m === null ? "nothing seen" : `${s.clearance_m.toFixed(2)} m`}`,
    { className: s.too_close ? "bad" : "", dataset: { sector: s.sector } })));
}
function drawLaser() {
  const { ctx, w, h } = fitCanvas(laserCanvas);
  ctx.fillStyle = "#0b1219"; ctx.fillRect(0, 0, w, h);
  const scan = st.nav.scan;
  const range = 4;   // metres shown to the edge
  const cx = w / 2, cy = h / 2, s = Math.min(w, h) / 2 / range;
  ctx.strokeStyle = "#2a3a4a"; ctx.lineWidth = 1; ctx.fillStyle = "#5d7284"; ctx.font = "11px system-ui, sans-serif";
  for (let r = 1; r <= range; r++) {
    ctx.beginPath(); ctx.arc(cx, cy, r * s, 0, 2 * Math.PI); ctx.stroke();
    ctx.fillText(`${r} m`, cx + 3, cy - r * s + 12);
  }
  // the too-close disc (robot radius + warning clearance)
  ctx.fillStyle = st.obstacles && st.obstacles.too_close ? "rgba(239,78,78,0.25)" : "rgba(55,200,113,0.12)";
  ctx.beginPath(); ctx.arc(cx, cy, 0.75 * s, 0, 2 * Math.PI); ctx.fill();
  if (scan) {
    ctx.fillStyle = "#ff6b5b";
    scan.ranges_m.forEach((r, i) => {
      if (r === null || !(r > 0) || r > scan.range_max_m) return;
      const a = scan.angle_min_rad + i * scan.angle_increment_rad;   // robot frame, CCW from ahead
      const u = cx - r * Math.sin(a) * s, v = cy - r * Math.cos(a) * s;   // ahead is up
      if (u >= 0 && u <= w && v >= 0 && v <= h) ctx.fillRect(u - 1.5, v - 1.5, 3, 3);
    });
  } else {
    ctx.fillStyle = "#8aa0b4"; ctx.textAlign = "center"; ctx.fillText("no laser scan yet", cx, h - 10); ctx.textAlign = "start";
  }
  // the robot, facing up
  ctx.fillStyle = "#dce6ef";
  ctx.beginPath(); ctx.moveTo(cx, cy - 0.45 * s); ctx.lineTo(cx + 0.25 * s, cy + 0.25 * s); ctx.lineTo(cx - 0.25 * s, cy + 0.25 * s);
  ctx.closePath(); ctx.fill();
  laserCanvas.dataset.scanPoints = scan ? String(scan.ranges_m.filter((r) => r !== null && r > 0).length) : "0";
}

let drawPending = false;
function scheduleDraw() {
  if (drawPending) return;
  drawPending = true;
  requestAnimationFrame(() => { drawPending = false; drawMap(); drawLaser(); });
}
window.addEventListener("resize", scheduleDraw);

// ------------------------------------------------------------------------------------------ teleoperation
const SPEED = { v: 0.3, w: 0.5 };   // m/s, rad/s: within the API's limits (0.4, 0.5)
// each step lasts STEP_S (the dead-man time if the page dies) and is repeated every REPEAT_MS while held: 1.7
// requests/s, under the API's rate limit per token (CLOUDNAV_API_RATE_PER_MIN, 120 by default), so holding a
// button does not empty the token's bucket and leave STOP refused with 429
const STEP_S = 1.0, REPEAT_MS = 600;
let held = null;
let inflight = null;   // the teleop step on its way: no second one is sent meanwhile (a slow link does not queue them)
function teleopStep(b) {
  if (inflight) return;
  inflight = command("teleoperation", "teleop", { v_mps: SPEED.v * Number(b.dataset.v),
                                                  w_radps: SPEED.w * Number(b.dataset.w), duration_s: STEP_S })
    .finally(() => { inflight = null; });
}
/** Stop at once, and once more after a teleop step that was still on its way (it may reach the robot later). */
async function stopNow(what) {
  const pending = inflight;
  let answer = await command(what, "stop");
  if (pending) { await pending; answer = await command(what, "stop"); }
  // refused for the rate limit: try again (the bucket refills within a second) for up to 10 s
  for (let i = 0; answer === RATE_LIMITED && i < 20; i++) {
    await new Promise((ok) => setTimeout(ok, 500));
    answer = await command(`${what} (again)`, "stop");
  }
}
function press(b, e) {
  if (held) release(false);
  if (e) { e.preventDefault(); try { b.setPointerCapture(e.pointerId); } catch (err) { /* synthetic */ } }
  held = { b, timer: setInterval(() => teleopStep(b), REPEAT_MS) };
  b.classList.add("vg-held");
  document.body.dataset.teleop = "held";
  teleopStep(b);
}
function release(sendStop = true) {
  if (!held) return;
  clearInterval(held.timer);
  held.b.classList.remove("vg-held");
  held = null;
  document.body.dataset.teleop = "released";
  if (sendStop) stopNow("stop");
}
for (const b of document.querySelectorAll(".vg-dir")) {
  b.addEventListener("pointerdown", (e) => press(b, e));
  b.addEventListener("pointerup", () => release());
  b.addEventListener("pointercancel", () => release());
  b.addEventListener("lostpointercapture", () => release());
  b.addEventListener("contextmenu", (e) => e.preventDefault());   // a long press is not a menu
  b.addEventListener("keydown", (e) => { if ((e.key === " " || e.key === "Enter") && !e.repeat) { e.preventDefault(); press(b); } });
  b.addEventListener("keyup", (e) => { if (e.key === " " || e.key === "Enter") release(); });
}
window.addEventListener("blur", () => release());
document.addEventListener("visibilitychange", () => { if (document.hidden) release(); });

$("stop").addEventListener("click", () => { release(false); stopNow("STOP"); });

// the camera's pan/tilt
const PT_STEP = 0.3;
for (const b of document.querySelectorAll(".vg-pantilt button")) {
  b.addEventListener("click", () => {
    const s = st.session || { pan_rad: 0, tilt_rad: 0 };
    let pan = s.pan_rad, tilt = s.tilt_rad;
    if (b.dataset.centre) { pan = 0; tilt = 0; }
    if (b.dataset.pan) pan = Math.max(-3.1, Math.min(3.1, pan + PT_STEP * Number(b.dataset.pan)));
    if (b.dataset.tilt) tilt = Math.max(-1.5, Math.min(1.5, tilt + PT_STEP * Number(b.dataset.tilt)));
    command("camera", "camera", { pan_rad: pan, tilt_rad: tilt });
  });
}

// ------------------------------------------------------------------------------------------ streams
function onChannel(m) {
  if (m.type === "snapshot") { st.session = null; setSession(m.session); setObstacles(m.obstacles); }
  else if (m.type === "event") { setSession(m.session); }
  else if (m.type === "obstacles") { setObstacles(m); scheduleDraw(); }
}
function onNav(m) {
  if (m.type === "snapshot") { st.nav = {}; for (const t of ["scan", "path", "goal"]) st.nav[t] = m[t]; }
  else if (m.type === "delta") st.nav[m.topic] = m.data;
  else return;
  const scan = st.nav.scan;
  if (scan && Date.now() - st.obstaclesAt > 2000) setObstacles(localPanel(scan));
  scheduleDraw();
}
let startTimer = null;
async function start() {
  clearTimeout(startTimer);
  for (const s of st.streams) s.close();
  st.streams = [];
  if (!rid) { pickRobot($("pick")); return; }
  $("robot-name").textContent = rid;
  document.title = `Virgil guide — ${rid}`;
  try { await loadCatalogue(); } catch (e) {
    if (e.name === "AuthError") return;
    showError(`${e.message || e} — trying again`); startTimer = setTimeout(start, 3000); return;
  }
  const ended = (what) => (ev) => showError(`${what}: ${ev.reason || `closed (${ev.code})`}`);
  st.streams.push(stream(`${V}/channel?app=guide&robot_id=${enc(rid)}`,
    { onMessage: onChannel, onState: (live) => links.set("guide channel", live), onEnd: ended("guide channel") }));
  st.streams.push(stream(`/api/v1/robots/${enc(rid)}/nav`,
    { onMessage: onNav, onState: (live) => links.set("robot view", live), onEnd: ended("robot view") }));
  st.streams.push(followCamera(rid, $("camera"), { ageEl: $("camera-age"), waitEl: $("camera-wait"),
                                                   onState: (live) => links.set("camera", live) }));
  scheduleDraw();
}
boot(start);
