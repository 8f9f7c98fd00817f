// CloudNav plans view: offline / repaired / from-scratch paths over the risk map, the risk along the path
// against the ELOS (like Figs. 3.19 and 3.22), and the metrics table. No external resources.
// Every string from the API (names, errors, statuses) is written as text, never parsed as HTML.
import { $, AuthError, apiBlob, apiJson, boot, download, el, fitCanvas, hashParams } from "/static/common.js";

const COLOURS = { offline: "#ffffff", repaired: "#ff2fb4", from_scratch: "#29e3ff" };
const KIND_WORDS = { offline: "planned offline", repaired: "repaired", from_scratch: "from scratch (new map)" };
const view = { planId: null, plan: null, repair: null, version: null, img: null, timer: null };

function readHash() {
  const plan = hashParams().get("plan");
  if (plan) view.planId = plan;
}

function message(text) { const m = $("message"); m.hidden = !text; m.textContent = text || ""; }

// ------------------------------------------------------------------ data
async function loadList() {
  const plans = await apiJson("/api/v1/plans?limit=100");
  const sel = $("plan-select");
  sel.replaceChildren(...plans.map((p) => el("option", `${p.name || p.id.slice(0, 8)} · ${p.planner} · ${p.status}`, { value: p.id })));
  if (!view.planId && plans.length) view.planId = plans[0].id;
  sel.value = view.planId || "";
  sel.onchange = () => { view.planId = sel.value; history.replaceState(null, "", `#plan=${encodeURIComponent(view.planId)}`); loadPlan().catch(failed); };
}

async function loadPlan() {
  clearTimeout(view.timer);
  if (!view.planId) { message("no flight plan yet: one is made with POST /api/v1/plans"); return; }
  const plan = await apiJson(`/api/v1/plans/${encodeURIComponent(view.planId)}`);
  view.plan = plan;
  $("plan-status").textContent = plan.status;
  $("plan-status").className = `pill ${plan.status}`;
  const dl = $("plan-download");
  dl.hidden = !(plan.result && plan.result.ok);
  dl.href = plan.links.mission_plan;
  dl.onclick = (e) => { e.preventDefault(); download(plan.links.mission_plan, `cloudnav_${plan.id}.plan`).catch(failed); };
  if (plan.status === "queued" || plan.status === "running") {
    message(`plan ${plan.status}…`);
    view.timer = setTimeout(() => loadPlan().catch(failed), 500);
    return;
  }
  message(plan.error ? `${plan.error.cause}: ${plan.error.message}` : "");
  view.repair = null;
  const done = (plan.repairs || []).filter((r) => r.status === "succeeded" || r.status === "failed");
  if (done.length) view.repair = await apiJson(done[done.length - 1].links.self);
  if ((plan.repairs || []).some((r) => r.status === "queued" || r.status === "running")) view.timer = setTimeout(() => loadPlan().catch(failed), 1000);
  const versions = [plan.map_version];
  if (view.repair && view.repair.request.map_version !== plan.map_version) versions.push(view.repair.request.map_version);
  view.version = versions[versions.length - 1];
  renderVersions(versions);
  await loadBackground();
  render();
}

function renderVersions(versions) {
  const box = $("versions");
  box.replaceChildren(...versions.map((v) => {
    const b = el("button", `risk map ${v}`, { type: "button", className: v === view.version ? "on" : "" });
    b.addEventListener("click", async () => { view.version = v; renderVersions(versions); await loadBackground(); render(); });
    return b;
  }));
}

async function loadBackground() {
  try {
    const blob = await apiBlob(`/api/v1/plans/${encodeURIComponent(view.planId)}/riskmap.png?version=${encodeURIComponent(view.version)}`);
    const img = new Image();
    await new Promise((ok, bad) => { img.onload = ok; img.onerror = bad; img.src = URL.createObjectURL(blob); });
    view.img = img;
  } catch (e) { view.img = null; failed(e); }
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
  const s = Math.max(1, Math.min(640 / cols, 600 / rows));   // leaves room for the profile beside it at 1024 px
  cv.width = Math.round(cols * s);
  cv.height = Math.round(rows * s);
  const k = cv.clientWidth ? Math.max(1, cv.width / cv.clientWidth) : 1;   // shown smaller (a phone): thicker marks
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
    ctx.lineWidth = (kind === "offline" ? 3 : 2.5) * k;
    if (kind === "from_scratch") ctx.setLineDash([8 * k, 5 * k]);
    ctx.beginPath();
    wp.forEach(([r, c], i) => { const x = (c + 0.5) * s, y = (r + 0.5) * s; if (i) ctx.lineTo(x, y); else ctx.moveTo(x, y); });
    ctx.stroke();
    ctx.restore();
    drawn.push({ kind, points: wp.length, status: res.status });
  }
  const first = results()[0];
  if (first && first.res.start_cell) {
    dot(ctx, first.res.start_cell, s, "#00c853", "S", k);
    dot(ctx, first.res.goal_cell, s, "#ffd600", "G", k);
  }
  if (view.repair && view.repair.result && view.repair.result.repaired.waypoints_cells.length) {
    dot(ctx, view.repair.result.repaired.waypoints_cells[0], s, "#ff2fb4", "P", k);
  }
  cv.dataset.paths = JSON.stringify(drawn);
}

function dot(ctx, [r, c], s, colour, label, k = 1) {
  const x = (c + 0.5) * s, y = (r + 0.5) * s;
  ctx.fillStyle = colour;
  ctx.beginPath(); ctx.arc(x, y, 7 * k, 0, 2 * Math.PI); ctx.fill();
  ctx.fillStyle = "#000"; ctx.font = `bold ${Math.round(10 * k)}px sans-serif`;
  ctx.textAlign = "center"; ctx.textBaseline = "middle"; ctx.fillText(label, x, y + 0.5);
  ctx.textAlign = "start"; ctx.textBaseline = "alphabetic";
}

function drawProfile() {
  const cv = $("profile");
  const { ctx, w: W, h: H } = fitCanvas(cv);   // CSS pixels, sharp on a phone
  const L = 46, R = 10, T = 12, B = 34;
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
  for (let k = llo; k <= lhi; k++) { const y = Y(10 ** k); ctx.fillText(`1e${k}`, 16, y + 4); ctx.beginPath(); ctx.moveTo(L - 4, y); ctx.lineTo(L, y); ctx.stroke(); }
  for (let i = 0; i <= 4; i++) {
    const d = (dmax * i) / 4;
    ctx.textAlign = i === 0 ? "start" : i === 4 ? "end" : "center";
    ctx.fillText(`${d.toFixed(0)}`, X(d), H - B + 14);
  }
  ctx.textAlign = "start";
  ctx.textAlign = "center"; ctx.fillText("distance along the path [m]", L + (W - L - R) / 2, H - 6);
  ctx.save(); ctx.translate(10, T + (H - T - B) / 2); ctx.rotate(-Math.PI / 2);
  ctx.fillText("risk [casualties / h]", 0, 0); ctx.restore(); ctx.textAlign = "start";
  // the ELOS line
  ctx.strokeStyle = "#d50000"; ctx.lineWidth = 2; ctx.setLineDash([6, 4]);
  ctx.beginPath(); ctx.moveTo(L, Y(elos)); ctx.lineTo(W - R, Y(elos)); ctx.stroke(); ctx.setLineDash([]);
  ctx.fillStyle = "#d50000"; ctx.textAlign = "end";
  ctx.fillText(`accepted risk (ELOS) ${elos.toExponential(0)} /h`, W - R - 4, Y(elos) - 4); ctx.textAlign = "start";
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
  ["risk-map version", (r) => r.map_version],
  ["length [m]", (r) => fmt(r.metrics.length_m, 1)],
  ["flight time [s]", (r) => fmt(r.metrics.flight_time_s, 1)],
  ["expected casualties over the flight", (r) => sci(r.metrics.expected_casualties)],
  ["mean risk [casualties/h]", (r) => sci(r.metrics.mean_risk_per_h)],
  ["highest risk [casualties/h]", (r) => sci(r.metrics.max_risk_per_h)],
  ["never above the accepted risk (ELOS)", (r) => (r.metrics.elos_compliant ? "yes" : "no")],
  ["risk-weighted length ∫ r_c ds [m]", (r) => fmt(r.metrics.cost, 2)],
  ["planning time [s]", (r) => fmt(r.metrics.solve_time_s, 4)],
  ["search nodes", (r) => String(r.metrics.nodes)],
  ["waypoints", (r) => String(r.metrics.waypoints)],
];
const fmt = (v, d) => (v === null || v === undefined ? "—" : Number(v).toFixed(d));
const sci = (v) => (v === null || v === undefined ? "—" : Number(v).toExponential(3));

function fillTable() {
  const res = results();
  const head = $("metrics-table").querySelector("thead");
  const body = $("metrics-table").querySelector("tbody");
  const hr = el("tr");
  hr.append(el("th", "metric"), ...res.map(({ kind }) => el("th", KIND_WORDS[kind] || kind)));
  head.replaceChildren(hr);
  body.replaceChildren(...ROWS.map(([name, f]) => {
    const tr = el("tr");
    tr.append(el("td", name), ...res.map(({ res: r }) => { const v = f(r); return el("td", v, { className: v === "no" ? "bad" : "" }); }));
    return tr;
  }));
}

function failed(e) { if (!(e instanceof AuthError)) message(String(e.message || e)); }

async function start() {
  readHash();
  try { await loadList(); await loadPlan(); } catch (e) { failed(e); }
}

window.addEventListener("hashchange", () => { readHash(); loadPlan().catch(failed); });
window.addEventListener("resize", () => { if (view.plan && view.plan.result) render(); });
boot(start);
