"""The mission report page: parses, shows the input's numbers, escapes every string, and its map maps back
to the input coordinates within a pixel."""

from __future__ import annotations

import re
from html.parser import HTMLParser
from typing import ClassVar

import pytest

from app.coordinator.report import PREVIEW_BAR_PX, expected_casualties_flown, render_report, riskmap_data_url

HOSTILE = "<img src=x onerror=alert(1)>"
PATH0 = [[60.1690, 24.9420], [60.1700, 24.9440], [60.1712, 24.9455]]
PATH1 = [[60.1695, 24.9430], [60.1705, 24.9432], [60.1712, 24.9455]]
TRACK = [[1.0e9, 60.1690, 24.9420, 0.0], [1.0e9 + 10, 60.1693, 24.9426, 40.0],
         [1.0e9 + 20, 60.1695, 24.9430, 40.0]]


def plan(revision: int, path: list[list[float]], ec: float, length: float) -> dict:
    return {"revision": revision, "path": path, "map_version": "rm-1", "planner": "riskastar",
            "metrics": {"length_m": length, "flight_time_s": length / 10.0, "expected_casualties": ec,
                        "mean_risk_per_h": 3.25e-7, "max_risk_per_h": 8.5e-7, "elos_per_h": 1e-6,
                        "elos_compliant": True},
            "risk_profile": {"distance_m": [0.0, 100.0, 200.0], "length_m": [100.0, 100.0, length - 200.0],
                             "risk_per_h": [2e-7, 8.5e-7, 0.0], "risk_cost": [0.1, 0.2, 0.0]}}


@pytest.fixture
def mission() -> dict:
    return {
        "id": "m-42", "vehicle_id": HOSTILE, "state": "active", "reason": None, "mission_type": "medical",
        "priority": 70, "emergency": False, "created_unix_s": 1.0e9, "updated_unix_s": 1.0e9 + 5,
        "request": {"altitude_m": 40.0, "name": "<b>bold</b>"}, "aircraft": "mavic", "planner": "riskastar",
        "map_version": "rm-1",
        "operational_area": {"geojson": {"type": "Polygon", "coordinates": [[
            [24.9410, 60.1685], [24.9465, 60.1685], [24.9465, 60.1718], [24.9410, 60.1718],
            [24.9410, 60.1685]]]},
            "bbox": [24.9410, 60.1685, 24.9465, 60.1718], "margin_m": 50.0, "area_m2": 112233.0},
        "plans": [plan(0, PATH0, 4.0e-9, 320.0)],
        "plan": plan(1, PATH1, 1.5e-9, 250.0),
        "timetable": {"departure_unix_s": 1.0e9, "arrival_unix_s": 1.0e9 + 40, "length_m": 250.0,
                      "cruise_speed_mps": 10.0, "altitude_m": 40.0},
        "track": TRACK,
    }


EVENTS = [
    {"seq": 1, "t_unix_s": 1.0e9, "name": "mission.requested", "severity": "info", "message": "asked",
     "data": {}},
    {"seq": 2, "t_unix_s": 1.0e9 + 9, "name": "mission.off_schedule", "severity": "warning",
     "message": "late </td><script>alert(2)</script>", "data": {}},
]


class Tree(HTMLParser):
    """Collects start tags with attributes, text, and checks that every element that opens closes."""

    VOID: ClassVar[set[str]] = {"meta", "link", "br", "img", "input", "hr", "circle", "rect", "line",
                                "polyline", "polygon", "image"}

    def __init__(self) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.text: list[str] = []
        self.stack: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_startendtag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))

    def handle_endtag(self, tag):
        assert self.stack and self.stack[-1] == tag, f"</{tag}> closes {self.stack[-1:]}"
        self.stack.pop()

    def handle_data(self, data):
        self.text.append(data)


def parse(html: str) -> Tree:
    t = Tree()
    t.feed(html)
    t.close()
    assert t.stack == [], f"unclosed: {t.stack}"
    return t


def render(mission: dict, **kw) -> str:
    args = {"riskmap_png_url": "data:image/png;base64,iVBORw0KGgo=",
            "aircraft": {"name": "DJI Mavic", "mass_kg": 0.734},
            "elos_per_h": 1e-6, "riskmap": {  # a stored map's meta.json
                "stats": {"wgs84_bounds": [24.9400, 60.1680, 24.9470, 60.1720]}, "label": "test map",
                "created_unix_s": 1.0e9 - 3600,
                "layer_sources": {"population_density_ppl_per_m2": "uniform 0.0005 /m2",
                                  "sheltering": "uniform 2"}}}
    args.update(kw)
    return render_report(mission, EVENTS, **args)


def test_the_page_parses_and_has_no_script(mission):
    html = render(mission)
    t = parse(html)
    names = [tag for tag, _ in t.tags]
    assert "script" not in names and "style" not in names
    assert not any(k.startswith("on") for _, a in t.tags for k in a)
    assert names.count("svg") == 2
    assert any(tag == "link" and a.get("rel") == "stylesheet" for tag, a in t.tags)


def test_the_page_shows_the_numbers_of_the_input(mission):
    text = " ".join(parse(render(mission)).text)
    for s in ("m-42", "medical", "70", "mavic", "DJI Mavic", "0.734", "40.0 m", "250.0 m", "25.0 s",
              "1.5e-09", "3.25e-07 /h", "8.5e-07 /h", "1e-06 /h", "yes: max risk below the ELOS",
              "0.112 km²", "50.0 m", "uniform 0.0005 /m2", "sheltering: uniform 2", "rm-1 (test map)",
              "2001-09-09 00:46:40 UTC", "mission.off_schedule", "riskastar"):
        assert s in text, s
    total, shares = expected_casualties_flown(mission)
    assert f"{total:.3g}" in text and shares[1] == 1.5e-9


def test_expected_casualties_sum_the_flown_part_of_each_revision(mission):
    total, (s0, s1) = expected_casualties_flown(mission)
    # revision 1 starts at PATH1[0] = [60.1695, 24.9430], which lies on PATH0's first leg at ~80 m of it
    # (its first 100 m are at 2e-7 /h): 2e-7 * s / 10 m/s / 3600
    lat0, lon0 = PATH0[0]
    import math

    dx = (24.9430 - lon0) * 111_320 * math.cos(math.radians(lat0))
    dy = (60.1695 - lat0) * 111_320
    ex, ey = (24.9440 - lon0) * 111_320 * math.cos(math.radians(lat0)), (60.1700 - lat0) * 111_320
    s = (dx * ex + dy * ey) / math.hypot(ex, ey)
    assert s0 == pytest.approx(2e-7 * s / 10.0 / 3600.0, rel=1e-3)
    assert s1 == 1.5e-9 and total == pytest.approx(s0 + s1)
    one = {"plan": mission["plan"]}
    assert expected_casualties_flown(one) == (1.5e-9, [1.5e-9])
    assert expected_casualties_flown({}) == (None, [])


def test_every_string_is_escaped(mission):
    html = render(mission, aircraft={"name": HOSTILE})
    assert HOSTILE not in html and "<script>" not in html and "<b>bold</b>" not in html
    assert "&lt;img src=x onerror=alert(1)&gt;" in html
    t = parse(html)
    assert not any(tag in ("img", "script", "b") for tag, _ in t.tags)
    assert HOSTILE in "".join(t.text)  # shown as text


def test_a_hostile_image_url_stays_an_attribute(mission):
    html = render(mission, riskmap_png_url='x" onload="alert(1)')
    t = parse(html)
    (img,) = [a for tag, a in t.tags if tag == "image"]
    assert img["href"] == 'x" onload="alert(1)' and "onload" not in img


def _inverse(svg: dict[str, str | None], w: float = 640.0, h: float = 480.0):
    west, east = float(svg["data-west"]), float(svg["data-east"])
    south, north = float(svg["data-south"]), float(svg["data-north"])
    def back(x: float, y: float) -> tuple[float, float]:
        return north - y / h * (north - south), west + x / w * (east - west)

    return back, (east - west) / w, (north - south) / h


def test_svg_paths_map_back_to_the_input_within_a_pixel(mission):
    t = parse(render(mission))
    svg = next(a for tag, a in t.tags if tag == "svg" and "report-map" in (a.get("class") or ""))
    back, deg_per_px_lon, deg_per_px_lat = _inverse(svg)
    assert 1e-7 < deg_per_px_lat < 1e-4  # a few km at most on 480 px
    lines = {a.get("data-revision") or a["class"]: a["points"] for tag, a in t.tags if tag == "polyline"
             and a.get("class") in ("plan", "track")}
    expected = {"0": PATH0, "1": PATH1, "track": [[p[1], p[2]] for p in TRACK]}
    for key, latlons in expected.items():
        pts = [tuple(map(float, p.split(","))) for p in lines[key].split()]
        assert len(pts) == len(latlons)
        for (x, y), (lat, lon) in zip(pts, latlons, strict=True):
            blat, blon = back(x, y)
            assert abs(blat - lat) <= deg_per_px_lat and abs(blon - lon) <= deg_per_px_lon, (key, x, y)
    # the risk-map picture sits on its wgs84 bounds
    (img,) = [a for tag, a in t.tags if tag == "image"]
    x0, y0 = float(img["x"]), float(img["y"])
    x1, y1 = x0 + float(img["width"]), y0 + float(img["height"])
    n, w = back(x0, y0)
    s, e = back(x1, y1)
    assert abs(w - 24.9400) <= deg_per_px_lon and abs(e - 24.9470) <= deg_per_px_lon
    assert abs(n - 60.1720) <= deg_per_px_lat and abs(s - 60.1680) <= deg_per_px_lat
    # north-up, square metres: a degree of latitude is 1/cos(lat) times as many pixels as one of longitude
    import math

    assert deg_per_px_lon * math.cos(math.radians(60.17)) == pytest.approx(deg_per_px_lat, rel=1e-6)


def test_the_risk_chart_is_log_scale_with_the_elos(mission):
    t = parse(render(mission))
    chart = next(a for tag, a in t.tags if tag == "svg" and "report-chart" in (a.get("class") or ""))
    lo, hi = int(chart["data-log10-min"]), int(chart["data-log10-max"])
    assert (lo, hi) == (-7, -6)
    (elos,) = [a for tag, a in t.tags if tag == "line" and a.get("class") == "elos"]
    # the ELOS 1e-6 is the top of a -7..-6 decade: the plot's top edge (y = 10)
    assert float(elos["y1"]) == pytest.approx(10.0)
    risk = next(a for tag, a in t.tags if tag == "polyline" and a.get("class") == "risk")
    ys = [float(p.split(",")[1]) for p in risk["points"].split()]
    top, ph = 10.0, 260 - 10 - 34
    assert ys[0] == pytest.approx(top + (hi - math_log10(2e-7)) / (hi - lo) * ph, abs=0.06)


def math_log10(v: float) -> float:
    import math

    return math.log10(v)


def test_degenerate_mission_renders():
    html = render_report({"id": "empty"}, [], riskmap_png_url=None, aircraft=None, elos_per_h=None)
    t = parse(html)
    text = " ".join(t.text)
    assert "Nothing to draw" in text and "No risk profile" in text
    assert re.search(r"expected casualties of the flight\s*–", text)


def test_riskmap_data_url_keeps_the_map_part_of_the_preview():
    import base64
    import io

    import numpy as np
    from PIL import Image

    from app.navigator.maps.formats.outputs import render_preview

    values = np.full((20, 30), 1e-7)
    values[0, 0] = -1.0  # a forbidden (black) cell at the north-west corner
    buf = io.BytesIO()
    render_preview(values).save(buf, format="PNG")
    url = riskmap_data_url(buf.getvalue(), rows=20, cols=30)
    assert url.startswith("data:image/png;base64,")
    img = Image.open(io.BytesIO(base64.b64decode(url.split(",", 1)[1])))
    s = 13  # render_preview's scale: ceil(256 / 20)
    assert img.size == (30 * s, 20 * s) and PREVIEW_BAR_PX == 110
    assert img.getpixel((0, 0)) == (0, 0, 0) and img.getpixel((30 * s - 1, 20 * s - 1)) != (255, 255, 255)


def test_aircraft_parameters_are_shown_inline(mission):
    from dataclasses import asdict

    from app.riskmap.aircraft import get_aircraft

    text = " ".join(parse(render(mission, aircraft=asdict(get_aircraft("evo")))).text)
    for s in ("ADPM EVO", "multirotor", "0.3", "mean 0.7, std 0.2", "low 0.0, high 9.7",
              "ballistic_per_h 0.015"):
        assert s in text, s
