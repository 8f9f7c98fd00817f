// CloudNav plans view: offline / repaired / from-scratch paths over the risk map, the risk along the path
// against the ELOS (like Figs. 3.19 and 3.22), and the metrics table. No external resources.
"use strict";

const $ = (id) => document.getElementById(id);
const COLOURS = { offline: "#ffffff", repaired: "#ff2fb4", from_scratch: "#29e3ff" };
const view = { planId: null, plan: null, repair: null, version: null, img: null, timer: null };

function readHash() {
  const h = new URLSearchParams(location.hash.replace(/^#/, ""));
  if (h.get("token")) sessionStorage.setItem("cloudnav.token", h.get("token"));
  if (h.get("plan")) view.planId = h.get("plan");
  if (h.get("token")) history.replaceState(null, "", location.pathname + (view.planId ? `#plan=${view.planId}` : ""));
}

const token = () => sessionStorage.getItem("cloudnav.token");

async function api(path, asBlob = false) {
  const r = await fetch(path, { headers: { Authorization: `Bearer ${token()}` } });
  if (r.status === 401) { askToken(); throw new Error("not authenticated"); }
  if (!r.ok) throw new Error(`${path}: HTTP ${r.status}`);
  return asBlob ? r.blob() : r.json();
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

function message(text) { const m = $("message"); m.hidden = !text; m.textContent = text || ""; }

// ------------------------------------------------------------------ data
async function loadList() {
  const plans = await api("/api/v1/plans?limit=100");
  const sel = $("plan-select");
  sel.innerHTML = "";
  for (const p of plans) {
    const o = document.createElement("option");
    o.value = p.id;
    o.textContent = `${p.name || p.id.slice(0, 8)} · ${p.planner} · ${p.status}`;
    sel.appendChild(o);
  }
  if (!view.planId && plans.length) view.planId = plans[0].id;
  sel.value = view.planId || "";
  sel.onchange = () => { view.planId = sel.value; history.replaceState(null, "", `#plan=${view.planId}`); loadPlan(); };
}

async function loadPlan() {
  clearTimeout(view.timer);
  if (!view.planId) { message("no plan yet: POST /api/v1/plans"); return; }
  const plan = await api(`/api/v1/plans/${view.planId}`);
  view.plan = plan;
  $("plan-status").textContent = plan.status;
  $("plan-status").className = `pill ${plan.status}`;
  const dl = $("plan-download");
  dl.hidden = !(plan.result && plan.result.ok);
  dl.href = plan.links.mission_plan;
  dl.onclick = (e) => { e.preventDefault(); download(plan.links.mission_plan, `cloudnav_${plan.id}.plan`); };
  if (plan.status === "queued" || plan.status === "running") {
    message(`plan ${plan.status}…`);
    view.timer = setTimeout(loadPlan, 500);
    return;
  }
  message(plan.error ? `${plan.error.cause}: ${plan.error.message}` : "");
  view.repair = null;
  const done = (plan.repairs || []).filter((r) => r.status === "succeeded" || r.status === "failed");
  if (done.length) view.repair = await api(done[done.length - 1].links.self);
  if ((plan.repairs || []).some((r) => r.status === "queued" || r.status === "running")) view.timer = setTimeout(loadPlan, 1000);
  const versions = [plan.map_version];
  if (view.repair && view.repair.request.map_version !== plan.map_version) versions.push(view.repair.request.map_version);
  view.version = versions[versions.length - 1];
  renderVersions(versions);
  await loadBackground();
  render();
}

async function download(url, name) {
  const blob = await api(url, true);
  const a = document.createElement("a");
  a.href = URL.createObjectURL(blob);
  a.download = name;
  a.click();
}

function renderVersions(versions) {
  const box = $("versions");
  box.innerHTML = "";
  for (const v of versions) {
    const b = document.createElement("button");
    b.textContent = `map ${v}`;
    b.className = v === view.version ? "on" : "";
    b.onclick = async () => { view.version = v; renderVersions(versions); await loadBackground(); render(); };
    box.appendChild(b);
  }
}

async function loadBackground() {
  try {
    const blob = await api(`/api/v1/plans/${view.planId}/riskmap.png?version=${encodeURIComponent(view.version)}`, true);
    const img = new Image();
    await new Promise((ok, bad) => { img.onload = ok; img.onerror = bad; img.src = URL.createObjectURL(blob); });
    view.img = img;
  } catch (e) { view.img = null; message(String(e)); }
}

function results() {
  const out = [];
  const p = view.plan && view.plan.result;
  if (p) out.push({ kind: "offline", res: p });
  const r = view.repair && view.repair.result;
  if (r) {
    if (r.repaired) out.push({ kind: "repaired", res: r.repaired });
    if (r.from_scratch) out.push({ kind: "from_scratch", res: r.from_scratch });
  }
  return out;
}

// ------------------------------------------------------------------ drawing
function render() {
  drawMap();
  drawProfile();
  fillTable();
}

function drawMap() {
  const cv = $("plan-map");
  const ctx = cv.getContext("2d");
  const shape = (view.plan.result && view.plan.result.map_shape) || [100, 100];
  const [rows, cols] = shape;
  const s = Math.max(1, Math.min(760 / cols, 640 / rows));
  cv.width = Math.round(cols * s);
  cv.height = Math.round(rows * s);
  ctx.imageSmoothingEnabled = false;
  ctx.fillStyle = "#333";
  ctx.fillRect(0, 0, cv.width, cv.height);
  if (view.img) ctx.drawImage(view.img, 0, 0, cv.width, cv.height);
  const drawn = [];
  for (const { kind, res } of results()) {
    const wp = res.waypoints_cells || [];
    if (!wp.length) continue;
    ctx.save();
    ctx.strokeStyle = COLOURS[kind];
    ctx.lineWidth = kind === "offline" ? 3 : 2.5;
    if (kind === "from_scratch") ctx.setLineDash([8, 5]);
    ctx.beginPath();
    wp.forEach(([r, c], i) => { const x = (c + 0.5) * s, y = (r + 0.5) * s; if (i) ctx.lineTo(x, y); else ctx.moveTo(x, y); });
    ctx.stroke();
    ctx.restore();
    drawn.push({ kind, points: wp.length, status: res.status });
  }
  const first = results()[0];
  if (first && first.res.start_cell) {
    dot(ctx, first.res.start_cell, s, "#00c853", "S");
    dot(ctx, first.res.goal_cell, s, "#ffd600", "G");
  }
  if (view.repair && view.repair.result && view.repair.result.repaired.waypoints_cells.length) {
    dot(ctx, view.repair.result.repaired.waypoints_cells[0], s, "#ff2fb4", "P");
  }
  cv.dataset.paths = JSON.stringify(drawn);
}

function dot(ctx, [r, c], s, colour, label) {
  const x = (c + 0.5) * s, y = (r + 0.5) * s;
  ctx.fillStyle = colour;
  ctx.beginPath(); ctx.arc(x, y, 6, 0, 2 * Math.PI); ctx.fill();
  ctx.fillStyle = "#000"; ctx.font = "bold 10px sans-serif"; ctx.fillText(label, x - 3, y + 3);
}

function drawProfile() {
  const cv = $("profile");
  const ctx = cv.getContext("2d");
  const W = cv.width, H = cv.height, L = 60, R = 10, T = 12, B = 34;
  ctx.clearRect(0, 0, W, H);
  const series = results().filter(({ res }) => res.risk_profile);
  const elos = (view.plan.result && view.plan.result.metrics.elos_per_h) || 1e-6;
  let dmax = 1, lo = elos / 1e4, hi = elos * 10;
  for (const { res } of series) {
    const p = res.risk_profile;
    const n = p.distance_m.length;
    if (n) dmax = Math.max(dmax, p.distance_m[n - 1] + p.length_m[n - 1]);
    for (const v of p.risk_per_h) if (v > 0) lo = Math.min(lo, v);
  }
  const llo = Math.floor(Math.log10(lo)), lhi = Math.ceil(Math.log10(hi));
  const X = (d) => L + (d / dmax) * (W - L - R);
  const Y = (v) => T + (1 - (Math.log10(Math.max(v, 10 ** llo)) - llo) / (lhi - llo)) * (H - T - B);
  ctx.strokeStyle = "#889"; ctx.fillStyle = "#334"; ctx.font = "11px sans-serif"; ctx.lineWidth = 1;
  ctx.strokeRect(L, T, W - L - R, H - T - B);
  for (let k = llo; k <= lhi; k++) { const y = Y(10 ** k); ctx.fillText(`1e${k}`, 8, y + 4); ctx.beginPath(); ctx.moveTo(L - 4, y); ctx.lineTo(L, y); ctx.stroke(); }
  for (let i = 0; i <= 4; i++) { const d = (dmax * i) / 4; ctx.fillText(`${d.toFixed(0)}`, X(d) - 10, H - B + 14); }
  ctx.fillText("distance along the path [m]", W / 2 - 60, H - 6);
  ctx.save(); ctx.translate(12, H / 2 + 50); ctx.rotate(-Math.PI / 2); ctx.restore();
  // the ELOS line
  ctx.strokeStyle = "#d50000"; ctx.lineWidth = 2; ctx.setLineDash([6, 4]);
  ctx.beginPath(); ctx.moveTo(L, Y(elos)); ctx.lineTo(W - R, Y(elos)); ctx.stroke(); ctx.setLineDash([]);
  ctx.fillStyle = "#d50000"; ctx.fillText(`ELOS ${elos.toExponential(0)} /h`, W - R - 90, Y(elos) - 4);
  let points = 0;
  const out = [];
  for (const { kind, res } of series) {
    const p = res.risk_profile;
    ctx.strokeStyle = kind === "offline" ? "#263238" : COLOURS[kind];
    ctx.lineWidth = 1.6;
    if (kind === "from_scratch") ctx.setLineDash([5, 3]);
    ctx.beginPath();
    p.distance_m.forEach((d, i) => {   // a step per cell crossed: risk is constant inside a cell
      const v = p.risk_per_h[i], y = Y(v);
      if (i) ctx.lineTo(X(d), y); else ctx.moveTo(X(d), y);
      ctx.lineTo(X(d + p.length_m[i]), y);
    });
    ctx.stroke(); ctx.setLineDash([]);
    points += p.distance_m.length;
    out.push({ kind, points: p.distance_m.length, max_risk_per_h: res.metrics.max_risk_per_h });
  }
  cv.dataset.series = JSON.stringify({ elos_per_h: elos, points, series: out });
}

const ROWS = [
  ["status", (r) => r.status],
  ["planner", (r) => r.planner],
  ["map version", (r) => r.map_version],
  ["length [m]", (r) => fmt(r.metrics.length_m, 1)],
  ["flight time [s]", (r) => fmt(r.metrics.flight_time_s, 1)],
  ["expected casualties", (r) => sci(r.metrics.expected_casualties)],
  ["mean risk [1/h]", (r) => sci(r.metrics.mean_risk_per_h)],
  ["max risk [1/h]", (r) => sci(r.metrics.max_risk_per_h)],
  ["ELOS compliant", (r) => (r.metrics.elos_compliant ? "yes" : "no")],
  ["cost (∫ r_c ds) [m]", (r) => fmt(r.metrics.cost, 2)],
  ["solve time [s]", (r) => fmt(r.metrics.solve_time_s, 4)],
  ["nodes", (r) => String(r.metrics.nodes)],
  ["waypoints", (r) => String(r.metrics.waypoints)],
];
const fmt = (v, d) => (v === null || v === undefined ? "—" : Number(v).toFixed(d));
const sci = (v) => (v === null || v === undefined ? "—" : Number(v).toExponential(3));

function fillTable() {
  const res = results();
  const head = $("metrics-table").querySelector("thead");
  const body = $("metrics-table").querySelector("tbody");
  head.innerHTML = `<tr><th>metric</th>${res.map(({ kind }) => `<th>${kind.replace("_", " ")}</th>`).join("")}</tr>`;
  body.innerHTML = "";
  for (const [name, f] of ROWS) {
    const tr = document.createElement("tr");
    tr.innerHTML = `<td>${name}</td>` + res.map(({ res: r }) => {
      const v = f(r);
      return `<td class="${v === "no" ? "bad" : ""}">${v}</td>`;
    }).join("");
    body.appendChild(tr);
  }
}

async function start() {
  readHash();
  if (!token()) { askToken(); return; }
  try { await loadList(); await loadPlan(); } catch (e) { message(String(e)); }
}

window.addEventListener("hashchange", () => { readHash(); loadPlan().catch((e) => message(String(e))); });
start();
