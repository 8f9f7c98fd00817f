// CloudNav operator dashboard: live fleet map, fleet table, alerts, commands. No external resources.
"use strict";

const state = { agents: new Map(), trails: new Map(), selected: null, view: null, ws: null, retry: 0 };
const $ = (id) => document.getElementById(id);
const keyOf = (a) => `${a.kind}/${a.id}`;

function token() {
  const m = location.hash.match(/token=([^&]+)/);
  if (m) { sessionStorage.setItem("cloudnav.token", decodeURIComponent(m[1])); history.replaceState(null, "", location.pathname); }
  return sessionStorage.getItem("cloudnav.token");
}

function askToken() {
  $("token-form").hidden = false;
  $("token-form").onsubmit = (e) => {
    e.preventDefault();
    sessionStorage.setItem("cloudnav.token", $("token-input").value.trim());
    $("token-form").hidden = true;
    connect();
  };
}

// ------------------------------------------------------------------ stream
function connect() {
  const t = token();
  if (!t) { askToken(); return; }
  const proto = location.protocol === "https:" ? "wss" : "ws";
  const ws = new WebSocket(`${proto}://${location.host}/api/v1/fleet?token=${encodeURIComponent(t)}`);
  state.ws = ws;
  ws.onopen = () => { state.retry = 0; setStream(true); };
  ws.onmessage = (ev) => handle(JSON.parse(ev.data));
  ws.onclose = (ev) => {
    setStream(false);
    if (ev.code === 4401 || ev.code === 4403 || ev.code === 1008) { sessionStorage.removeItem("cloudnav.token"); askToken(); return; }
    const delay = Math.min(10000, 500 * 2 ** state.retry++);
    setTimeout(connect, delay);
  };
}

function setStream(on) {
  const el = $("stream-state");
  el.textContent = on ? "live" : "offline";
  el.className = "pill " + (on ? "pill-on" : "pill-off");
}

function handle(msg) {
  if (msg.type === "snapshot") {
    state.agents.clear();
    msg.agents.forEach(upsert);
    $("alerts").innerHTML = "";
    (msg.events || []).slice().reverse().forEach(addAlert);
  } else if (msg.type === "delta") {
    msg.agents.forEach(upsert);
  } else if (msg.type === "event") {
    addAlert(msg.event);
  }
  renderTable();
  renderBanner();
}

function position(a) {
  const t = a.telemetry;
  if (!t || t.lat_deg == null || t.lon_deg == null) return null;
  return [t.lat_deg, t.lon_deg];
}

function upsert(a) {
  const k = keyOf(a);
  state.agents.set(k, a);
  const p = position(a);
  if (!p) return;
  const trail = state.trails.get(k) || [];
  const last = trail[trail.length - 1];
  if (!last || last[0] !== p[0] || last[1] !== p[1]) trail.push(p);
  if (trail.length > 300) trail.shift();
  state.trails.set(k, trail);
}

// ------------------------------------------------------------------- table
function fmt(x, d = 1) { return x == null || Number.isNaN(x) ? "–" : Number(x).toFixed(d); }

function renderTable() {
  const body = $("fleet").querySelector("tbody");
  const rows = [...state.agents.values()].sort((a, b) => keyOf(a).localeCompare(keyOf(b)));
  body.innerHTML = "";
  for (const a of rows) {
    const t = a.telemetry || {};
    const tr = document.createElement("tr");
    tr.dataset.agent = keyOf(a);
    if (state.selected === keyOf(a)) tr.className = "selected";
    const motion = a.kind === "uav" ? `${fmt(t.alt_rel_m)} m` : `${fmt(t.v_mps, 2)} m/s`;
    const mode = a.kind === "uav" ? `${t.mode || "–"}${t.armed ? " · armed" : ""}${t.contingency ? " · " + t.contingency : ""}`
                                  : `${t.mode || "–"}${t.stop_reason ? " · " + t.stop_reason : ""}`;
    const link = a.link.state;
    tr.innerHTML = `<td class="id">${a.id}</td><td>${a.kind}</td><td class="mode">${mode}</td><td>${motion}</td>` +
      `<td class="battery">${fmt(t.battery_pct, 0)}%</td>` +
      `<td class="link" data-state="${link}"><span class="link-${link}">${link}</span></td>` +
      `<td class="rtt">${a.link.rtt_ms == null ? "–" : fmt(a.link.rtt_ms, 0) + " ms"}</td>`;
    tr.onclick = () => select(keyOf(a));
    body.appendChild(tr);
  }
}

function renderBanner() {
  const bad = [...state.agents.values()].filter((a) => a.link.state !== "connected");
  const el = $("banner");
  el.hidden = bad.length === 0;
  el.textContent = bad.map((a) => `${a.id}: link ${a.link.state}`).join(" · ");
}

function addAlert(ev) {
  const li = document.createElement("li");
  li.className = ev.severity;
  const when = new Date(ev.t_unix_s * 1000).toLocaleTimeString();
  li.textContent = `${when} ${ev.source_id} ${ev.name}: ${ev.message}`;
  $("alerts").prepend(li);
  while ($("alerts").children.length > 100) $("alerts").lastChild.remove();
}

// ---------------------------------------------------------------- commands
function select(k) {
  state.selected = k;
  const a = state.agents.get(k);
  $("commands").hidden = !a;
  if (!a) return;
  $("selected").textContent = a.id;
  $("uav-commands").hidden = a.kind !== "uav";
  $("robot-commands").hidden = a.kind !== "robot";
  renderTable();
}

async function command(name) {
  const a = state.agents.get(state.selected);
  if (!a) return;
  const params = name === "takeoff" ? { altitude_m: 30 } : {};
  const path = a.kind === "uav" ? `vehicles/${a.id}` : `robots/${a.id}`;
  $("command-result").textContent = `${name}: sending…`;
  try {
    const r = await fetch(`/api/v1/${path}/commands`, {
      method: "POST",
      headers: { "Content-Type": "application/json", Authorization: `Bearer ${token()}` },
      body: JSON.stringify({ name, params }),
    });
    const body = await r.json();
    $("command-result").textContent = `${name}: ${r.status} ${body.result || ""} ${body.message || JSON.stringify(body.detail || "")}`;
  } catch (e) {
    $("command-result").textContent = `${name}: ${e}`;
  }
}

document.querySelectorAll("#commands button").forEach((b) => { b.onclick = () => command(b.dataset.cmd); });

// --------------------------------------------------------------------- map
const COLORS = { connected: "#37c871", degraded: "#f0b429", disconnected: "#ef4e4e" };

function fitView(points) {
  // a local equirectangular frame, grown (never shrunk) to keep every agent in view
  let [minLat, maxLat, minLon, maxLon] = [Infinity, -Infinity, Infinity, -Infinity];
  for (const [la, lo] of points) { minLat = Math.min(minLat, la); maxLat = Math.max(maxLat, la); minLon = Math.min(minLon, lo); maxLon = Math.max(maxLon, lo); }
  const v = state.view;
  if (v && minLat >= v.minLat && maxLat <= v.maxLat && minLon >= v.minLon && maxLon <= v.maxLon) return v;
  const padLat = Math.max(0.0004, (maxLat - minLat) * 0.3), padLon = Math.max(0.0008, (maxLon - minLon) * 0.3);
  state.view = { minLat: minLat - padLat, maxLat: maxLat + padLat, minLon: minLon - padLon, maxLon: maxLon + padLon };
  return state.view;
}

function draw() {
  const c = $("map"), g = c.getContext("2d");
  g.fillStyle = "#0b1219"; g.fillRect(0, 0, c.width, c.height);
  const pts = [...state.agents.values()].map(position).filter(Boolean);
  const markers = [];
  if (pts.length) {
    const v = fitView(pts);
    const midLat = (v.minLat + v.maxLat) / 2;
    const mPerDegLat = 111320, mPerDegLon = 111320 * Math.cos(midLat * Math.PI / 180);
    const wM = (v.maxLon - v.minLon) * mPerDegLon, hM = (v.maxLat - v.minLat) * mPerDegLat;
    const s = Math.min(c.width / wM, c.height / hM);
    const ox = (c.width - wM * s) / 2, oy = (c.height - hM * s) / 2;
    const px = ([la, lo]) => [ox + (lo - v.minLon) * mPerDegLon * s, c.height - oy - (la - v.minLat) * mPerDegLat * s];
    // grid every 50 m
    g.strokeStyle = "#16222e"; g.lineWidth = 1;
    for (let x = 0; x < wM; x += 50) { g.beginPath(); g.moveTo(ox + x * s, 0); g.lineTo(ox + x * s, c.height); g.stroke(); }
    for (let y = 0; y < hM; y += 50) { g.beginPath(); g.moveTo(0, c.height - oy - y * s); g.lineTo(c.width, c.height - oy - y * s); g.stroke(); }
    g.fillStyle = "#8aa0b4"; g.font = "12px system-ui"; g.fillRect(16, c.height - 20, 50 * s, 3); g.fillText("50 m", 16, c.height - 26);
    for (const [k, a] of state.agents) {
      const p = position(a);
      if (!p) continue;
      const trail = state.trails.get(k) || [];
      g.strokeStyle = "#2b4156"; g.beginPath();
      trail.forEach((q, i) => { const [x, y] = px(q); if (i) g.lineTo(x, y); else g.moveTo(x, y); });
      g.stroke();
      const [x, y] = px(p);
      const color = COLORS[a.link.state] || "#888";
      g.fillStyle = color; g.strokeStyle = state.selected === k ? "#fff" : "#0b1219"; g.lineWidth = 2;
      const t = a.telemetry;
      if (a.kind === "uav") {
        const hd = (t.heading_deg || 0) * Math.PI / 180;
        g.save(); g.translate(x, y); g.rotate(hd); g.beginPath(); g.moveTo(0, -11); g.lineTo(8, 8); g.lineTo(-8, 8); g.closePath(); g.fill(); g.stroke(); g.restore();
      } else {
        g.beginPath(); g.arc(x, y, 7, 0, 2 * Math.PI); g.fill(); g.stroke();
        const th = t.theta_rad || 0; g.strokeStyle = color; g.beginPath(); g.moveTo(x, y); g.lineTo(x + 12 * Math.cos(th), y - 12 * Math.sin(th)); g.stroke();
      }
      g.fillStyle = "#dce6ef"; g.fillText(a.id + (a.kind === "uav" ? ` ${fmt(t.alt_rel_m, 0)} m` : ""), x + 10, y - 8);
      markers.push({ key: k, x: Math.round(x * 10) / 10, y: Math.round(y * 10) / 10, link: a.link.state });
    }
  }
  c.dataset.markers = JSON.stringify(markers);
  requestAnimationFrame(draw);
}

connect();
requestAnimationFrame(draw);
