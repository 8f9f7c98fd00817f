"""Table 4.6 style benchmark: RRT* (OMPL), dynamic RRT*, riskRRT^X offline and online on a risk map.

Run: ``.venv/bin/python bench/planning_rrt.py [--map street|random] [--nodes 10000] [--seeds 1]``.

The map loader is pluggable (``LOADERS``): a loader returns ``(risk_per_h, GridGeometry)`` in the frame
of :mod:`app.navigation.risk_integral` (row 0 south, non-finite = forbidden). ``street`` crops the
Moving AI Berlin street map to the thesis' 176 x 229 cells at 5 m and lays a smooth synthetic risk field
on it; ``random`` is a smooth field with rectangular no-fly zones. Real risk maps (app.riskmap) can be
added as another loader.

Scenarios (§4.4.2): (1) risk values change; (2) new obstacles on the path and risk change; (3)
obstacles removed and risk change. Costs are ∫ R dt in expected casualties (h^-1 x h), as in Table 4.6.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.navigation.baselines.dynamic_rrtstar import DynamicRRTStar, DynamicRRTStarParams  # noqa: E402
from app.navigation.baselines.rrtstar_ompl import ompl_rrtstar_subprocess  # noqa: E402
from app.navigation.risk_integral import (  # noqa: E402
    GridGeometry,
    segment_risk_integral_sampled,
    segments_risk_integral,
)
from app.navigation.riskrrtx import RiskRRTX  # noqa: E402
from app.resources import default_datasets_dir  # noqa: E402

SPEED = 15.0
CELL = 5.0
ROWS, COLS = 229, 176


def smooth_risk(shape: tuple[int, int], seed: int) -> np.ndarray:
    f = gaussian_filter(np.random.default_rng(seed).random(shape), 6.0)
    return 1e-8 + (f - f.min()) / (f.max() - f.min()) * 9.9e-7


def load_street(seed: int) -> tuple[np.ndarray, GridGeometry]:
    path = default_datasets_dir() / "movingai" / "street" / "Berlin_0_512.map"
    lines = path.read_text().replace("\r", "").split("\n")
    h = int(lines[1].split()[1])
    grid = np.array([list(r) for r in lines[4:4 + h]])
    free = np.isin(grid, [".", "G", "S"])[100:100 + ROWS, 100:100 + COLS][::-1]
    risk = smooth_risk((ROWS, COLS), seed)
    return np.where(free, risk, np.inf), GridGeometry(0.0, 0.0, CELL)


def load_random(seed: int) -> tuple[np.ndarray, GridGeometry]:
    rng = np.random.default_rng(seed + 1000)
    risk = smooth_risk((ROWS, COLS), seed)
    for _ in range(12):
        i, j = rng.integers(0, ROWS - 20), rng.integers(0, COLS - 20)
        risk[i:i + rng.integers(5, 20), j:j + rng.integers(5, 20)] = np.inf
    return risk, GridGeometry(0.0, 0.0, CELL)


LOADERS: dict[str, Callable[[int], tuple[np.ndarray, GridGeometry]]] = {"street": load_street,
                                                                         "random": load_random}


def free_point(risk: np.ndarray, near_xy: tuple[float, float]) -> np.ndarray:
    i, j = np.nonzero(np.isfinite(risk))
    c = np.c_[(j + 0.5) * CELL, (i + 0.5) * CELL]
    return c[np.argmin(np.hypot(c[:, 0] - near_xy[0], c[:, 1] - near_xy[1]))]


def cost_of(risk: np.ndarray, geo: GridGeometry, w: np.ndarray) -> float:
    if len(w) < 2:
        return float("inf")
    return float(segments_risk_integral(risk, geo, w[:-1], w[1:]).sum() / (SPEED * 3600))


def changed_map(risk: np.ndarray, scenario: int, path: np.ndarray, seed: int) -> np.ndarray:
    new = np.where(np.isfinite(risk), smooth_risk(risk.shape, seed + 50 + scenario), np.inf)
    if scenario == 2:
        mid = path[len(path) // 2]
        i, j = int(mid[1] // CELL), int(mid[0] // CELL)
        new[max(i - 8, 0):i + 8, max(j - 8, 0):j + 8] = np.inf
    if scenario == 3:
        blocked = ~np.isfinite(risk)
        rows = slice(ROWS // 3, 2 * ROWS // 3)
        cols = slice(COLS // 3, 2 * COLS // 3)
        sub = new[rows, cols]
        sub[blocked[rows, cols]] = smooth_risk(risk.shape, 7)[rows, cols][blocked[rows, cols]]
    return new


def row(scn: int, alg: str, phase: str, nodes: int, t: float, cost: float) -> None:
    print(f"{scn:>3} {alg:<14} {phase:<8} {nodes:>7} {t:>10.3f} {cost:>12.4e}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--map", choices=sorted(LOADERS), default="street")
    ap.add_argument("--nodes", type=int, default=10000)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--no-ompl", action="store_true")
    a = ap.parse_args()
    risk, geo = LOADERS[a.map](0)
    start = free_point(risk, (40.0, 40.0))
    goal = free_point(risk, (COLS * CELL - 40.0, ROWS * CELL - 40.0))
    print(f"map {a.map} {ROWS}x{COLS} cells at {CELL} m, start {start}, goal {goal}, {a.nodes} nodes")
    print(f"{'scn':>3} {'algorithm':<14} {'phase':<8} {'nodes':>7} {'time [s]':>10} {'cost':>12}")
    warm = RiskRRTX(risk, geo, goal, SPEED, np.random.default_rng(0))  # compile/load numba caches
    warm.offline(200)
    warm.plan_from(start)
    warm.online(start, risk)
    DynamicRRTStar(risk, geo, goal, SPEED, np.random.default_rng(0)).offline(200)
    ratios = []
    for scn in (1, 2, 3):
        for seed in range(a.seeds):
            t0 = time.perf_counter()
            x = RiskRRTX(risk, geo, goal, SPEED, np.random.default_rng(seed))
            x.offline(a.nodes)
            px = x.plan_from(start)
            t_off = time.perf_counter() - t0
            new = changed_map(risk, scn, px.waypoints_xy_m, seed)
            if not a.no_ompl:
                for phase, m in (("old map", risk), ("new map", new)):
                    r = ompl_rrtstar_subprocess(m, geo, start, goal, n_iterations=a.nodes, timeout_s=600.0,
                                                seed=seed + 1)
                    if r is not None:
                        row(scn, "RRT* (OMPL)", phase, r.n_vertices, r.solve_time_s,
                            r.cost_risk_m / (SPEED * 3600))
            t0 = time.perf_counter()
            d = DynamicRRTStar(risk, geo, goal, SPEED, np.random.default_rng(seed),
                               DynamicRRTStarParams(regrow_samples=a.nodes * 2 // 5))
            d.offline(a.nodes)
            pd = d.plan_from(start)
            row(scn, "dynamic RRT*", "offline", d.n_nodes, time.perf_counter() - t0, pd.cost_casualties)
            t0 = time.perf_counter()
            qd = d.online(start, new)
            row(scn, "dynamic RRT*", "online", d.n_nodes, time.perf_counter() - t0, qd.cost_casualties)
            row(scn, "riskRRT^X", "offline", x.n_nodes, t_off, px.cost_casualties)
            t0 = time.perf_counter()
            qx = x.online(start, new)
            t_on = time.perf_counter() - t0
            row(scn, "riskRRT^X", "online", x.n_nodes, t_on, qx.cost_casualties)
            assert abs(cost_of(new, geo, qx.waypoints_xy_m) - qx.cost_casualties) <= 1e-9 * qx.cost_casualties
            ratios.append((t_off, t_on))
    off = np.mean([r[0] for r in ratios])
    on = np.mean([r[1] for r in ratios])
    print(f"riskRRT^X at {a.nodes} nodes: offline {off:.3f} s, online {on * 1e3:.1f} ms, "
          f"online/offline = {on / off:.3f} (thesis: 0.45-0.62 s vs 4.9-5.6 s, ratio ~0.1)")
    # compiled kernel vs the plain reference (fine midpoint sampling) on the same segments
    rng = np.random.default_rng(0)
    fin = np.argwhere(np.isfinite(risk))
    pa = (fin[rng.integers(0, len(fin), 2000)][:, ::-1] + 0.5) * CELL
    pb = pa + rng.normal(0.0, 15.0, pa.shape)
    pb = np.clip(pb, 0.0, [COLS * CELL - 1e-6, ROWS * CELL - 1e-6])
    t0 = time.perf_counter()
    segments_risk_integral(risk, geo, pa, pb)
    t_fast = time.perf_counter() - t0
    t0 = time.perf_counter()
    for k in range(len(pa)):
        segment_risk_integral_sampled(risk, geo, pa[k], pb[k], 50)
    t_ref = time.perf_counter() - t0
    print(f"edge integral, 2000 edges: numba {t_fast * 1e3:.2f} ms, numpy sampled reference "
          f"{t_ref * 1e3:.1f} ms, speed-up x{t_ref / t_fast:.0f}")


if __name__ == "__main__":
    main()
