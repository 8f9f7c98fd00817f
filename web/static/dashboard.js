// CloudNav operator dashboard: live fleet map, fleet table, alerts, commands. No external resources.
// Every string from an agent (ids, modes, messages) is written as text, never parsed as HTML.
import { $, api, boot, detail, el, fitCanvas, showStreamState, stream } from "/static/common.js";

const state = { agents: new Map(), trails: new Map(), selected: null, view: null, stream: null };
const keyOf = (a) => `${a.kind}/${a.id}`;

// ------------------------------------------------------------------ stream
function connect() {
  if (state.stream) state.stream.close();
  state.stream = stream("/api/v1/fleet", { onMessage: handle, onState: setStream });
}

function setStream(on) { showStreamState($("stream-state"), on); }

function handle(msg) {
  if (msg.type === "snapshot") {
    state.agents.clear();
    msg.agents.forEach(upsert);
    $("alerts").replaceChildren();
    (msg.events || []).slice().reverse().forEach(addAlert);
  } else if (msg.type === "delta") {
    msg.agents.forEach(upsert);
  } else if (msg.type === "event") {
    addAlert(msg.event);
    const ev = msg.event;  // a retired agent leaves the registry: no delta says so
    if (ev.name === "agent.retired" && ev.data) state.agents.delete(keyOf({ kind: ev.data.kind, id: ev.source_id }));
  }
  renderTable();
  renderBanner();
  if (state.selected) renderHold(state.agents.get(state.selected));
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

// the words next to an agent's own mode strings (those are shown as sent)
const CONTINGENCY = { hold: "link lost: holding position", return: "link lost: returning home", land: "link lost: landing" };

function modeText(a) {
  const t = a.telemetry || {};
  const parts = [t.mode || "–"];
  if (a.kind === "uav") {
    if (t.armed) parts.push("armed");
    if (t.contingency) parts.push(CONTINGENCY[t.contingency] ? `${CONTINGENCY[t.contingency]} (${t.contingency})` : t.contingency);
  } else if (t.stop_reason) {
    parts.push(`stopped: ${t.stop_reason}`);
  }
  if (a.hold) parts.push(`held by ${a.hold.holder}`);
  return parts.join(" · ");
}

// rows are updated in place (not rebuilt), so a tap on a row is not lost to a telemetry update
const rowsByKey = new Map();

function row(k) {
  let tr = rowsByKey.get(k);
  if (!tr) {
    tr = el("tr", "", { dataset: { agent: k } });
    const linkCell = el("td", "", { className: "link" });
    linkCell.append(el("span"));
    tr.append(el("td", "", { className: "id" }), el("td", "", { className: "kind" }), el("td", "", { className: "mode" }),
              el("td", "", { className: "motion" }), el("td", "", { className: "battery" }), linkCell,
              el("td", "", { className: "rtt" }));
    tr.addEventListener("click", () => select(k));
    rowsByKey.set(k, tr);
  }
  return tr;
}

function setText(node, text) { if (node.textContent !== text) node.textContent = text; }

function renderTable() {
  const body = $("fleet").querySelector("tbody");
  const agents = [...state.agents.values()].sort((a, b) => keyOf(a).localeCompare(keyOf(b)));
  const rows = agents.map((a) => {
    const k = keyOf(a), t = a.telemetry || {}, tr = row(k);
    const [id, kind, mode, motion, battery, link, rtt] = tr.children;
    tr.className = state.selected === k ? "selected" : "";
    setText(id, a.id);
    setText(kind, a.kind === "uav" ? "drone" : a.kind);
    setText(mode, modeText(a));
    setText(motion, a.kind === "uav" ? `${fmt(t.alt_rel_m)} m` : `${fmt(t.v_mps, 2)} m/s`);
    setText(battery, `${fmt(t.battery_pct, 0)}%`);
    link.dataset.state = a.link.state;
    link.firstChild.className = `link-${a.link.state}`;
    setText(link.firstChild, a.link.state);
    setText(rtt, a.link.rtt_ms == null ? "–" : fmt(a.link.rtt_ms, 0) + " ms");
    return tr;
  });
  for (const [k, tr] of rowsByKey) if (!state.agents.has(k)) { tr.remove(); rowsByKey.delete(k); }
  const same = rows.length === body.children.length && rows.every((tr, i) => body.children[i] === tr);
  if (!same) body.replaceChildren(...rows);
}

function renderBanner() {
  const bad = [...state.agents.values()].filter((a) => a.link.state !== "connected");
  const b = $("banner");
  b.hidden = bad.length === 0;
  b.textContent = bad.map((a) => `${a.id}: link ${a.link.state}`).join(" · ");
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
  renderHold(a);
  renderTable();
}

// an operator's command holds the agent: automatic missions and goals are refused until it is released
function renderHold(a) {
  const h = a && a.hold;
  $("hold").hidden = !h;
  $("hold-text").textContent = h
    ? `held by ${h.holder} since ${new Date(h.since_unix_s * 1000).toLocaleTimeString()} (${h.command}): automatic missions and goals refused `
    : "";
}

async function release() {
  const a = state.agents.get(state.selected);
  if (!a) return;
  const path = a.kind === "uav" ? `vehicles/${encodeURIComponent(a.id)}` : `robots/${encodeURIComponent(a.id)}`;
  const out = $("command-result");
  try {
    const r = await api(`/api/v1/${path}/release`, { method: "POST" });
    out.textContent = r.ok ? "released: automatic missions and goals may resume" : `release: ${r.status} ${detail(await r.json())}`;
  } catch (e) {
    out.textContent = `release: ${e.message || e}`;
  }
}
$("release").addEventListener("click", () => release());

async function command(name) {
  const a = state.agents.get(state.selected);
  if (!a) return;
  const params = name === "takeoff" ? { altitude_m: 30 } : {};
  const path = a.kind === "uav" ? `vehicles/${encodeURIComponent(a.id)}` : `robots/${encodeURIComponent(a.id)}`;
  const out = $("command-result");
  out.textContent = `${name}: sending…`;
  try {
    const r = await api(`/api/v1/${path}/commands`, {
      method: "POST",
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify({ name, params }),
    });
    const body = await r.json();
    out.textContent = `${name}: ${r.status} ${body.result || ""} ${body.error || body.detail ? detail(body) : body.message || ""}`;
  } catch (e) {
    out.textContent = `${name}: ${e.message || e}`;
  }
}

document.querySelectorAll("#commands button[data-cmd]").forEach((b) => b.addEventListener("click", () => command(b.dataset.cmd)));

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

// an agent's label beside its marker, on the first side where it overlaps no label drawn before
function label(g, text, x, y, W, H, placed) {
  const tw = g.measureText(text).width;
  const spots = [[x + 10, y - 8], [x + 10, y + 18], [x - 10 - tw, y - 8], [x - 10 - tw, y + 18]];
  const box = ([lx, ly]) => ({ x0: lx - 2, x1: lx + tw + 2, y0: ly - 12, y1: ly + 3 });
  const free = (b) => b.x0 >= 0 && b.x1 <= W && b.y0 >= 0 && b.y1 <= H
    && placed.every((q) => b.x1 < q.x0 || b.x0 > q.x1 || b.y1 < q.y0 || b.y0 > q.y1);
  const spot = spots.find((sp) => free(box(sp))) || spots[0];
  placed.push(box(spot));
  g.fillStyle = "#dce6ef";
  g.fillText(text, spot[0], spot[1]);
}

function draw() {
  const c = $("map");
  if (!c.clientWidth || !c.clientHeight) { requestAnimationFrame(draw); return; }
  const { ctx: g, w: W, h: H } = fitCanvas(c);   // drawn in CSS pixels
  g.fillStyle = "#0b1219"; g.fillRect(0, 0, W, H);
  const pts = [...state.agents.values()].map(position).filter(Boolean);
  const markers = [];
  g.font = "12px system-ui, sans-serif";
  if (!pts.length) {
    g.fillStyle = "#8aa0b4";
    g.fillText(state.agents.size ? "no agent reports a position yet" : "waiting for the fleet…", 16, 28);
  } else {
    const v = fitView(pts);
    const midLat = (v.minLat + v.maxLat) / 2;
    const mPerDegLat = 111320, mPerDegLon = 111320 * Math.cos(midLat * Math.PI / 180);
    const wM = (v.maxLon - v.minLon) * mPerDegLon, hM = (v.maxLat - v.minLat) * mPerDegLat;
    const s = Math.min(W / wM, H / hM);
    const ox = (W - wM * s) / 2, oy = (H - hM * s) / 2;
    const px = ([la, lo]) => [ox + (lo - v.minLon) * mPerDegLon * s, H - oy - (la - v.minLat) * mPerDegLat * s];
    // grid every 50 m
    g.strokeStyle = "#16222e"; g.lineWidth = 1;
    for (let x = 0; x < wM; x += 50) { g.beginPath(); g.moveTo(ox + x * s, 0); g.lineTo(ox + x * s, H); g.stroke(); }
    for (let y = 0; y < hM; y += 50) { g.beginPath(); g.moveTo(0, H - oy - y * s); g.lineTo(W, H - oy - y * s); g.stroke(); }
    g.fillStyle = "#8aa0b4"; g.fillRect(16, H - 20, 50 * s, 3); g.fillText("50 m", 16, H - 26);
    // labels keep clear of every marker, and of the labels drawn before them
    const placed = [...state.agents.values()].map(position).filter(Boolean).map(px)
      .map(([x, y]) => ({ x0: x - 7, x1: x + 7, y0: y - 11, y1: y + 8 }));
    for (const [k, a] of state.agents) {
      const p = position(a);
      if (!p) continue;
      const trail = state.trails.get(k) || [];
      g.strokeStyle = "#2b4156"; g.lineWidth = 1; g.beginPath();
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
      label(g, a.id + (a.kind === "uav" ? ` ${fmt(t.alt_rel_m, 0)} m` : ""), x, y, W, H, placed);
      markers.push({ key: k, x: Math.round(x * 10) / 10, y: Math.round(y * 10) / 10, link: a.link.state });
    }
  }
  c.dataset.markers = JSON.stringify(markers);
  requestAnimationFrame(draw);
}

// tap or click a marker on the map to select that agent
$("map").addEventListener("click", (e) => {
  const r = $("map").getBoundingClientRect();
  const x = e.clientX - r.left, y = e.clientY - r.top;
  let best = null, bestD = 24;
  for (const m of JSON.parse($("map").dataset.markers || "[]")) {
    const d = Math.hypot(m.x - x, m.y - y);
    if (d < bestD) { best = m.key; bestD = d; }
  }
  if (best) select(best);
});

// ---------------------------------------------------------------- services
// The Courier service today (since local midnight): visits, mean waiting and escort times, failures by
// reason and the robots' states, from GET /api/v1/courier/metrics (computed from the store), every 10 s.
const SERVICES_PERIOD_MS = 10_000;
let servicesTimer = null;

function duration(d) {
  if (!d || d.mean_s == null) return "–";
  const t = d.mean_s < 90 ? `${d.mean_s.toFixed(0)} s` : `${(d.mean_s / 60).toFixed(1)} min`;
  return `${t} (${d.count} visit${d.count === 1 ? "" : "s"})`;
}

function counts(obj) {
  const parts = Object.entries(obj).filter(([, n]) => n > 0).sort((a, b) => b[1] - a[1]);
  return parts.length ? parts.map(([k, n]) => `${k.replaceAll("_", " ")} ${n}`).join(", ") : "none";
}

function renderServices(m) {
  const ended = Object.values(m.by_outcome).reduce((a, b) => a + b, 0);
  setText($("svc-visits"), `${m.visits} (${ended} ended, ${m.open} open)`);
  $("svc-visits").dataset.visits = String(m.visits);
  setText($("svc-wait-ready"), duration(m.wait_ready));
  setText($("svc-wait-start"), duration(m.wait_start));
  setText($("svc-escort"), duration(m.escort));
  setText($("svc-failures"), counts(m.failures));
  setText($("svc-robots"), m.robots.length ? m.robots.map((r) => `${r.robot_id}: ${r.state.replaceAll("_", " ")}`).join(", ") : "none");
}

async function refreshServices() {
  const midnight = new Date(); midnight.setHours(0, 0, 0, 0);
  try {
    const r = await api(`/api/v1/courier/metrics?since_unix_s=${Math.floor(midnight.getTime() / 1000)}`);
    const body = await r.json();
    if (r.ok) {
      renderServices(body);
      setText($("svc-state"), `Courier: updated ${new Date().toLocaleTimeString()}`);
    } else {
      setText($("svc-state"), `Courier: ${r.status} ${detail(body)}`);
    }
  } catch (e) {
    setText($("svc-state"), `Courier: ${e.message || e}`);
  }
}

function startServices() {
  clearInterval(servicesTimer);
  refreshServices();
  servicesTimer = setInterval(refreshServices, SERVICES_PERIOD_MS);
}

boot(() => { connect(); startServices(); });
requestAnimationFrame(draw);
