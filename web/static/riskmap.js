// CloudNav risk-map viewer: pick a map version, show one band (total, the four events, the layers),
// a colour scale with the ELOS marked, hover a cell to read every band's value. No external resources.
// Every string from the API or a map file (labels, ids, names) is written as text, never parsed as HTML.
import { $, AuthError, apiJson, apiOk, boot, download, el, fitCanvas, hashParams } from "/static/common.js";

const ELOS = 1e-6;
const LOG_MIN = 1e-10, LOG_MAX = 1e-4;
const RISK = [["total", "total: all failure modes together (3.16)"], ["ballistic", "ballistic fall"],
              ["glide", "uncontrolled glide"], ["parachute", "descent under parachute"], ["flyaway", "fly-away"],
              ["differential", "change from the previous version (4.10)"]];
const LAYERS = [["population_density_ppl_per_m2", "population [people/m²]"], ["obstacle_height_m", "obstacle height [m]"],
                ["sheltering", "sheltering by buildings and trees (0–10)"], ["no_fly", "no-fly zones"],
                ["coverage", "radio coverage (0–10)"]];
const UNITS = { total: "/h", ballistic: "/h", glide: "/h", parachute: "/h", flyaway: "/h" };
const VIRIDIS = [[0, 68, 1, 84], [0.13, 71, 44, 122], [0.25, 59, 81, 139], [0.38, 44, 113, 142], [0.5, 33, 144, 141],
                 [0.63, 39, 173, 129], [0.75, 92, 200, 99], [0.88, 170, 220, 50], [1, 253, 231, 37]];

const state = { job: null, bands: {}, band: "total", rows: 0, cols: 0, scale: 1, versions: [] };

function wantedVersion() { return hashParams().get("version"); }
function banner(text) { const b = $("banner"); b.hidden = !text; b.textContent = text || ""; }
function failed(err) { if (!(err instanceof AuthError)) banner(String(err.message || err)); }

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

const SCALE_TITLE = { differential: "change", population_density_ppl_per_m2: "people / m²", obstacle_height_m: "height [m]",
                      sheltering: "sheltering", no_fly: "no-fly", coverage: "coverage" };

function drawScale(r) {
  const cv = $("scale");
  cv.style.height = `${Math.max(240, $("map").clientHeight)}px`;   // as tall as the map is shown
  const { ctx, w: W, h: H } = fitCanvas(cv);
  const top = 24, bottom = H - 12, x0 = 6, w = 14;
  ctx.clearRect(0, 0, W, H);
  for (let y = top; y < bottom; y++) {
    const [R, G, B] = viridis(1 - (y - top) / (bottom - top - 1));
    ctx.fillStyle = `rgb(${R | 0},${G | 0},${B | 0})`;
    ctx.fillRect(x0, y, w, 1);
  }
  ctx.fillStyle = "#1d2430"; ctx.font = "11px sans-serif";
  ctx.fillText(isRisk(state.band) ? "P_casualty [1/h]" : SCALE_TITLE[state.band] || state.band, 2, 12);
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
    ctx.fillText("ELOS", x0 + w + 38, y + 4);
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
  const rect = $("map").getBoundingClientRect();   // the map may be shown smaller than drawn (a phone)
  const c = Math.floor((ev.clientX - rect.left) * state.cols / rect.width);
  const r = Math.floor((ev.clientY - rect.top) * state.rows / rect.height);
  if (r < 0 || c < 0 || r >= state.rows || c >= state.cols) return;
  const i = r * state.cols + c;
  const lines = [`cell row ${r}, col ${c}`];
  for (const [b, label] of [...RISK, ...LAYERS]) {
    const vals = state.bands[b];
    if (!vals) continue;
    const v = vals[i];
    const txt = isRisk(b) && v < 0 ? "forbidden" : fmt(v) + (UNITS[b] ? " " + UNITS[b] : "");
    const flag = isRisk(b) && v > ELOS ? "  above the accepted risk (ELOS)" : "";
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
    $(id).replaceChildren(...list.map(([b, label]) => {
      const present = b in state.bands;
      const l = el("label", "", { className: present ? "" : "disabled" });
      const input = el("input", "", { type: "radio", name: "band", value: b, dataset: { testid: `band-${b}` } });
      input.disabled = !present;
      input.checked = b === state.band;
      input.addEventListener("change", () => { state.band = b; draw(); });
      l.append(input, " " + label + (present ? "" : " (not in this version)"));
      return l;
    }));
  }
}

function info(job) {
  const dl = $("info");
  const g = job.geometry || {};
  const t = (job.stats && job.stats.bands && job.stats.bands.total) || {};
  const rows = [
    ["id", job.id], ["label", job.label || "–"], ["aircraft", job.aircraft ? job.aircraft.name : "–"],
    ["grid", `${g.rows} × ${g.cols} cells of ${g.cell_size_m} m`],
    ["anchor", `${(+g.anchor_lat_deg).toFixed(5)}, ${(+g.anchor_lon_deg).toFixed(5)}`],
    ["total risk lowest / highest / mean", `${fmt(t.min)} / ${fmt(t.max)} / ${fmt(t.mean)} /h`],
    ["above the accepted risk (ELOS)", t.share_above_elos == null ? "–" : `${(100 * t.share_above_elos).toFixed(1)} % of the allowed cells`],
    ["forbidden (no-fly or no coverage)", job.stats ? `${(100 * job.stats.forbidden_share).toFixed(1)} % of the cells` : "–"],
    ["previous version", job.previous_version || "–"],
  ];
  dl.replaceChildren(...rows.flatMap(([k, v]) => [el("dt", k), el("dd", String(v))]));
  const base = `/api/v1/riskmaps/${encodeURIComponent(job.id)}`;
  const FILES = [["raster.tif", "risk raster (GeoTIFF)"], ["layers.tif", "input layers (GeoTIFF)"],
                 ["preview.png", "picture (PNG)"], ["stats", "statistics (JSON)"]];
  $("downloads").replaceChildren(...FILES.map(([f, words]) => {
    const a = el("a", words, { href: "#" });
    a.addEventListener("click", (e) => {
      e.preventDefault();
      download(`${base}/${f}`, `riskmap_${job.id}_${f}`).catch(failed);
    });
    return a;
  }));
}

async function loadVersion(id) {
  $("map").dataset.ready = "";
  banner("");
  try {
    const job = await apiJson(`/api/v1/riskmaps/${encodeURIComponent(id)}`);
    if (job.state !== "succeeded") { banner(`map ${id} is ${job.state} (${job.percent}% ${job.phase})`); return; }
    state.job = job;
    state.rows = job.geometry.rows; state.cols = job.geometry.cols;
    const bands = {};
    await Promise.all(job.bands.map(async (b) => {
      const r = await apiOk(`/api/v1/riskmaps/${encodeURIComponent(id)}/bands/${encodeURIComponent(b)}`);
      bands[b] = new Float32Array(await r.arrayBuffer());
    }));
    state.bands = bands;
    if (!(state.band in bands)) state.band = "total";
    bandControls();
    info(job);
    draw();
  } catch (err) { failed(err); }
}

async function listVersions() {
  const data = await apiJson("/api/v1/riskmaps?limit=500");
  const done = data.jobs.filter((j) => j.state === "succeeded");
  const sel = $("version");
  sel.replaceChildren(...done.map((j) => el("option", `${j.label || j.id} (${j.id.slice(0, 8)})`, { value: j.id })));
  if (!done.length) { sel.replaceChildren(el("option", "no map yet", { value: "" })); banner("no risk map is stored yet"); }
  return done.map((j) => j.id);
}

async function start() {
  try {
    const ids = await listVersions();
    const want = wantedVersion();
    const id = want && ids.includes(want) ? want : ids[0];
    if (id) { $("version").value = id; await loadVersion(id); }
  } catch (err) { failed(err); }
}

$("version").addEventListener("change", (e) => loadVersion(e.target.value));
$("map").addEventListener("mousemove", hover);
$("map").addEventListener("click", hover);   // a tap on a phone
window.addEventListener("resize", () => { if (state.job && state.bands[state.band]) drawScale(range(state.band, state.bands[state.band])); });
boot(start);
