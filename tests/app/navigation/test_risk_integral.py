"""The compiled risk line integral (4.16)-(4.17) against independent references."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import LineString, box
from shapely.ops import unary_union

from app.navigation.risk_integral import (
    GridGeometry,
    path_time_integrated_risk,
    segment_risk_integral,
    segment_risk_integral_sampled,
    segments_risk_integral,
)


@pytest.fixture()
def field() -> tuple[np.ndarray, GridGeometry]:
    rng = np.random.default_rng(42)
    risk = rng.uniform(0.1, 1.0, (40, 50))
    risk[rng.random(risk.shape) < 0.08] = np.inf
    return risk, GridGeometry(-7.0, 3.0, 5.0)


def _segments(geo: GridGeometry, shape: tuple[int, int], n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    lo = np.array([geo.origin_x_m, geo.origin_y_m])
    hi = lo + np.array([shape[1], shape[0]]) * geo.cell_m
    a = rng.uniform(lo, hi, (n, 2))
    b = np.clip(a + rng.normal(0.0, 25.0, (n, 2)), lo, hi - 1e-9)
    return a, b


def test_matches_fine_midpoint_sampling_within_its_error_bound(field):
    risk, geo = field
    a, b = _segments(geo, risk.shape, 400, 1)
    got = segments_risk_integral(risk, geo, a, b)
    spc = 400
    checked = 0
    for k in range(len(a)):
        ref = segment_risk_integral_sampled(risk, geo, a[k], b[k], samples_per_cell=spc)
        if not (math.isfinite(ref) and math.isfinite(got[k])):
            continue
        length = float(np.hypot(*(b[k] - a[k])))
        n = max(1, math.ceil(length / geo.cell_m * spc))
        crossings = np.abs(np.floor((b[k] - [geo.origin_x_m, geo.origin_y_m]) / geo.cell_m)
                           - np.floor((a[k] - [geo.origin_x_m, geo.origin_y_m]) / geo.cell_m)).sum()
        bound = (crossings + 2) * (length / n) * 1.0  # midpoint rule on a step function, |Δr| <= 1
        assert abs(got[k] - ref) <= bound + 1e-12
        checked += 1
    assert checked > 100


def test_forbidden_crossing_agrees_with_shapely(field):
    risk, geo = field
    rows, cols = np.nonzero(~np.isfinite(risk))
    c = geo.cell_m
    blocked = unary_union([box(geo.origin_x_m + j * c, geo.origin_y_m + i * c,
                               geo.origin_x_m + (j + 1) * c, geo.origin_y_m + (i + 1) * c)
                           for i, j in zip(rows, cols, strict=True)])
    a, b = _segments(geo, risk.shape, 400, 2)
    got = segments_risk_integral(risk, geo, a, b)
    n_blocked = 0
    for k in range(len(a)):
        overlap = LineString([a[k], b[k]]).intersection(blocked).length
        if 0 < overlap < 1e-6:
            continue  # grazing a corner: measure-zero case, not decided by shapely's tolerance
        assert (overlap > 0) == (not math.isfinite(got[k]))
        n_blocked += overlap > 0
    assert 20 < n_blocked < 380


def test_exact_value_on_a_row_and_symmetry():
    risk = np.array([[1.0, 2.0, 3.0, 4.0]])
    geo = GridGeometry(0.0, 0.0, 10.0)
    # from x=5 (middle of cell 0) to x=35 (middle of cell 3): 5*1 + 10*2 + 10*3 + 5*4
    assert segment_risk_integral(risk, geo, (5.0, 5.0), (35.0, 5.0)) == pytest.approx(75.0, rel=1e-12)
    assert segment_risk_integral(risk, geo, (35.0, 5.0), (5.0, 5.0)) == pytest.approx(75.0, rel=1e-12)
    assert segment_risk_integral(risk, geo, (5.0, 5.0), (45.0, 5.0)) == math.inf  # leaves the grid


def test_corner_crossing_does_not_cut_a_blocked_corner():
    risk = np.ones((2, 2))
    risk[0, 1] = np.inf
    geo = GridGeometry(0.0, 0.0, 1.0)
    assert segment_risk_integral(risk, geo, (0.5, 0.5), (1.5, 1.5)) == math.inf
    risk[0, 1] = 1.0
    assert segment_risk_integral(risk, geo, (0.5, 0.5), (1.5, 1.5)) == pytest.approx(math.sqrt(2))


def test_time_integral_conversion_one_hour():
    # 36 km at 10 m/s is one hour over 2e-7 /h: 2e-7 casualties
    risk = np.full((1, 3700), 2e-7)
    geo = GridGeometry(0.0, 0.0, 10.0)
    w = np.array([[5.0, 5.0], [36005.0, 5.0]])
    assert path_time_integrated_risk(risk, geo, w, 10.0) == pytest.approx(2e-7, rel=1e-12)
