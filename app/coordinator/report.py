"""The mission report: one self-contained HTML page an operator attaches to an authorisation request.

Thesis §3.5: the risk-based map "can be used by NAAs as a tool to assess the risk of flight operations in
order to provide permission to fly", and the risk-aware plan lets one "quantify the average risk of the
path, determining if it guarantees the ELOS requirement". The page says what was planned and flown and how
risky it is: the mission, the vehicle and its aircraft, the altitude, the operational area, a map (inline
SVG: the offline plan, each in-flight revision and the flown track, over the risk-map picture when given),
the risk along the planned path against the ELOS (inline SVG, log scale), the expected casualties, length,
flight time, mean / max risk, ELOS compliance, the event timeline and the assumptions.

Pure: a dict in, a string out (no I/O). No script; no inline style (the server's Content-Security-Policy,
:data:`app.api.middleware.CONTENT_SECURITY_POLICY`, forbids both): the look is ``/static/missions.css``
(``.report``), and SVG presentation attributes. Every string from the mission, its events or the aircraft is
HTML-escaped.
"""

from __future__ import annotations

import base64
import io
import itertools
import math
import time
from collections.abc import Iterable, Mapping, Sequence
from html import escape
from typing import Any

__all__ = ["MAP_SIZE_PX", "PREVIEW_BAR_PX", "REPORT_CSS", "expected_casualties_flown", "render_report",
           "riskmap_data_url"]

#: the stylesheet of the report (the CSP allows no inline ``<style>``)
REPORT_CSS = "/static/missions.css"
#: width and height of the map drawing, SVG user units (= CSS px)
MAP_SIZE_PX = (640, 480)
CHART_SIZE_PX = (640, 260)
_M_PER_DEG_LAT = 111_320.0

#: width of the colour bar right of the map in a risk map's ``preview.png``
#: (:func:`app.navigator.maps.formats.outputs.render_preview`)
PREVIEW_BAR_PX = 110

#: colour of each plan revision in the map (offline = 0), cycling
_REVISION_COLOURS = ("#1f5fbf", "#c2410c", "#7e22ce", "#0f766e", "#be185d")


def _e(x: Any) -> str:
    return escape("" if x is None else str(x), quote=True)


def _num(x: Any) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _sci(x: Any, digits: int = 3) -> str:
    v = _num(x)
    return "–" if v is None else f"{v:.{digits}g}"


def _fixed(x: Any, digits: int = 1) -> str:
    v = _num(x)
    return "–" if v is None else f"{v:.{digits}f}"


def _when(t: Any) -> str:
    v = _num(t)
    return "–" if v is None else time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(v))


# ------------------------------------------------------------------------------------------- geometry
def _local_m(lat: float, lon: float, lat0: float, lon0: float) -> tuple[float, float]:
    """Equirectangular east/north metres of (lat, lon) from (lat0, lon0) (enough over a few km)."""
    return ((lon - lon0) * _M_PER_DEG_LAT * math.cos(math.radians(lat0)), (lat - lat0) * _M_PER_DEG_LAT)


def _along_m(path: Sequence[Sequence[float]], lat: float, lon: float) -> float:
    """Distance along ``path`` ([[lat, lon], ...]) of the point of the path nearest to (lat, lon), metres."""
    if not path:
        return 0.0
    lat0, lon0 = float(path[0][0]), float(path[0][1])
    px, py = _local_m(lat, lon, lat0, lon0)
    best_d2, best_s, s = math.inf, 0.0, 0.0
    pts = [_local_m(float(p[0]), float(p[1]), lat0, lon0) for p in path]
    if len(pts) == 1:
        return 0.0
    for (ax, ay), (bx, by) in itertools.pairwise(pts):
        dx, dy = bx - ax, by - ay
        seg = math.hypot(dx, dy)
        u = 0.0 if seg == 0 else max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / (seg * seg)))
        d2 = (ax + u * dx - px) ** 2 + (ay + u * dy - py) ** 2
        if d2 < best_d2:
            best_d2, best_s = d2, s + u * seg
        s += seg
    return best_s


def _casualties_until(plan: Mapping[str, Any], s_m: float, speed_mps: float | None) -> float | None:
    """Expected casualties of ``plan`` over its first ``s_m`` metres: the integral of R dt (R per hour,
    dt = ds / v in hours) over its risk profile; without a profile, its total prorated by length."""
    metrics = plan.get("metrics") or {}
    total = _num(metrics.get("expected_casualties"))
    length = _num(metrics.get("length_m"))
    prof = plan.get("risk_profile") or {}
    dist, seg, risk = prof.get("distance_m"), prof.get("length_m"), prof.get("risk_per_h")
    if dist and seg and risk and speed_mps:
        acc = 0.0
        for d0, ln, r in zip(dist, seg, risk, strict=False):
            d0, ln, r = float(d0), float(ln), max(float(r), 0.0)
            if d0 >= s_m:
                break
            acc += r * min(ln, s_m - d0)
        return acc / speed_mps / 3600.0
    if total is None:
        return None
    if not length:
        return total
    return total * max(0.0, min(1.0, s_m / length))


def _revisions(mission: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The plans of the mission, oldest first: ``mission["plans"]`` (earlier revisions, as the record keeps
    them) then ``mission["plan"]`` (the plan in force)."""
    out = [p for p in (mission.get("plans") or []) if isinstance(p, Mapping) and p.get("path")]
    plan = mission.get("plan")
    if isinstance(plan, Mapping) and plan.get("path"):
        out.append(dict(plan))
    return [dict(p) for p in out]


def expected_casualties_flown(mission: Mapping[str, Any]) -> tuple[float | None, list[float | None]]:
    """Expected casualties of the flight over its plan revisions, and each revision's share.

    Revision k (k < n, the last) is flown from its start until revision k+1 takes over; revision k+1 is
    planned from the vehicle's position, so its first point says where: its share is the integral of
    R dt over revision k's risk profile up to the distance along k of that point. The last revision counts
    in full (its ``plan.metrics.expected_casualties``). With one revision this is just that value.

    >>> expected_casualties_flown({})
    (None, [])
    >>> one = {"plan": {"path": [[60.0, 24.0]], "metrics": {"expected_casualties": 2e-9}}}
    >>> expected_casualties_flown(one)
    (2e-09, [2e-09])
    """
    revs = _revisions(mission)
    if not revs:
        return None, []
    speed = _num((mission.get("timetable") or {}).get("cruise_speed_mps"))
    shares: list[float | None] = []
    for k, plan in enumerate(revs):
        if k == len(revs) - 1:
            shares.append(_num((plan.get("metrics") or {}).get("expected_casualties")))
        else:
            nxt = revs[k + 1]["path"][0]
            s_m = _along_m(plan["path"], float(nxt[0]), float(nxt[1]))
            shares.append(_casualties_until(plan, s_m, speed))
    known = [s for s in shares if s is not None]
    return (sum(known) if len(known) == len(shares) else None), shares


class _Frame:
    """A north-up equirectangular frame of a lat/lon box onto ``size`` px, aspect kept (the box is widened
    to the drawing's aspect): ``x = (lon - west) / (east - west) * w``, ``y = (north - lat) / (north - south)
    * h``. The SVG carries ``data-west/east/south/north`` so a reader can map back."""

    def __init__(self, lats: list[float], lons: list[float], size: tuple[int, int],
                 pad: float = 0.08) -> None:
        self.w, self.h = size
        s, n, w, e = min(lats), max(lats), min(lons), max(lons)
        lat_mid = (s + n) / 2
        k = math.cos(math.radians(lat_mid))
        span_x = max((e - w) * k, 1e-6)
        span_y = max(n - s, 1e-6)
        span_x, span_y = span_x * (1 + 2 * pad), span_y * (1 + 2 * pad)
        if span_x / span_y < self.w / self.h:
            span_x = span_y * self.w / self.h
        else:
            span_y = span_x * self.h / self.w
        cx, cy = (w + e) / 2, lat_mid
        self.west, self.east = cx - span_x / k / 2, cx + span_x / k / 2
        self.south, self.north = cy - span_y / 2, cy + span_y / 2

    def xy(self, lat: float, lon: float) -> tuple[float, float]:
        return ((lon - self.west) / (self.east - self.west) * self.w,
                (self.north - lat) / (self.north - self.south) * self.h)

    def points(self, latlons: Iterable[Sequence[float]]) -> str:
        return " ".join(f"{x:.1f},{y:.1f}" for x, y in (self.xy(float(a), float(b)) for a, b in latlons))


def _area_ring(mission: Mapping[str, Any]) -> list[list[float]]:
    """The operational area's outer ring as [[lat, lon], ...] (its GeoJSON is lon-lat)."""
    area = mission.get("operational_area") or {}
    gj = area.get("geojson") or {}
    try:
        return [[float(p[1]), float(p[0])] for p in gj["coordinates"][0]]
    except (KeyError, IndexError, TypeError, ValueError):
        return []


def _map_svg(mission: Mapping[str, Any], revs: list[dict[str, Any]], track: list[list[float]],
             png_url: str | None, png_bounds: Sequence[float] | None) -> str:
    ring = _area_ring(mission)
    pts: list[Sequence[float]] = [*ring, *(p for r in revs for p in r["path"]),
                                  *([t[1], t[2]] for t in track)]
    if png_bounds is not None and len(png_bounds) == 4:
        w, s, e, n = (float(v) for v in png_bounds)
        pts += [[s, w], [n, e]]
    if not pts:
        return '<p class="muted">Nothing to draw: no operational area, plan or track yet.</p>'
    f = _Frame([float(p[0]) for p in pts], [float(p[1]) for p in pts], MAP_SIZE_PX)
    out = [f'<svg class="report-map" xmlns="http://www.w3.org/2000/svg" width="{f.w}" height="{f.h}" '
           f'viewBox="0 0 {f.w} {f.h}" role="img" aria-label="map of the mission" '
           f'data-west="{f.west!r}" data-east="{f.east!r}" data-south="{f.south!r}" '
           f'data-north="{f.north!r}">',
           f'<rect width="{f.w}" height="{f.h}" fill="#f4f4f0"/>']
    if png_url:
        if png_bounds is not None and len(png_bounds) == 4:
            w, s, e, n = (float(v) for v in png_bounds)
        elif ring:
            s, n = min(p[0] for p in ring), max(p[0] for p in ring)
            w, e = min(p[1] for p in ring), max(p[1] for p in ring)
        else:
            w = s = e = n = math.nan
        if all(math.isfinite(v) for v in (w, s, e, n)):
            x0, y0 = f.xy(n, w)
            x1, y1 = f.xy(s, e)
            out.append(f'<image class="riskmap" href="{_e(png_url)}" x="{x0:.1f}" y="{y0:.1f}" '
                       f'width="{x1 - x0:.1f}" height="{y1 - y0:.1f}" preserveAspectRatio="none" '
                       'opacity="0.75"/>')
    if ring:
        out.append(f'<polygon class="area" points="{f.points(ring)}" fill="#e0a00022" stroke="#b07800" '
                   'stroke-width="1.5" stroke-dasharray="6 3"/>')
    for k, plan in enumerate(revs):
        colour = _REVISION_COLOURS[k % len(_REVISION_COLOURS)]
        rev = int(_num(plan.get("revision")) or k)
        out.append(f'<polyline class="plan" data-revision="{rev}" points="{f.points(plan["path"])}" '
                   f'fill="none" stroke="{colour}" stroke-width="2.5" stroke-linejoin="round"/>')
    if track:
        out.append(f'<polyline class="track" points="{f.points([p[1], p[2]] for p in track)}" fill="none" '
                   'stroke="#111" stroke-width="1.5" stroke-dasharray="2 2"/>')
    if revs:
        (sx, sy), (gx, gy) = f.xy(*map(float, revs[0]["path"][0])), f.xy(*map(float, revs[-1]["path"][-1]))
        out.append(f'<circle class="start" cx="{sx:.1f}" cy="{sy:.1f}" r="5" fill="#15803d"/>')
        out.append(f'<circle class="goal" cx="{gx:.1f}" cy="{gy:.1f}" r="5" fill="#b91c1c"/>')
    # scale bar: 100 m, 200 m, 500 m or 1 km, whichever is near a quarter of the width
    m_per_px = (f.east - f.west) * _M_PER_DEG_LAT * math.cos(math.radians((f.north + f.south) / 2)) / f.w
    bar_m = min((100, 200, 500, 1000, 2000, 5000), key=lambda b: abs(b / m_per_px - f.w / 4))
    bar_px = bar_m / m_per_px
    out.append(f'<g class="scale"><line x1="10" y1="{f.h - 12}" x2="{10 + bar_px:.1f}" y2="{f.h - 12}" '
               f'stroke="#111" stroke-width="3"/><text x="10" y="{f.h - 18}" font-size="12">'
               f'{bar_m if bar_m < 1000 else bar_m // 1000} {"m" if bar_m < 1000 else "km"}</text></g>')
    out.append("</svg>")
    return "".join(out)


def _risk_chart_svg(plan: Mapping[str, Any] | None, elos: float | None) -> str:
    prof = (plan or {}).get("risk_profile") or {}
    dist, seg, risk = prof.get("distance_m") or [], prof.get("length_m") or [], prof.get("risk_per_h") or []
    n = min(len(dist), len(seg), len(risk))
    if n == 0:
        return '<p class="muted">No risk profile (no plan yet).</p>'
    w, h = CHART_SIZE_PX
    left, right, top, bottom = 62, 10, 10, 34
    pw, ph = w - left - right, h - top - bottom
    positive = [float(r) for r in risk[:n] if float(r) > 0]
    lo_v = min([*positive, *([elos] if elos else [])], default=1e-9)
    hi_v = max([*positive, *([elos] if elos else [])], default=1e-6)
    lo, hi = math.floor(math.log10(lo_v)), math.ceil(math.log10(hi_v))
    if hi <= lo:
        hi = lo + 1
    total = max(float(dist[n - 1]) + float(seg[n - 1]), 1e-9)

    def x(d: float) -> float:
        return left + d / total * pw

    def y(r: float) -> float:
        v = math.log10(r) if r > 0 else lo
        return top + (hi - max(lo, min(hi, v))) / (hi - lo) * ph

    out = [f'<svg class="report-chart" xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" '
           f'viewBox="0 0 {w} {h}" role="img" aria-label="risk along the planned path, log scale" '
           f'data-log10-min="{lo}" data-log10-max="{hi}" data-length-m="{total!r}">',
           f'<rect x="{left}" y="{top}" width="{pw}" height="{ph}" fill="#fff" stroke="#999"/>']
    for p in range(lo, hi + 1):
        yy = y(10.0 ** p)
        out.append(f'<line x1="{left}" x2="{left + pw}" y1="{yy:.1f}" y2="{yy:.1f}" stroke="#ddd"/>'
                   f'<text x="{left - 4}" y="{yy + 4:.1f}" font-size="11" text-anchor="end">1e{p}</text>')
    for frac in (0.0, 0.25, 0.5, 0.75, 1.0):
        xx = x(frac * total)
        out.append(f'<text x="{xx:.1f}" y="{h - 18}" font-size="11" text-anchor="middle">'
                   f'{frac * total:.0f}</text>')
    out.append(f'<text x="{left + pw / 2:.0f}" y="{h - 3}" font-size="11" text-anchor="middle">'
               'distance along the path (m)</text>')
    steps = []
    for i in range(n):
        d0, ln, r = float(dist[i]), float(seg[i]), float(risk[i])
        steps.append(f"{x(d0):.1f},{y(r):.1f} {x(d0 + ln):.1f},{y(r):.1f}")
    out.append(f'<polyline class="risk" points="{" ".join(steps)}" fill="none" stroke="#1f5fbf" '
               'stroke-width="1.5"/>')
    if elos:
        ye = y(elos)
        ty = ye - 4 if ye - 4 > top + 12 else ye + 13  # the label below the line at the top of the plot
        out.append(f'<line class="elos" x1="{left}" x2="{left + pw}" y1="{ye:.1f}" y2="{ye:.1f}" '
                   f'stroke="#b91c1c" stroke-width="1.5" stroke-dasharray="6 3"/><text x="{left + pw - 4}" '
                   f'y="{ty:.1f}" font-size="11" text-anchor="end" fill="#b91c1c">'
                   f'ELOS {_sci(elos)} /h</text>')
    out.append("</svg>")
    return "".join(out)


def riskmap_data_url(preview_png: bytes, rows: int, cols: int) -> str:
    """The map part of a risk map's ``preview.png`` (``cols*s x rows*s`` px, north up; its colour bar cut
    off) as a ``data:image/png;base64,...`` URL, for ``render_report(riskmap_png_url=...)``: the picture then
    lies exactly on the map's ``wgs84_bounds`` and the report needs no request to show it.

    >>> from PIL import Image
    >>> buf = io.BytesIO(); Image.new("RGB", (2 * 3 + PREVIEW_BAR_PX, 256)).save(buf, "PNG")
    >>> riskmap_data_url(buf.getvalue(), rows=2, cols=3).startswith("data:image/png;base64,")
    True
    """
    from PIL import Image

    src = Image.open(io.BytesIO(preview_png))
    s = (src.width - PREVIEW_BAR_PX) / cols if cols > 0 else 0
    img: Image.Image = src
    if s >= 1 and rows * s <= src.height:
        img = src.crop((0, 0, round(cols * s), round(rows * s)))
    out = io.BytesIO()
    img.save(out, format="PNG")
    return "data:image/png;base64," + base64.b64encode(out.getvalue()).decode("ascii")


def _plain(v: Any) -> str:
    """A parameter value as text: enums by value, {mean, std} / {low, high} as 'mean 0.7, std 0.2'."""
    if isinstance(v, Mapping):
        return ", ".join(f"{k} {_plain(x)}" for k, x in v.items())
    return str(getattr(v, "value", v))


def _dl(rows: Iterable[tuple[str, Any]]) -> str:
    return "<dl>" + "".join(f"<dt>{_e(k)}</dt><dd>{_e(v)}</dd>" for k, v in rows) + "</dl>"


def render_report(mission: dict[str, Any], events: list[dict[str, Any]], *, riskmap_png_url: str | None,
                  aircraft: dict[str, Any] | None, elos_per_h: float | None,
                  riskmap: dict[str, Any] | None = None) -> str:
    """The mission report page (HTML, no script, every string escaped).

    Parameters
    ----------
    mission
        The mission resource (``GET /api/v1/missions/{id}``); optionally ``plans``: the earlier plan
        revisions, oldest first (the record's ``data["plans"]``), drawn and counted with ``plan``.
    events
        Its events (``GET /api/v1/missions/{id}/events``), in ``seq`` order.
    riskmap_png_url
        The risk-map picture drawn under the map, north up, stretched over the map's bounds: the map part
        of ``preview.png`` only (:func:`riskmap_data_url` crops it and makes a ``data:`` URL, which keeps the
        page self-contained; the CSP allows ``data:`` images), or None.
    aircraft
        The aircraft's parameters (e.g. ``dataclasses.asdict(get_aircraft(id))``; nested mappings such as
        ``{mean, std}`` are shown inline), or None.
    elos_per_h
        The ELOS, casualties per hour; default ``plan.metrics.elos_per_h``.
    riskmap
        The stored risk map's ``meta.json`` (or its resource ``GET /api/v1/riskmaps/{id}``): its
        ``stats.wgs84_bounds`` (or ``wgs84_bounds``) place the picture (default: the operational area's box);
        ``layer_sources`` (population and the other layers), ``label`` and ``created_unix_s`` go to the
        assumptions.

    >>> "<html" in render_report({"id": "m"}, [], riskmap_png_url=None, aircraft=None, elos_per_h=None)
    True
    """
    plan = mission.get("plan") or {}
    metrics = plan.get("metrics") or {}
    revs = _revisions(mission)
    track = [list(map(float, s)) for s in (mission.get("track") or []) if len(s) >= 3]
    elos = _num(elos_per_h) if elos_per_h is not None else _num(metrics.get("elos_per_h"))
    timetable = mission.get("timetable") or {}
    request = mission.get("request") or {}
    altitude = timetable.get("altitude_m", request.get("altitude_m"))
    area = mission.get("operational_area") or {}
    rm = riskmap or {}
    bounds = rm.get("wgs84_bounds") or (rm.get("stats") or {}).get("wgs84_bounds")
    total_ec, shares = expected_casualties_flown(mission)
    max_r = _num(metrics.get("max_risk_per_h"))
    compliant = metrics.get("elos_compliant")
    if compliant is None and max_r is not None and elos is not None:
        compliant = max_r < elos
    verdict = "–" if compliant is None else ("yes: max risk below the ELOS" if compliant else
                                              "NO: the max risk is not below the ELOS")
    mid = mission.get("id", "")

    head = (f'<!doctype html><html lang="en"><head><meta charset="utf-8">'
            f'<meta name="viewport" content="width=device-width, initial-scale=1">'
            f'<title>CloudNav mission report {_e(mid)}</title>'
            f'<link rel="icon" href="/static/favicon.svg" type="image/svg+xml">'
            f'<link rel="stylesheet" href="{REPORT_CSS}"></head><body class="report">')
    parts = [head, f"<header><h1>Mission report <span class=\"mid\">{_e(mid)}</span></h1>"
                   f"<p>Generated {_e(_when(time.time()))} by CloudNav for an authorisation request "
                   f"(risk-based map and risk-aware path, thesis §3.5).</p></header><main>"]
    parts.append("<section><h2>Mission</h2>" + _dl([
        ("mission", mid), ("name", request.get("name") or "–"), ("vehicle", mission.get("vehicle_id")),
        ("mission type", mission.get("mission_type")), ("priority", mission.get("priority")),
        ("emergency", "yes" if mission.get("emergency") else "no"),
        ("state", mission.get("state")), ("reason", mission.get("reason") or "–"),
        ("altitude (above take-off)", f"{_fixed(altitude)} m"),
        ("planner", mission.get("planner") or plan.get("planner") or "–"),
        ("risk map version", mission.get("map_version") or plan.get("map_version") or "–"),
        ("departure", _when(timetable.get("departure_unix_s"))),
        ("arrival (timetable)", _when(timetable.get("arrival_unix_s"))),
        ("cruise speed", f"{_fixed(timetable.get('cruise_speed_mps'))} m/s"),
    ]) + "</section>")
    ac_rows: list[tuple[str, Any]] = [("model", mission.get("aircraft") or "–")]
    if aircraft:
        ac_rows += [(str(k), "–" if v is None else _plain(v)) for k, v in aircraft.items()
                    if not isinstance(v, (list, tuple))]
    parts.append("<section><h2>Aircraft</h2>" + _dl(ac_rows) + "</section>")
    bbox = area.get("bbox")
    parts.append("<section><h2>Operational area</h2>" + _dl([
        ("box (lon, lat)", "–" if not bbox else ", ".join(_fixed(v, 6) for v in bbox)),
        ("area", f"{_fixed((_num(area.get('area_m2')) or math.nan) / 1e6, 3)} km²" if area else "–"),
        ("margin", f"{_fixed(area.get('margin_m'))} m" if area else "–"),
        ("vertices", len(_area_ring(mission))),
    ]) + "</section>")

    legend = "".join(
        f'<li><i class="swatch rev{k % len(_REVISION_COLOURS)}"></i>'
        f'{"offline plan" if k == 0 else "in-flight revision"} {_e(p.get("revision", k))}</li>'
        for k, p in enumerate(revs))
    parts.append("<section class=\"wide\"><h2>Map</h2>"
                 + _map_svg(mission, revs, track, riskmap_png_url, bounds)
                 + f"<ul class=\"legend\">{legend}<li><i class=\"swatch track\"></i>flown track "
                   f"({len(track)} samples)</li><li><i class=\"swatch area\"></i>operational area</li>"
                 + ("<li>under: the risk map</li>" if riskmap_png_url else "") + "</ul></section>")
    parts.append("<section class=\"wide\"><h2>Risk along the planned path</h2>"
                 + _risk_chart_svg(plan, elos)
                 + "<p class=\"muted\">Risk R of each cell the plan in force crosses, casualties per hour "
                   "(log scale; cells with zero risk at the bottom), against the ELOS.</p></section>")

    share_rows = [(f"of which revision {p.get('revision', k)}", _sci(s))
                  for k, (p, s) in enumerate(zip(revs, shares, strict=False))]
    parts.append("<section class=\"wide\"><h2>Risk of the flight</h2>" + _dl([
        ("expected casualties (plan in force)", _sci(metrics.get("expected_casualties"))),
        ("expected casualties of the flight", _sci(total_ec)),
        *share_rows,
        ("length (plan in force)", f"{_fixed(metrics.get('length_m'))} m"),
        ("flight time (plan in force)", f"{_fixed(metrics.get('flight_time_s'))} s"),
        ("mean risk (plan in force)", f"{_sci(metrics.get('mean_risk_per_h'))} /h"),
        ("max risk (plan in force)", f"{_sci(max_r)} /h"),
        ("ELOS", f"{_sci(elos)} /h"),
        ("ELOS compliant", verdict),
    ]) + "<p class=\"muted\">Expected casualties: the integral of R dt along the path (R per hour, dt in "
         "hours). Over in-flight revisions: each earlier revision counts up to the point where the next one "
         "took over (the next revision's first point, projected on it), integrated over its risk profile; "
         "the last revision counts in full.</p></section>")

    rows = []
    for ev in events:
        sev = str(ev.get("severity") or "info")
        cls = sev if sev in ("info", "warning", "critical") else "info"
        rows.append(f'<tr class="{cls}"><td>{_e(ev.get("seq"))}</td><td>{_e(_when(ev.get("t_unix_s")))}</td>'
                    f'<td>{_e(sev)}</td><td>{_e(ev.get("name"))}</td><td>{_e(ev.get("message"))}</td></tr>')
    parts.append("<section class=\"wide\"><h2>Events</h2><div class=\"table-wrap\"><table class=\"events\">"
                 "<thead><tr><th>#</th><th>time</th><th>severity</th><th>event</th><th>message</th></tr></thead>"
                 f"<tbody>{''.join(rows)}</tbody></table></div></section>")

    layer_sources = rm.get("layer_sources") or {}
    pop = layer_sources.get("population_density_ppl_per_m2") or ((rm.get("request") or {}).get("sources")
                                                                 or {}).get("population")
    pop_text = "–" if not pop else _plain(pop)
    other = [f"{k}: {v}" for k, v in layer_sources.items() if k != "population_density_ppl_per_m2"]
    parts.append("<section class=\"wide\"><h2>Assumptions</h2>" + _dl([
        ("risk model", "probabilistic risk-based map (thesis Ch. 3): for each cell, the casualty rate "
                       "if a failure occurs there, over four descent events (ballistic, uncontrolled glide, "
                       "parachute, fly-away) with their probabilities, the aircraft's parameters, their "
                       "uncertainties, sheltering and wind"),
        ("altitude", f"{_fixed(altitude)} m above the take-off point, constant along the path"),
        ("population source", pop_text),
        ("other layers", "; ".join(other) or "–"),
        ("risk map", f"{mission.get('map_version') or '–'}"
                     + (f" ({rm.get('label')})" if rm.get("label") else "")),
        ("risk map computed", _when(rm.get("updated_unix_s") or rm.get("created_unix_s"))),
        ("plan computed", _when(mission.get("updated_unix_s"))),
        ("report computed", _when(time.time())),
        ("coordinates", "WGS84; map north-up, equirectangular"),
    ]) + "</section>")
    parts.append("</main><footer>Map data © OpenStreetMap contributors (ODbL) where the risk map uses it."
                 "</footer></body></html>")
    return "".join(parts)
