// CloudNav risk-map viewer: pick a map version, show one band (total, the four events, the layers),
// a colour scale with the ELOS marked, hover a cell to read every band's value. No external resources.
"use strict";

const ELOS = 1e-6;
const LOG_MIN = 1e-10, LOG_MAX = 1e-4;
const RISK = [["total", "total (merged, 3.16)"], ["ballistic", "ballistic"], ["glide", "uncontrolled glide"],
              ["parachute", "parachute"], ["flyaway", "fly-away"], ["differential", "differential (4.10)"]];
const LAYERS = [["population_density_ppl_per_m2", "population [people/m²]"], ["obstacle_height_m", "obstacles [m]"],
                ["sheltering", "sheltering (0-10)"], ["no_fly", "no-fly zones"], ["coverage", "coverage (0-10)"]];
const UNITS = { total: "/h", ballistic: "/h", glide: "/h", parachute: "/h", flyaway: "/h" };
const VIRIDIS = [[0, 68, 1, 84], [0.13, 71, 44, 122], [0.25, 59, 81, 139], [0.38, 44, 113, 142], [0.5, 33, 144, 141],
                 [0.63, 39, 173, 129], [0.75, 92, 200, 99], [0.88, 170, 220, 50], [1, 253, 231, 37]];

const state = { job: null, bands: {}, band: "total", rows: 0, cols: 0, scale: 1, token: null, versions: [] };
const $ = (id) => document.getElementById(id);

function token() {
  const m = location.hash.match(/token=([^&]+)/);
  if (m) sessionStorage.setItem("cloudnav.token", decodeURIComponent(m[1]));
  return sessionStorage.getItem("cloudnav.token");
}
function wantedVersion() {
  const m = location.hash.match(/version=([^&]+)/);
  return m ? decodeURIComponent(m[1]) : null;
}
function banner(text) { const b = $("banner"); b.hidden = !text; b.textContent = text || ""; }

async function api(path, binary = false) {
  const r = await fetch(path, { headers: { Authorization: `Bearer ${state.token}` } });
  if (r.status === 401 || r.status === 403) { sessionStorage.removeItem("cloudnav.token"); askToken(); throw new Error("not authorised"); }
  if (!r.ok) throw new Error(`${path}: HTTP ${r.status}`);
  return binary ? r : r.json();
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

// ------------------------------------------------------------------ colours
function viridis(t) {
  t = Math.min(1, Math.max(0, t));
  for (let i = 1; i < VIRIDIS.length; i++) {
    const a = VIRIDIS[i - 1], b = VIRIDIS[i];
    if (t <= b[0]) {
      const u = (t - a[0]) / (b[0] - a[0]);
      return [a[1] + u * (b[1] - a[1]), a[2] + u * (b[2] - a[2]), a[3] + u * (b[3] - a[3])];
    }
  }
  return VIRIDIS[VIRIDIS.length - 1].slice(1);
}
const isRisk = (band) => band in UNITS;
function range(band, values) {
  if (isRisk(band)) return { log: true, lo: LOG_MIN, hi: LOG_MAX };
  if (band === "differential") return { log: false, lo: 0, hi: 1 };
  if (band === "no_fly") return { log: false, lo: -1, hi: 0 };
  if (band === "sheltering" || band === "coverage") return { log: false, lo: 0, hi: 10 };
  let lo = Infinity, hi = -Infinity;
  for (const v of values) { if (Number.isFinite(v)) { if (v < lo) lo = v; if (v > hi) hi = v; } }
  if (!(hi > lo)) { lo = Number.isFinite(lo) ? lo : 0; hi = lo + 1; }
  return { log: false, lo, hi };
}
function norm(r, v) {
  if (r.log) return (Math.log10(Math.max(v, r.lo)) - Math.log10(r.lo)) / (Math.log10(r.hi) - Math.log10(r.lo));
  return (v - r.lo) / (r.hi - r.lo);
}

// ------------------------------------------------------------------ drawing
function draw() {
  const values = state.bands[state.band];
  const cv = $("map");
  if (!values) return;
  const { rows, cols } = state;
  const s = Math.max(1, Math.floor(Math.min(800 / cols, 600 / rows)));
  state.scale = s;
  cv.width = cols * s; cv.height = rows * s;
  const small = new ImageData(cols, rows);
  const r = range(state.band, values);
  for (let i = 0; i < values.length; i++) {
    const v = values[i];
    let rgb;
    if (!Number.isFinite(v)) rgb = [128, 128, 128];
    else if (isRisk(state.band) && v < 0) rgb = [0, 0, 0];          // forbidden (3.16)
    else rgb = viridis(norm(r, v));
    small.data[4 * i] = rgb[0]; small.data[4 * i + 1] = rgb[1]; small.data[4 * i + 2] = rgb[2]; small.data[4 * i + 3] = 255;
  }
  const off = document.createElement("canvas");
  off.width = cols; off.height = rows;
  off.getContext("2d").putImageData(small, 0, 0);
  const ctx = cv.getContext("2d");
  ctx.imageSmoothingEnabled = false;
  ctx.drawImage(off, 0, 0, cols * s, rows * s);
  cv.dataset.band = state.band;
  cv.dataset.version = state.job.id;
  cv.dataset.ready = "1";
  drawScale(r);
}

function drawScale(r) {
  const cv = $("scale");
  const ctx = cv.getContext("2d");
  const H = cv.height, top = 24, bottom = H - 12, x0 = 8, w = 18;
  ctx.clearRect(0, 0, cv.width, H);
  for (let y = top; y < bottom; y++) {
    const [R, G, B] = viridis(1 - (y - top) / (bottom - top - 1));
    ctx.fillStyle = `rgb(${R | 0},${G | 0},${B | 0})`;
    ctx.fillRect(x0, y, w, 1);
  }
  ctx.fillStyle = "#1d2430"; ctx.font = "11px sans-serif";
  ctx.fillText(isRisk(state.band) ? "P_casualty [1/h]" : state.band.slice(0, 18), 2, 12);
  const ypos = (v) => top + (1 - norm(r, v)) * (bottom - top - 1);
  const ticks = r.log ? [1e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4] : [0, 0.25, 0.5, 0.75, 1].map((t) => r.lo + t * (r.hi - r.lo));
  for (const t of ticks) {
    const y = ypos(t);
    ctx.fillRect(x0 + w, y, 4, 1);
    ctx.fillText(r.log ? t.toExponential(0) : (+t.toPrecision(3)).toString(), x0 + w + 7, y + 4);
  }
  if (r.log) {
    const y = ypos(ELOS);
    ctx.fillStyle = "#e00000";
    ctx.fillRect(x0 - 4, y - 1, w + 10, 3);
    ctx.fillText("ELOS", x0 + w + 42, y + 4);
  }
  cv.dataset.elos = r.log ? "shown" : "";
}

function fmt(v) {
  if (!Number.isFinite(v)) return "n/a";
  if (v === 0) return "0";
  return Math.abs(v) < 1e-2 || Math.abs(v) >= 1e4 ? v.toExponential(3) : (+v.toPrecision(4)).toString();
}

function hover(ev) {
  if (!state.job) return;
  const rect = $("map").getBoundingClientRect();
  const c = Math.floor((ev.clientX - rect.left) / state.scale);
  const r = Math.floor((ev.clientY - rect.top) / state.scale);
  if (r < 0 || c < 0 || r >= state.rows || c >= state.cols) return;
  const i = r * state.cols + c;
  const lines = [`cell row ${r}, col ${c}`];
  for (const [b, label] of [...RISK, ...LAYERS]) {
    const vals = state.bands[b];
    if (!vals) continue;
    const v = vals[i];
    const txt = isRisk(b) && v < 0 ? "forbidden" : fmt(v) + (UNITS[b] ? " " + UNITS[b] : "");
    const flag = isRisk(b) && v > ELOS ? "  > ELOS" : "";
    lines.push(`${b === state.band ? "▶ " : "  "}${label}: ${txt}${flag}`);
  }
  const ro = $("readout");
  ro.textContent = lines.join("\n");
  ro.dataset.value = String(state.bands[state.band][i]);
  ro.dataset.cell = `${r},${c}`;
}

// ------------------------------------------------------------------ controls
function bandControls() {
  for (const [id, list] of [["risk-bands", RISK], ["layer-bands", LAYERS]]) {
    const box = $(id);
    box.innerHTML = "";
    for (const [b, label] of list) {
      const present = b in state.bands;
      const l = document.createElement("label");
      l.className = present ? "" : "disabled";
      const input = document.createElement("input");
      input.type = "radio"; input.name = "band"; input.value = b; input.disabled = !present;
      input.checked = b === state.band;
      input.dataset.testid = `band-${b}`;
      input.onchange = () => { state.band = b; draw(); };
      l.append(input, " " + label);
      box.append(l);
    }
  }
}

function info(job) {
  const dl = $("info");
  dl.innerHTML = "";
  const g = job.geometry || {};
  const t = (job.stats && job.stats.bands && job.stats.bands.total) || {};
  const rows = [
    ["id", job.id], ["label", job.label || "–"], ["aircraft", job.aircraft ? job.aircraft.name : "–"],
    ["grid", `${g.rows} × ${g.cols} cells of ${g.cell_size_m} m`],
    ["anchor", `${(+g.anchor_lat_deg).toFixed(5)}, ${(+g.anchor_lon_deg).toFixed(5)}`],
    ["total min/max/mean", `${fmt(t.min)} / ${fmt(t.max)} / ${fmt(t.mean)} /h`],
    ["above ELOS", t.share_above_elos == null ? "–" : `${(100 * t.share_above_elos).toFixed(1)} % of allowed cells`],
    ["forbidden", job.stats ? `${(100 * job.stats.forbidden_share).toFixed(1)} %` : "–"],
    ["previous version", job.previous_version || "–"],
  ];
  for (const [k, v] of rows) {
    const dt = document.createElement("dt"); dt.textContent = k;
    const dd = document.createElement("dd"); dd.textContent = v;
    dl.append(dt, dd);
  }
  const base = `/api/v1/riskmaps/${job.id}`;
  $("downloads").innerHTML = "";
  for (const f of ["raster.tif", "layers.tif", "preview.png", "stats"]) {
    const a = document.createElement("a");
    a.textContent = f; a.href = "#";
    a.onclick = async (e) => {
      e.preventDefault();
      const r = await api(`${base}/${f}`, true);
      const url = URL.createObjectURL(await r.blob());
      const link = document.createElement("a");
      link.href = url; link.download = `riskmap_${job.id}_${f}`; link.click();
      setTimeout(() => URL.revokeObjectURL(url), 5000);
    };
    $("downloads").append(a);
  }
}

async function loadVersion(id) {
  $("map").dataset.ready = "";
  banner("");
  try {
    const job = await api(`/api/v1/riskmaps/${id}`);
    if (job.state !== "succeeded") { banner(`map ${id} is ${job.state} (${job.percent}% ${job.phase})`); return; }
    state.job = job;
    state.rows = job.geometry.rows; state.cols = job.geometry.cols;
    const bands = {};
    await Promise.all(job.bands.map(async (b) => {
      const r = await api(`/api/v1/riskmaps/${id}/bands/${b}`, true);
      bands[b] = new Float32Array(await r.arrayBuffer());
    }));
    state.bands = bands;
    if (!(state.band in bands)) state.band = "total";
    bandControls();
    info(job);
    draw();
  } catch (err) { banner(String(err)); }
}

async function listVersions() {
  const data = await api("/api/v1/riskmaps?limit=500");
  const done = data.jobs.filter((j) => j.state === "succeeded");
  const sel = $("version");
  sel.innerHTML = "";
  for (const j of done) {
    const o = document.createElement("option");
    o.value = j.id;
    o.textContent = `${j.label || j.id} (${j.id.slice(0, 8)})`;
    sel.append(o);
  }
  if (!done.length) { sel.innerHTML = '<option value="">no map yet</option>'; banner("no risk map is stored yet"); }
  return done.map((j) => j.id);
}

async function start() {
  state.token = token();
  if (!state.token) { askToken(); return; }
  try {
    const ids = await listVersions();
    const want = wantedVersion();
    const id = want && ids.includes(want) ? want : ids[0];
    if (id) { $("version").value = id; await loadVersion(id); }
  } catch (err) { banner(String(err)); }
}

$("version").onchange = (e) => loadVersion(e.target.value);
$("map").addEventListener("mousemove", hover);
start();
