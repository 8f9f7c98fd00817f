// CloudNav drone missions: a Leaflet map (vendored; base layer: OSM building outlines served by this server,
// no tiles), the drones from the fleet stream, each mission's operational area (coloured by priority), its
// planned path and flown track, the selected mission's risk map; a form to request a mission (tap the map for
// the goal), the mission list, abort / emergency, and the selected mission's event timeline (its WebSocket).
// Every string from the API or an agent is written as text (textContent, DOM nodes given to Leaflet), never
// parsed as HTML. No external resources.
import { $, AuthError, api, apiBlob, apiJson, boot, detail, el, showStreamState, stream } from "/static/common.js";

const L = window.L;
const HOME = [60.1700, 24.9440];
const TERMINAL = new Set(["completed", "aborted", "failed"]);
const POLL_MS = 2000;
// priority bands (higher wins); an emergency (priority 1000) is above every mission type
const BANDS = [[1000, "#d7191c", "emergency declared"], [90, "#fd8d3c", "≥ 90"], [70, "#fecc5c", "70–89"],
               [40, "#41b6c4", "40–69"], [0, "#2c7fb8", "< 40"]];

const state = {
  map: null, buildings: null, drones: new Map(), fleet: null, goal: null, goalMarker: null,
  missions: new Map(), layers: new Map(), selected: null, ws: null, events: [], riskmap: null,
  riskVersion: null, timer: null, priorities: [], riskmapIds: new Set(),
};

// the succeeded risk-map jobs of GET /api/v1/riskmaps ({jobs, versions}): the maps with a picture on this server
function storedMaps(body) {
  const jobs = Array.isArray(body) ? body : (body && body.jobs) || [];
  return jobs.filter((j) => j.state === "succeeded");
}

function banner(text) { const b = $("banner"); b.hidden = !text; b.textContent = text || ""; }
function failed(err) { if (!(err instanceof AuthError)) banner(String(err && err.message || err)); }
function fmt(x, d = 1) { return x == null || Number.isNaN(Number(x)) ? "–" : Number(x).toFixed(d); }
function sci(x) { return x == null || Number.isNaN(Number(x)) ? "–" : Number(x).toExponential(2); }
function colourOf(priority, emergency) {
  if (emergency) return BANDS[0][1];
  for (const [lo, c] of BANDS.slice(1)) if (priority >= lo) return c;
  return BANDS[BANDS.length - 1][1];
}

// ------------------------------------------------------------------------------------------- map
function initMap() {
  if (state.map) return;
  state.map = L.map("map", { attributionControl: false, zoomControl: true }).setView(HOME, 16);
  state.map.on("click", (e) => setGoal(e.latlng.lat, e.latlng.lng));
  loadBuildings();
  $("show-buildings").addEventListener("change", (e) => {
    if (!state.buildings) return;
    if (e.target.checked) state.buildings.addTo(state.map); else state.buildings.remove();
  });
  $("show-riskmap").addEventListener("change", (e) => {
    if (!state.riskmap) return;
    if (e.target.checked) state.riskmap.addTo(state.map); else state.riskmap.remove();
  });
}

async function loadBuildings() {
  try {
    const r = await fetch("/missions/helsinki_buildings.geojson");
    if (!r.ok) throw new Error(`buildings: HTTP ${r.status}`);
    const fc = await r.json();
    state.buildings = L.geoJSON(fc, {
      interactive: false,
      style: { color: "#6b6b6b", weight: 1, fillColor: "#cfcac0", fillOpacity: 0.8 },
    });
    if ($("show-buildings").checked) state.buildings.addTo(state.map);
    state.buildings.bringToBack();
    $("map").dataset.buildings = String(fc.features.length);
  } catch (err) { failed(err); }
}

function setGoal(lat, lon) {
  state.goal = [lat, lon];
  $("f-goal").textContent = `${lat.toFixed(6)}, ${lon.toFixed(6)}`;
  $("f-goal").dataset.lat = String(lat); $("f-goal").dataset.lon = String(lon);
  if (!state.goalMarker) {
    state.goalMarker = L.circleMarker([lat, lon], { radius: 8, color: "#b91c1c", weight: 3, fillOpacity: 0.3 })
      .addTo(state.map);
  } else state.goalMarker.setLatLng([lat, lon]);
}

// ------------------------------------------------------------------------------------------ fleet
function connectFleet() {
  if (state.fleet) state.fleet.close();
  state.fleet = stream("/api/v1/fleet", {
    onMessage: onFleet,
    onState: (on) => showStreamState($("stream-state"), on),
  });
}

function onFleet(msg) {
  if (msg.type !== "snapshot" && msg.type !== "delta") return;
  for (const a of msg.agents || []) if (a.kind === "uav") upsertDrone(a);
  renderVehicleSelect();
  $("map").dataset.drones = JSON.stringify(Object.fromEntries(
    [...state.drones].filter(([, d]) => d.pos).map(([id, d]) => [id, d.pos])));
}

function droneLabel(a) {
  const t = a.telemetry || {};
  return `${a.id} · ${fmt(t.alt_rel_m)} m · ${t.mode || "–"} · ${fmt(t.battery_pct, 0)}%`;
}

function upsertDrone(a) {
  const t = a.telemetry || {};
  let d = state.drones.get(a.id);
  if (!d) { d = { agent: a, marker: null, label: null, pos: null }; state.drones.set(a.id, d); }
  d.agent = a;
  if (t.lat_deg == null || t.lon_deg == null) return;
  d.pos = [t.lat_deg, t.lon_deg];
  if (!d.marker) {
    const box = el("div", "", { className: "drone" });
    const arrow = el("span", "▲", { className: "arrow" });
    d.label = el("span", "", { className: "label" });
    box.append(arrow, d.label);
    d.arrow = arrow;
    const icon = L.divIcon({ html: box, className: "drone-icon", iconSize: [16, 16], iconAnchor: [8, 8] });
    d.marker = L.marker(d.pos, { icon, keyboard: false, title: a.id }).addTo(state.map);
    d.marker.on("click", () => { $("f-vehicle").value = a.id; });
  } else d.marker.setLatLng(d.pos);
  d.label.textContent = droneLabel(a);
  d.arrow.dataset.link = a.link ? a.link.state : "";
  if (t.heading_deg != null) d.arrow.style.transform = `rotate(${Number(t.heading_deg)}deg)`;
}

function renderVehicleSelect() {
  const sel = $("f-vehicle");
  const ids = [...state.drones.keys()].sort();
  const have = [...sel.options].map((o) => o.value);
  if (ids.length === have.length && ids.every((v, i) => v === have[i])) return;
  const keep = sel.value;
  sel.replaceChildren(...ids.map((id) => el("option", id, { value: id })));
  if (ids.includes(keep)) sel.value = keep;
}

// -------------------------------------------------------------------------------------- form data
async function loadChoices() {
  try {
    state.priorities = await apiJson("/api/v1/missions/priorities");
    const sel = $("f-type");
    sel.replaceChildren(...state.priorities.map((p) => el("option", `${p.mission_type} (priority ${p.priority})`,
                                                           { value: p.mission_type })));
    if (state.priorities.some((p) => p.mission_type === "delivery")) sel.value = "delivery";
    renderLegend();
  } catch (err) { failed(err); }
  await loadRiskMaps();
}

async function loadRiskMaps() {
  try {
    const ok = storedMaps(await apiJson("/api/v1/riskmaps"));
    state.riskmapIds = new Set(ok.map((m) => m.id));
    const sel = $("f-riskmap"), keep = sel.value;
    sel.replaceChildren(el("option", "build one for the area", { value: "" }),
      ...ok.map((m) => el("option", `${m.label || m.id} (${m.id.slice(0, 8)})`, { value: m.id })));
    if (state.riskmapIds.has(keep)) sel.value = keep;
  } catch (err) { if (!(err instanceof AuthError)) $("riskmap-state").textContent = "stored risk maps unavailable"; }
}

function renderLegend() {
  const types = new Map();
  for (const p of state.priorities) {
    const c = colourOf(p.priority, false);
    if (!types.has(c)) types.set(c, []);
    types.get(c).push(p.mission_type);
  }
  const items = BANDS.map(([, c, text]) => {
    const li = el("li");
    li.append(el("i", "", { className: "swatch", dataset: { colour: c } }),
              el("span", `${text}${types.has(c) ? ": " + types.get(c).join(", ") : ""}`));
    return li;
  });
  $("legend").replaceChildren(el("li", "operational area by priority:"), ...items);
  for (const i of $("legend").querySelectorAll("i.swatch")) i.style.backgroundColor = i.dataset.colour;
}

async function submitMission(e) {
  e.preventDefault();
  const out = $("form-result");
  out.className = "result"; out.textContent = "";
  const vehicle = $("f-vehicle").value;
  if (!vehicle) { out.className = "result error"; out.textContent = "vehicle: no drone connected"; return; }
  if (!state.goal) { out.className = "result error"; out.textContent = "goal: tap the map to set it"; return; }
  const body = {
    vehicle_id: vehicle,
    goal: { lat_deg: state.goal[0], lon_deg: state.goal[1] },
    altitude_m: Number($("f-alt").value),
    mission_type: $("f-type").value || "delivery",
  };
  const version = $("f-map-version").value.trim() || $("f-riskmap").value;
  if (version) body.map_version = version;
  const planner = $("f-planner").value.trim();
  if (planner) body.planner = planner;
  $("f-submit").disabled = true;
  try {
    const r = await api("/api/v1/missions", {
      method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
    });
    const j = await r.json().catch(() => null);
    if (!r.ok) { out.className = "result error"; out.textContent = `refused (HTTP ${r.status}): ${detail(j)}`; return; }
    out.className = "result ok";
    out.textContent = `mission ${j.id} requested: ${j.state}`;
    state.missions.set(j.id, j);
    select(j.id);
    poll();
  } catch (err) {
    if (!(err instanceof AuthError)) { out.className = "result error"; out.textContent = String(err.message || err); }
  } finally { $("f-submit").disabled = false; }
}

// ---------------------------------------------------------------------------------------- missions
async function poll() {
  clearTimeout(state.timer);
  try {
    const list = await apiJson("/api/v1/missions?limit=50");
    const ids = new Set(list.map((m) => m.id));
    for (const s of list) {
      const known = state.missions.get(s.id);
      state.missions.set(s.id, { ...(known || {}), ...s });
    }
    for (const id of [...state.missions.keys()]) if (!ids.has(id)) state.missions.delete(id);
    const wanted = list.filter((m) => !TERMINAL.has(m.state) || m.id === state.selected ||
                                      !(state.missions.get(m.id) || {}).plan).slice(0, 12);
    await Promise.all(wanted.map(async (s) => {
      const full = await apiJson(`/api/v1/missions/${encodeURIComponent(s.id)}`);
      state.missions.set(s.id, full);
    }));
    renderList();
    renderLayers();
    renderDetail();
  } catch (err) { failed(err); }
  state.timer = setTimeout(poll, POLL_MS);
}

function renderList() {
  const body = $("missions").querySelector("tbody");
  const rows = [...state.missions.values()].sort((a, b) => b.created_unix_s - a.created_unix_s).map((m) => {
    const tr = el("tr", "", { dataset: { mission: m.id, state: m.state } });
    if (m.id === state.selected) tr.className = "selected";
    const pr = el("td", String(m.priority), { className: "priority" });
    const sw = el("i", "", { className: "swatch" });
    sw.style.backgroundColor = colourOf(m.priority, m.emergency);
    pr.prepend(sw);
    tr.append(el("td", m.id.slice(0, 8), { className: "id", title: m.id }), el("td", m.vehicle_id),
              el("td", m.mission_type), pr, el("td", m.state + (m.reason ? `: ${m.reason}` : ""), { className: "state" }));
    tr.addEventListener("click", () => select(m.id));
    return tr;
  });
  body.replaceChildren(...rows);
}

function latlngsOfArea(m) {
  const g = m.operational_area && m.operational_area.geojson;
  if (!g || g.type !== "Polygon" || !g.coordinates || !g.coordinates[0]) return null;
  return g.coordinates[0].map(([lon, lat]) => [lat, lon]);
}

function renderLayers() {
  const drawn = {};
  for (const m of state.missions.values()) {
    let ly = state.layers.get(m.id);
    if (!ly) { ly = { area: null, path: null, track: null }; state.layers.set(m.id, ly); }
    const colour = colourOf(m.priority, m.emergency);
    const faded = TERMINAL.has(m.state) && m.id !== state.selected;
    const ring = latlngsOfArea(m);
    if (ring && !faded) {
      if (!ly.area) ly.area = L.polygon(ring, { interactive: false }).addTo(state.map);
      else ly.area.setLatLngs(ring);
      ly.area.setStyle({ color: colour, weight: m.id === state.selected ? 3 : 1.5, fillColor: colour,
                         fillOpacity: 0.15, dashArray: "6 4" });
    } else if (ly.area) { ly.area.remove(); ly.area = null; }
    const path = m.plan && Array.isArray(m.plan.path) ? m.plan.path : null;
    if (path && path.length > 1 && !faded) {
      if (!ly.path) ly.path = L.polyline(path, { interactive: false, className: "mission-path" }).addTo(state.map);
      else ly.path.setLatLngs(path);
      ly.path.setStyle({ color: "#1f5fbf", weight: m.id === state.selected ? 4 : 2.5, opacity: 0.9 });
      drawn[m.id] = path.length;
    } else if (ly.path) { ly.path.remove(); ly.path = null; }
    const track = Array.isArray(m.track) ? m.track.map((s) => [s[1], s[2]]) : [];
    if (track.length > 1 && !faded) {
      if (!ly.track) ly.track = L.polyline(track, { interactive: false, className: "mission-track" }).addTo(state.map);
      else ly.track.setLatLngs(track);
      ly.track.setStyle({ color: "#111", weight: 2, dashArray: "2 4", opacity: 0.9 });
    } else if (ly.track) { ly.track.remove(); ly.track = null; }
  }
  for (const [id, ly] of state.layers) {
    if (!state.missions.has(id)) { for (const k of ["area", "path", "track"]) if (ly[k]) ly[k].remove(); state.layers.delete(id); }
  }
  $("map").dataset.paths = JSON.stringify(drawn);
}

// ----------------------------------------------------------------------------------- selected one
function select(id) {
  if (state.selected === id) return;
  state.selected = id;
  state.events = [];
  $("timeline").replaceChildren();
  $("d-result").textContent = "";
  if (state.ws) state.ws.close();
  state.ws = stream(`/api/v1/missions/${encodeURIComponent(id)}`, {
    onMessage: onMissionMessage,
    onEnd: () => {},
  });
  renderList();
  renderLayers();
  renderDetail();
  const m = state.missions.get(id);
  const ring = m && latlngsOfArea(m);
  if (ring) state.map.fitBounds(ring, { maxZoom: 17, padding: [20, 20] });
}

function onMissionMessage(msg) {
  if (msg.type === "snapshot" && msg.mission && msg.mission.id === state.selected) {
    state.missions.set(msg.mission.id, msg.mission);
    loadEvents(msg.mission.id);
    renderDetail(); renderLayers(); renderList();
    if (TERMINAL.has(msg.mission.state) && state.ws) { state.ws.close(); state.ws = null; }   // nothing more to come
  } else if (msg.type === "event" && msg.event && msg.event.mission_id === state.selected) {
    addEvent(msg.event);
    const m = state.missions.get(state.selected);
    if (m && msg.state) { m.state = msg.state; renderDetail(); renderList(); }
    poll();
  }
}

async function loadEvents(id) {
  try {
    const evs = await apiJson(`/api/v1/missions/${encodeURIComponent(id)}/events`);
    if (id !== state.selected) return;
    for (const e of evs) addEvent(e);
  } catch (err) { failed(err); }
}

function addEvent(e) {
  if (state.events.some((x) => x.seq === e.seq)) return;
  state.events.push(e);
  state.events.sort((a, b) => a.seq - b.seq);
  const items = state.events.map((ev) => {
    const sev = ["warning", "critical"].includes(ev.severity) ? ev.severity : "info";
    const li = el("li", "", { className: sev, dataset: { seq: String(ev.seq), name: ev.name } });
    li.append(el("time", new Date(ev.t_unix_s * 1000).toLocaleTimeString()), el("b", ev.name), el("span", ev.message));
    return li;
  });
  $("timeline").replaceChildren(...items.reverse());
  const worst = state.events.filter((ev) => ev.severity === "critical" || ev.severity === "warning").slice(-1)[0];
  if (worst && worst.severity === "critical") banner(`${worst.name}: ${worst.message}`);
}

function renderDetail() {
  const m = state.missions.get(state.selected);
  $("detail").hidden = !m;
  if (!m) return;
  $("d-id").textContent = m.id;
  $("d-state").textContent = m.state + (m.reason ? ` (${m.reason})` : "") + (m.off_schedule ? ` · off schedule: ${m.off_schedule}` : "");
  $("d-state").dataset.state = m.state;
  $("d-priority").textContent = `${m.priority}${m.emergency ? " · EMERGENCY" : ""} (${m.mission_type})`;
  $("d-priority").dataset.priority = String(m.priority);
  $("d-vehicle").textContent = m.vehicle_id;
  const mt = m.plan && m.plan.metrics;
  $("d-plan").textContent = mt
    ? `rev ${m.plan.revision} · ${fmt(mt.length_m, 0)} m · ${fmt(mt.flight_time_s, 0)} s · mean ${sci(mt.mean_risk_per_h)} /h · max ${sci(mt.max_risk_per_h)} /h · ${mt.elos_compliant ? "below ELOS" : "NOT below ELOS"}`
    : "–";
  $("d-map").textContent = m.map_version || "–";
  const ended = TERMINAL.has(m.state);
  $("d-abort").disabled = ended;
  $("d-emergency").disabled = ended || !!m.emergency;
  if (m.map_version && m.map_version !== state.riskVersion) showRiskMap(m.map_version);
}

// preview.png is the map (cols*s x rows*s px, north up) followed on its right by a 110 px colour bar: keep the
// map part only, so the picture lies on the map's bounds (a blob: URL of a canvas, nothing leaves the page)
async function mapPartOf(blob, geometry) {
  const bitmap = await createImageBitmap(blob);
  const cols = geometry && geometry.cols, rows = geometry && geometry.rows;
  const s = cols ? (bitmap.width - 110) / cols : 0;
  if (!(s >= 1) || !rows || rows * s > bitmap.height) return URL.createObjectURL(blob);   // not that layout
  const cv = document.createElement("canvas");
  cv.width = Math.round(cols * s); cv.height = Math.round(rows * s);
  cv.getContext("2d").drawImage(bitmap, 0, 0, cv.width, cv.height, 0, 0, cv.width, cv.height);
  const part = await new Promise((ok) => cv.toBlob(ok, "image/png"));
  return URL.createObjectURL(part || blob);
}

async function showRiskMap(version) {
  state.riskVersion = version;
  if (state.riskmap) { state.riskmap.remove(); state.riskmap = null; }
  if (state.riskmapUrl) { URL.revokeObjectURL(state.riskmapUrl); state.riskmapUrl = null; }
  const st = $("riskmap-state");
  try {
    if (!state.riskmapIds.has(version)) {   // a version stored without a job of this server has no picture here
      state.riskmapIds = new Set(storedMaps(await apiJson("/api/v1/riskmaps")).map((m) => m.id));
      if (!state.riskmapIds.has(version)) { st.textContent = `risk map ${version}: no picture on this server`; return; }
    }
    const info = await apiJson(`/api/v1/riskmaps/${encodeURIComponent(version)}`);
    const b = info.wgs84_bounds;
    if (!b || b.length !== 4) { st.textContent = `risk map ${version}: no bounds`; return; }
    const blob = await apiBlob(`/api/v1/riskmaps/${encodeURIComponent(version)}/preview.png`);
    if (state.riskVersion !== version) return;
    const url = await mapPartOf(blob, info.geometry);
    if (state.riskVersion !== version) { URL.revokeObjectURL(url); return; }
    state.riskmapUrl = url;
    state.riskmap = L.imageOverlay(url, [[b[1], b[0]], [b[3], b[2]]], { opacity: 0.55, interactive: false, className: "riskmap-overlay" });
    if ($("show-riskmap").checked) state.riskmap.addTo(state.map);
    st.textContent = `risk map ${version} (colours: log scale 1e-10 … 1e-4 /h, black: no-fly)`;
  } catch (err) {
    if (!(err instanceof AuthError)) st.textContent = `risk map ${version}: not shown (${err.message || err})`;
  }
}

async function action(name) {
  const id = state.selected;
  if (!id) return;
  const out = $("d-result");
  out.className = "result"; out.textContent = `${name}…`;
  try {
    const r = await api(`/api/v1/missions/${encodeURIComponent(id)}/${name}`, { method: "POST" });
    const j = await r.json().catch(() => null);
    if (!r.ok) { out.className = "result error"; out.textContent = `${name} refused (HTTP ${r.status}): ${detail(j)}`; return; }
    state.missions.set(id, j);
    out.className = "result ok"; out.textContent = `${name}: done (${j.state}, priority ${j.priority})`;
    renderDetail(); renderList(); renderLayers();
  } catch (err) {
    if (!(err instanceof AuthError)) { out.className = "result error"; out.textContent = String(err.message || err); }
  }
}

async function openReport() {
  const id = state.selected;
  if (!id) return;
  try {
    const blob = await apiBlob(`/api/v1/missions/${encodeURIComponent(id)}/report`);
    const url = URL.createObjectURL(blob);
    const a = el("a", "", { href: url, download: `mission-${id}.html` });
    a.click();
    setTimeout(() => URL.revokeObjectURL(url), 5000);
  } catch (err) { if (!(err instanceof AuthError)) $("d-result").textContent = `report: ${err.message || err}`; }
}

// ------------------------------------------------------------------------------------------- start
let wired = false;
function start() {
  initMap();
  if (!wired) {
    wired = true;
    $("mission-form").addEventListener("submit", submitMission);
    $("d-abort").addEventListener("click", () => action("abort"));
    $("d-emergency").addEventListener("click", () => action("emergency"));
    $("d-report").addEventListener("click", openReport);
    $("f-riskmap").addEventListener("focus", loadRiskMaps);   // maps built since the page opened
  }
  connectFleet();
  loadChoices();
  poll();
}

boot(start);
