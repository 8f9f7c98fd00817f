"""Regression: every path the dynamic planner hands out is valid, judged by an independent check.

The bug (integration test ``test_robot_nav``: edges crossing the inflated static g4s office map): the
0.10 m resampling (``Interpolate``, Alg. 9 line 17) dropped the vertices of the shortcut / smoothed
polyline, and the shortcut leaves its vertices on the very edge of the inflated walls, so a chord spanning
a vertex cut that corner across a blocked cell; the "corner-free" fallback had the same chords and was not
re-checked. A kept path is post-processed again every loop, so the cut showed up in KEEP loops too.

The scene reproduces it without OMPL (deterministic): a slanted, rasterised wall (a staircase edge, as on
a real map), last loop's path hugging it, a person stepping onto it, fixed seeds. The check is independent
of the planner's masks and cell walk: each path is sampled every 2 mm; the centre of the cell holding
each sample must lie farther than ``r + res*sqrt(2)/2`` (the same inflation as the planner's) from every
blocked cell centre (KD-tree) and farther than ``r + r_person + res*sqrt(2)/2`` from the person; and the
samples themselves farther than ``r`` / ``r + r_person`` (the physical guarantee).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from app.navigation.crowd.occupancy import SearchSpace
from app.navigation.crowd.planner import DynamicPlanner, DynamicPlannerParams, LoopAction
from app.navigation.crowd.postprocess import interpolate, local_shortcut, postprocess

R, R_PERSON, RES = 0.3, 0.25, 0.05
ROWS, COLS = 120, 200  # 6 m x 10 m
TOL = RES * math.sqrt(2.0) / 2.0


class _Origin:
    x_m = 0.0
    y_m = 0.0
    theta_rad = 0.0


class _Grid:
    """An ``OccupancyGrid``-shaped map: border walls and a slanted 16 cm wall ``y = slope * x + 3.2``."""

    resolution_m = RES
    origin = _Origin()

    def __init__(self, slope: float) -> None:
        yy, xx = (np.mgrid[0:ROWS, 0:COLS] + 0.5) * RES
        occ = np.zeros((ROWS, COLS), bool)
        occ[:2] = occ[-2:] = True
        occ[:, :2] = occ[:, -2:] = True
        occ |= np.abs(yy - (slope * xx + 3.2)) / math.hypot(1.0, slope) <= 0.08
        self.occupied = occ
        self.free = ~occ


def _hugging_path(static: SearchSpace, slope: float) -> np.ndarray:
    """Last loop's path: the 4-connected staircase of the highest free cells under the wall (5 cm steps)."""
    free = static.blocked == 0
    tops = []
    for j in range(30, COLS - 30):
        i = int((slope * (j + 0.5) * RES + 3.2) / RES)
        while not free[i, j]:
            i -= 1
        tops.append((j, i))
    cells = []
    for (j, i), (j2, i2) in itertools.pairwise(tops):
        cells += [(j, i), (j, min(i, i2)), (j2, min(i, i2))]
    cells.append(tops[-1])
    c = np.array(cells)
    path = static.cells_to_world(c[:, 1], c[:, 0])
    keep = np.ones(len(path), bool)
    keep[1:] = np.hypot(*np.diff(path, axis=0).T) > 1e-9
    path = path[keep]
    assert static.path_valid(path)  # consecutive centres share a cell edge: valid by construction
    return path


def _blocked_tree(grid: _Grid) -> cKDTree:
    ii, jj = np.nonzero(grid.occupied | ~grid.free)
    return cKDTree(np.stack([(jj + 0.5) * RES, (ii + 0.5) * RES], axis=1))


def _violations(tree: cKDTree, people: np.ndarray, path: np.ndarray) -> list[int]:
    """Edges of ``path`` (index k: state k -> k+1) that the independent check rejects."""
    bad = []
    for k in range(len(path) - 1):
        a, b = path[k], path[k + 1]
        n = max(2, math.ceil(float(np.hypot(*(b - a))) / 0.002) + 1)
        pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        centres = (np.floor(pts / RES) + 0.5) * RES  # the cell each sample is in
        ok = (tree.query(centres)[0] > R + TOL).all() and (tree.query(pts)[0] > R).all()
        if len(people):
            ok = ok and (cKDTree(people).query(centres)[0] > R + R_PERSON + TOL).all()
            ok = ok and (cKDTree(people).query(pts)[0] > R + R_PERSON).all()
        if not ok:
            bad.append(k)
    return bad


@pytest.mark.parametrize(("slope", "seed", "frac"), [(0.12, 0, 0.5), (0.2, 4, 0.3)])
def test_kept_and_repaired_paths_along_a_slanted_wall_stay_valid(slope: float, seed: int,
                                                                 frac: float) -> None:
    grid = _Grid(slope)
    static = SearchSpace.from_map(grid, R)
    tree = _blocked_tree(grid)
    path = _hugging_path(static, slope)
    assert _violations(tree, np.zeros((0, 2)), path) == []  # the check agrees the start path is valid
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
    person = path[int(np.searchsorted(s, frac * s[-1]))] + [0.0, -0.3]
    pl = DynamicPlanner(static, path[-1], DynamicPlannerParams(sensing_range_m=np.inf),
                        np.random.default_rng(seed))
    pl.path = path  # last loop's path (no OMPL solve: the loops below are deterministic)
    actions = []
    for k, people in enumerate([person[None], person[None], np.zeros((0, 2))]):
        out = pl.step(None, people if len(people) else None, (*path[0], 0.0), 0.2 * k)
        actions.append(out.action)
        assert out.result.ok, (k, out.result.message)  # the planner's own gate did not have to fire
        p = out.path_xy_m
        assert np.allclose(p[0], path[0]) and np.allclose(p[-1], path[-1])
        assert np.hypot(*np.diff(p, axis=0).T).max() <= 0.10 + 1e-9  # states every <= 0.10 m
        assert _violations(tree, people, p) == [], (k, out.action)
        assert _violations(tree, np.zeros((0, 2)), p) == []  # so also valid in the static map alone
    assert actions == [LoopAction.REPAIR, LoopAction.KEEP, LoopAction.KEEP]


def test_resampling_with_the_space_keeps_a_valid_polyline_valid() -> None:
    """Property: shortcut polylines (vertices on the inflated edge of the slanted wall) stay valid."""
    grid = _Grid(0.2)
    static = SearchSpace.from_map(grid, R)
    tree = _blocked_tree(grid)
    stair = _hugging_path(static, 0.2)
    rng = np.random.default_rng(5)
    cut = 0
    for _ in range(30):
        a, window_m = int(rng.integers(0, len(stair) // 2)), float(rng.uniform(0.5, 4.0))
        poly = local_shortcut(static, stair[a:], window_m)
        assert static.path_valid(poly)
        cut += int(not static.path_valid(interpolate(poly, 0.1)))  # arc-length resampling alone cuts
        q = interpolate(poly, 0.1, static)
        assert _violations(tree, np.zeros((0, 2)), q) == []
        assert np.hypot(*np.diff(q, axis=0).T).max() <= 0.10 + 1e-9
        assert np.allclose(q[[0, -1]], poly[[0, -1]])
        assert _violations(tree, np.zeros((0, 2)), postprocess(static, poly)) == []
    assert cut > 0  # the scene does exercise the corner cut
