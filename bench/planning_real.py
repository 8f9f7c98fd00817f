"""The thesis' planning comparisons (Ch. 4) on REAL risk maps built with app.riskmap from the shipped data:
central Helsinki (OSM buildings, dasymetric population, no-fly zones, coverage) and central Milan (ISTAT
2021 census grid), assessed for the Yuneec EVO (the aircraft "acceptable in most cells", §3.4) at 50 m.

Tables (functions of bench/planning.py and bench/planning_rrt.py, reused by import):

* 4.1  riskA* k sweep;  4.3  A*, RA*, riskA* with / without post-optimisation;
* 4.4/4.5  Borderland against riskA* from scratch after local map changes;
* 4.6  RRT* (OMPL), dynamic RRT*, riskRRT^X offline and online, on scenarios built from the real data:
  (1) the population of another hour of the day, (2) the same plus a new no-fly zone across the path,
  (3) the same with the no-fly zones lifted (obstacles removed).

Run from the repository root::

    .venv/bin/python bench/planning_real.py --quick          # fewer pairs / trials, 4000 RRT nodes
    .venv/bin/python bench/planning_real.py                  # as the thesis: 100/200 pairs, 10,000 nodes
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy import ndimage

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "bench"))

import planning as grid_bench  # noqa: E402  (bench/planning.py)
import planning_rrt as rrt_bench  # noqa: E402  (bench/planning_rrt.py)

from app.navigation import PlanningProblem, riskastar  # noqa: E402
from app.navigation.baselines.dynamic_rrtstar import DynamicRRTStar, DynamicRRTStarParams  # noqa: E402
from app.navigation.baselines.rrtstar_ompl import ompl_rrtstar_subprocess  # noqa: E402
from app.navigation.risk_integral import GridGeometry  # noqa: E402
from app.navigation.riskrrtx import RiskRRTX  # noqa: E402
from app.navigator.maps.formats.demo import helsinki_layers, milan_layers  # noqa: E402
from app.riskmap.aircraft import get_aircraft  # noqa: E402
from app.riskmap.assessment import MissionProfile, RiskParams, assess_risk  # noqa: E402

ELOS = grid_bench.ELOS
AIRCRAFT = "evo"


def real_map(city: str, cell_m: float, *, hour: float | None = None, no_zones: bool = False,
             seed: int = 0) -> tuple[np.ndarray, float, str]:
    """``(risk_per_h, cell_m, name)``: layers from app.navigator.maps.formats.demo, then the assessment."""
    kw: dict[str, object] = {"cell_size_m": cell_m}
    if hour is not None:
        kw["hour"] = hour
    if no_zones:
        kw["zones"] = []
    layers = helsinki_layers(**kw) if city == "helsinki" else milan_layers(**kw)  # type: ignore[arg-type]
    res = assess_risk(layers.as_risk_layers(), get_aircraft(AIRCRAFT), MissionProfile(),
                      RiskParams(n_samples=20000), np.random.default_rng(seed))
    tag = f"{city}{'' if hour is None else f'@{hour:g}h'}{'-nozones' if no_zones else ''}"
    return np.asarray(res.total_per_h, dtype=np.float64), cell_m, f"{tag} ({AIRCRAFT}, {cell_m:g} m)"


def describe(risk: np.ndarray, name: str) -> None:
    ok = (risk >= 0) & (risk < ELOS)
    lab, _ = ndimage.label(ok, structure=np.ones((3, 3)))
    big = np.bincount(lab.ravel())[1:].max() / ok.size
    print(f"  {name}: {risk.shape[0]}x{risk.shape[1]} cells, flyable {100 * ok.mean():.1f}% "
          f"(largest connected {100 * big:.1f}%), forbidden (-1) {100 * (risk < 0).mean():.1f}%, "
          f"median R {np.median(risk[risk >= 0]):.2e} /h")


def loader(risk: np.ndarray, cell: float, name: str) -> grid_bench.RiskLoader:
    return lambda rng: (risk, cell, name)


# ------------------------------------------------------------------------------------------ Table 4.6
def to_rrt_frame(risk: np.ndarray) -> np.ndarray:
    """Contract grid (row 0 north, -1 / >= ELOS forbidden) -> risk_integral frame (row 0 south, inf)."""
    ok = (risk >= 0) & (risk < ELOS)
    return np.where(ok, risk, np.inf)[::-1].copy()


def free_point(ok: np.ndarray, cell: float, near_xy: tuple[float, float]) -> np.ndarray:
    """The centre of the cell of the largest connected region of ``ok`` nearest to ``near_xy``."""
    lab, _ = ndimage.label(ok, structure=np.ones((3, 3)))
    big = np.argmax(np.bincount(lab.ravel())[1:]) + 1
    i, j = np.nonzero(lab == big)
    c = np.c_[(j + 0.5) * cell, (i + 0.5) * cell]
    return c[np.argmin(np.hypot(c[:, 0] - near_xy[0], c[:, 1] - near_xy[1]))]


def grow_to(tree: RiskRRTX, nodes: int, chunk: int = 2000, max_samples: int = 400_000) -> int:
    """Sample until the tree holds ``nodes`` nodes (Table 4.6 counts tree nodes); return the samples used.
    On a fragmented real map most samples fall in forbidden cells and join the invalid set instead."""
    used = 0
    while tree.n_nodes < nodes and used < max_samples:
        tree.offline(chunk)
        used += chunk
    return used


def _dynamic_job(risk: np.ndarray, new: np.ndarray, cell: float, start: np.ndarray, goal: np.ndarray,
                 samples: int, seed: int) -> tuple[float, int, float, float, int, float]:
    geo = GridGeometry(0.0, 0.0, cell)
    t0 = time.perf_counter()
    d = DynamicRRTStar(risk, geo, goal, rrt_bench.SPEED, np.random.default_rng(seed),
                       DynamicRRTStarParams(regrow_samples=samples * 2 // 5))
    done = 0
    while done < samples:
        d.offline(min(2000, samples - done))
        done += 2000
    pd = d.plan_from(start)
    t_off = time.perf_counter() - t0
    n_off = d.n_nodes
    t0 = time.perf_counter()
    qd = d.online(start, new)
    return t_off, n_off, pd.cost_casualties, time.perf_counter() - t0, d.n_nodes, qd.cost_casualties


def bench_rrt(base: np.ndarray, scenarios: dict[int, np.ndarray], cell: float, nodes: int, seeds: int,
              ompl: bool) -> None:
    print(f"\n== Table 4.6 on the real map: RRT* (OMPL), dynamic RRT*, riskRRT^X; {nodes} tree nodes, "
          f"range 30 m, cost = integral of R dt [expected casualties] ==")
    risk = to_rrt_frame(base)
    rows, cols = risk.shape
    geo = GridGeometry(0.0, 0.0, cell)
    ok = np.isfinite(risk)  # start and goal flyable on every map of the comparison
    for m in scenarios.values():
        ok &= np.isfinite(to_rrt_frame(m))
    start = free_point(ok, cell, (0.3 * cols * cell, 0.3 * rows * cell))
    goal = free_point(ok, cell, (0.7 * cols * cell, 0.7 * rows * cell))
    print(f"  start {start.round(1).tolist()} m, goal {goal.round(1).tolist()} m (ENU from the SW corner), "
          f"{np.hypot(*(goal - start)):.0f} m apart")
    print(f"{'scn':>3} {'algorithm':<14} {'phase':<8} {'nodes':>7} {'time [s]':>10} {'cost':>12}")
    warm = RiskRRTX(risk, geo, goal, rrt_bench.SPEED, np.random.default_rng(0))
    warm.offline(200)
    warm.plan_from(start)
    warm.online(start, risk)
    warm_d = DynamicRRTStar(risk, geo, goal, rrt_bench.SPEED, np.random.default_rng(0))  # load numba caches
    warm_d.offline(200)
    warm_d.online(start, risk)
    summary = []
    for scn, new_c in scenarios.items():
        new = to_rrt_frame(new_c)
        for seed in range(seeds):
            t0 = time.perf_counter()
            x = RiskRRTX(risk, geo, goal, rrt_bench.SPEED, np.random.default_rng(seed))
            samples = grow_to(x, nodes)
            px = x.plan_from(start)
            t_off = time.perf_counter() - t0
            if scn == 2:  # the new no-fly zone lies across the best path on the changed map (riskA*)
                to_cell = lambda p: (rows - 1 - int(p[1] // cell), int(p[0] // cell))  # noqa: E731
                best = riskastar(PlanningProblem(new_c, cell, to_cell(start), to_cell(goal), elos_per_h=ELOS))
                mr, mc = (int(v) for v in best.grid_path[len(best.grid_path) // 2])
                i, j = rows - 1 - mr, mc
                new = new.copy()
                new[max(i - 8, 0):i + 8, max(j - 8, 0):j + 8] = np.inf
            if ompl:
                for phase, m in (("old map", risk), ("new map", new)):
                    r = ompl_rrtstar_subprocess(m, geo, start, goal, n_iterations=samples, timeout_s=600.0,
                                                seed=seed + 1)
                    if r is not None:
                        rrt_bench.row(scn, "RRT* (OMPL)", phase, r.n_vertices, r.solve_time_s,
                                      r.cost_risk_m / (rrt_bench.SPEED * 3600) if r.exact else float("inf"))
            dyn = _dynamic_job(risk, new, cell, start, goal, samples, seed)  # in-process again
            rrt_bench.row(scn, "dynamic RRT*", "offline", dyn[1], dyn[0], dyn[2])
            rrt_bench.row(scn, "dynamic RRT*", "online", dyn[4], dyn[3], dyn[5])
            rrt_bench.row(scn, "riskRRT^X", "offline", x.n_nodes, t_off, px.cost_casualties)
            t0 = time.perf_counter()
            qx = x.online(start, new)
            t_on = time.perf_counter() - t0
            rrt_bench.row(scn, "riskRRT^X", "online", x.n_nodes, t_on, qx.cost_casualties)
            fresh = RiskRRTX(new, geo, goal, rrt_bench.SPEED, np.random.default_rng(seed + 100))
            grow_to(fresh, nodes)
            pf = fresh.plan_from(start)
            rrt_bench.row(scn, "riskRRT^X", "fresh", fresh.n_nodes, float("nan"), pf.cost_casualties)
            summary.append((t_off, t_on, qx.cost_casualties, pf.cost_casualties, samples))
    if summary:
        A = np.array(summary)
        rel = A[:, 2] / A[:, 3] - 1
        print(f"  riskRRT^X ({A[:, 4].mean():.0f} samples for {nodes} nodes): "
              f"offline {A[:, 0].mean():.3f} s, "
              f"online {1e3 * A[:, 1].mean():.1f} ms (online/offline {A[:, 1].mean() / A[:, 0].mean():.3f}; "
              f"target < 100 ms); online cost vs a fresh tree on the new map {100 * rel.mean():+.2f}% mean "
              f"[{100 * rel.min():+.2f}%, {100 * rel.max():+.2f}%]")


def scenarios_for(base: np.ndarray, city: str, cell: float, hour_new: float) -> dict[int, np.ndarray]:
    """Real changes: (1) the population at ``hour_new``; (2) the same, plus a 80 m no-fly box that
    :func:`bench_rrt` puts across the offline path; (3) at ``hour_new`` with the no-fly zones lifted."""
    changed, _, _ = real_map(city, cell, hour=hour_new)
    lifted, _, _ = real_map(city, cell, hour=hour_new, no_zones=True)
    return {1: changed, 2: changed, 3: lifted}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seed", type=int, default=2019)
    ap.add_argument("--nodes", type=int, default=None, help="RRT nodes (default 10000, 4000 with --quick)")
    ap.add_argument("--no-ompl", action="store_true")
    ap.add_argument("--only", choices=("k", "algos", "borderland", "rrt"), default=None)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    t0 = time.perf_counter()
    print("== real risk maps (app.navigator.maps.formats demo layers -> app.riskmap.assess_risk) ==")
    hel = real_map("helsinki", 5.0, hour=10.0)
    mil = real_map("milan", 20.0)
    for risk, _, name in (hel, mil):
        describe(risk, name)
    print(f"  (maps built in {time.perf_counter() - t0:.1f} s)")
    loaders = [loader(*hel), loader(*mil)]
    if args.only in (None, "k"):
        grid_bench.bench_k_sweep(loaders, rng, args.quick)
    if args.only in (None, "algos"):
        grid_bench.bench_algorithms(loaders, rng, args.quick)
    if args.only in (None, "borderland"):
        grid_bench.bench_borderland(loaders, rng, args.quick)
    if args.only in (None, "rrt"):
        nodes = args.nodes or (4000 if args.quick else 10000)
        scen = scenarios_for(hel[0], "helsinki", hel[1], 18.0)
        for k, v in scen.items():
            describe(v, f"scenario {k}")
        bench_rrt(hel[0], scen, hel[1], nodes, 1, not args.no_ompl)
    print(f"\ntotal {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
