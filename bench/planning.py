"""Grid-planner benchmarks of Ch. 4: Tables 4.1 (k sweep), 4.3 (A*, RA*, riskA*, +/- post-optimisation),
4.4/4.5 (Borderland vs riskA* from scratch after map changes) and speed ratios on 1024 x 1024 cells.

Run from the repository root::

    .venv/bin/python bench/planning.py            # full run
    .venv/bin/python bench/planning.py --quick    # fewer pairs / trials
    .venv/bin/python bench/planning.py --risk-npy my_map.npy --cell-m 5   # a real risk map (R per hour)

Maps: Moving AI street maps (Berlin, Boston; ``data/movingai``) with a synthetic risk field on
their passable cells (buildings = no-fly). The loader is pluggable (:data:`RiskLoader`): a real risk map
from the risk-map engine can replace the synthetic field. Timings are wall-clock on a shared 2-core box;
the ratios (measured side by side on the same input) are what matters.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy import ndimage
from scipy.sparse.csgraph import dijkstra

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from app.navigation.baselines.grid import astar_length, rastar  # noqa: E402
from app.navigation.borderland import borderland_repair, initial_state  # noqa: E402
from app.navigation.contract import PlanningProblem, risk_cost_grid  # noqa: E402
from app.navigation.exceptions import NavigationError, NoPathFound  # noqa: E402
from app.navigation.grid import build_csgraph, grid_search, parse_movingai_map, reference_search  # noqa: E402
from app.navigation.riskastar import riskastar  # noqa: E402
from app.resources import default_datasets_dir  # noqa: E402

DATA = default_datasets_dir() / "movingai"
ELOS = 1e-6
CELL_M = 5.0

#: rng -> (risk_per_h grid, cell size m, name)
RiskLoader = Callable[[np.random.Generator], tuple[np.ndarray, float, str]]


def synthetic_risk(free: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Population-like risk: multi-scale smoothed noise in [0, 0.9 ELOS) on free cells, -1 elsewhere."""
    f = np.zeros(free.shape)
    for sigma, w in ((24.0, 0.6), (6.0, 0.3), (1.5, 0.1)):
        g = ndimage.gaussian_filter(rng.random(free.shape), sigma)
        f += w * (g - g.min()) / (g.max() - g.min())
    f = (f - f.min()) / (f.max() - f.min())
    return np.where(free, 0.9 * ELOS * f**2, -1.0)


def street_loader(name: str) -> RiskLoader:
    def load(rng: np.random.Generator) -> tuple[np.ndarray, float, str]:
        free = parse_movingai_map((DATA / "street" / f"{name}.map").read_text())
        return synthetic_risk(free, rng), CELL_M, name

    return load


def npy_loader(path: Path, cell_m: float) -> RiskLoader:
    def load(rng: np.random.Generator) -> tuple[np.ndarray, float, str]:
        return np.load(path), cell_m, path.stem

    return load


def synthetic_1024(rng: np.random.Generator) -> tuple[np.ndarray, float, str]:
    free = ~ndimage.binary_dilation(rng.random((1024, 1024)) < 0.0015, iterations=4)
    return synthetic_risk(free, rng), CELL_M, "synthetic1024"


def random_pairs(
    rc: np.ndarray, rng: np.random.Generator, n: int, min_cells: float
) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """Start/goal pairs in the largest connected free region, at least ``min_cells`` apart."""
    lab, _ = ndimage.label(rc < 1.0, structure=np.ones((3, 3)))
    big = np.argmax(np.bincount(lab.ravel())[1:]) + 1
    cand = np.argwhere(lab == big)
    out: list[tuple[tuple[int, int], tuple[int, int]]] = []
    while len(out) < n:
        a, b = cand[rng.choice(len(cand), 2, replace=False)]
        if np.hypot(*(a - b)) >= min_cells:
            out.append(((int(a[0]), int(a[1])), (int(b[0]), int(b[1]))))
    return out


def timed(fn: Callable[[], object]) -> tuple[float, object]:
    t0 = time.perf_counter()
    r = fn()
    return time.perf_counter() - t0, r


def pct(x: float, ref: float) -> str:
    return f"({100 * (x - ref) / ref:+.2f}%)"


# -----------------------------------------------------------------------------------------------------
def bench_speed(rng: np.random.Generator, quick: bool) -> None:
    print("\n== speed on 1024 x 1024 cells (riskA*, k = 0.75 and k = 0) ==")
    risk, cell, _ = synthetic_1024(rng)
    rc = risk_cost_grid(PlanningProblem(risk, cell, (0, 0), (0, 0)))
    pairs = random_pairs(rc, rng, 2 if quick else 4, 900)
    grid_search(rc, pairs[0][0], pairs[0][1], k=0.75)  # compile / warm the cache
    t_build, G = timed(lambda: build_csgraph(rc))
    rows = []
    for s, g in pairs:
        t_nb75, o75 = timed(lambda s=s, g=g: grid_search(rc, s, g, k=0.75))
        t_nb0, o0 = timed(lambda s=s, g=g: grid_search(rc, s, g, k=0.0))
        t_sp, d = timed(lambda s=s: dijkstra(G, indices=s[0] * rc.shape[1] + s[1]))
        ref_cost = d[g[0] * rc.shape[1] + g[1]]  # type: ignore[index]
        assert abs(o0.cost - ref_cost) <= 1e-9 * ref_cost  # type: ignore[attr-defined]
        rows.append((t_nb75, t_nb0, t_sp, o75.expanded))  # type: ignore[attr-defined]
    s, g = pairs[0]
    t_py, _ = timed(lambda: reference_search(rc, s, g, k=0.75))
    t_nb_first = rows[0][0]
    A = np.array(rows)
    print(f"  graph build for scipy (not timed below): {t_build:.3f} s")
    print(f"  {'pair':>4} {'riskA* k=.75 [s]':>17} {'riskA* k=0 [s]':>15} {'scipy dijkstra [s]':>19} "
          f"{'ratio k=.75/scipy':>18} {'ratio k=0/scipy':>16} {'expanded':>9}")
    for i, (a, b, c, e) in enumerate(rows):
        print(f"  {i:>4} {a:17.3f} {b:15.3f} {c:19.3f} {a / c:18.2f} {b / c:16.2f} {int(e):9d}")
    r75 = A[:, 0].sum() / A[:, 2].sum()
    print(f"  mean ratio riskA*(k=0.75) / scipy dijkstra = {r75:.2f}  (target <= 1.5)")
    print(f"  mean ratio riskA*(k=0)    / scipy dijkstra = {A[:, 1].sum() / A[:, 2].sum():.2f}")
    print(f"  pure-Python heapq reference, pair 0: {t_py:.2f} s;  speed-up of compiled riskA* = "
          f"{t_py / t_nb_first:.1f}x  (target >= 15x)")


# -----------------------------------------------------------------------------------------------------
def bench_k_sweep(loaders: list[RiskLoader], rng: np.random.Generator, quick: bool) -> None:
    print("\n== Table 4.1: riskA* for several k (no post-optimisation), mean over random pairs ==")
    ks = [0.0, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0]
    n = 30 if quick else 100
    for load in loaders:
        risk, cell, name = load(rng)
        base = PlanningProblem(risk, cell, (0, 0), (0, 0), elos_per_h=ELOS)
        rc = risk_cost_grid(base)
        pairs = random_pairs(rc, rng, n, 100)
        print(f"  {name} {risk.shape[0]}x{risk.shape[1]} cells ({n} pairs)")
        print(f"  {'k':>5} {'solve time [s]':>15} {'length [m]':>11} {'cost':>10} {'avg r_c':>8} "
              f"{'expanded':>9}")
        for k in ks:
            res = [riskastar(base.with_endpoints(s, g), k=k, post_optimisation=False) for s, g in pairs]
            print(f"  {k:5.2f} {np.mean([r.solve_time_s for r in res]):15.4f} "
                  f"{np.mean([r.length_m for r in res]):11.2f} {np.mean([r.cost for r in res]):10.3f} "
                  f"{np.mean([r.mean_risk_cost for r in res]):8.4f} {np.mean([r.nodes for r in res]):9.0f}")


# -----------------------------------------------------------------------------------------------------
def bench_algorithms(loaders: list[RiskLoader], rng: np.random.Generator, quick: bool) -> None:
    print("\n== Table 4.3: A*, RA*, riskA* with / without post-optimisation (PO), mean over random pairs ==")
    n = 40 if quick else 200
    algos: list[tuple[str, Callable[[PlanningProblem], object]]] = [
        ("A*", lambda p: astar_length(p, post_optimisation=False)),
        ("PO A*", lambda p: astar_length(p, post_optimisation=True)),
        ("RA*", lambda p: rastar(p, post_optimisation=False)),
        ("PO RA*", lambda p: rastar(p, post_optimisation=True)),
        ("riskA*", lambda p: riskastar(p, post_optimisation=False)),
        ("PO riskA*", lambda p: riskastar(p, post_optimisation=True)),
    ]
    for load in loaders:
        risk, cell, name = load(rng)
        base = PlanningProblem(risk, cell, (0, 0), (0, 0), elos_per_h=ELOS)
        pairs = random_pairs(risk_cost_grid(base), rng, n, 100)
        print(f"  {name} ({n} pairs); percentages against A*")
        print(f"  {'algorithm':>10} {'time [s]':>9} {'length [m]':>21} {'cost':>19} {'avg r_c':>17} "
              f"{'exp. casualties':>16}")
        ref: tuple[float, float, float] | None = None
        for label, fn in algos:
            rs = [fn(base.with_endpoints(s, g)) for s, g in pairs]
            t = np.mean([r.solve_time_s for r in rs])  # type: ignore[attr-defined]
            L = float(np.mean([r.length_m for r in rs]))  # type: ignore[attr-defined]
            c = float(np.mean([r.cost for r in rs]))  # type: ignore[attr-defined]
            a = float(np.mean([r.mean_risk_cost for r in rs]))  # type: ignore[attr-defined]
            e = float(np.mean([r.expected_casualties for r in rs]))  # type: ignore[attr-defined]
            if ref is None:
                ref = (L, c, a)
            print(f"  {label:>10} {t:9.4f} {L:9.2f} {pct(L, ref[0]):>11} {c:8.3f} {pct(c, ref[1]):>10} "
                  f"{a:7.4f} {pct(a, ref[2]):>9} {e:16.3e}")


# -----------------------------------------------------------------------------------------------------
def bench_borderland(loaders: list[RiskLoader], rng: np.random.Generator, quick: bool) -> None:
    print("\n== Tables 4.4/4.5: Borderland vs PO riskA* from scratch after a local map change ==")
    print("   (both from the vehicle position on the new risk map; both times include r_c normalisation)")
    trials = 8 if quick else 30
    for load in loaders:
        risk, cell, name = load(rng)
        base = PlanningProblem(risk, cell, (0, 0), (0, 0), elos_per_h=ELOS)
        rc = risk_cost_grid(base)
        pairs = random_pairs(rc, rng, 4 * trials, 0.6 * min(risk.shape))
        for kind in ("risk raised", "no-fly zone"):
            rows = []
            for s, g in pairs:
                if len(rows) >= trials:
                    break
                try:
                    st = initial_state(base.with_endpoints(s, g)).state
                except NavigationError:
                    continue
                n = len(st.cells)
                pos_i = n // 10
                centre = st.cells[int(rng.integers(n // 3, 2 * n // 3))]
                rr, cc = np.ogrid[: risk.shape[0], : risk.shape[1]]
                blob = (rr - centre[0]) ** 2 + (cc - centre[1]) ** 2 <= rng.uniform(5, 12) ** 2
                new = risk.copy()
                if kind == "risk raised":
                    new[blob & (risk >= 0)] = 0.95 * ELOS
                else:
                    new[blob] = -1.0
                pos = tuple(int(x) for x in st.cells[pos_i])
                if new[g] < 0 or new[pos] < 0:
                    continue
                try:
                    t_scr, scr = timed(lambda base=base, new=new, pos=pos, g=g: riskastar(
                        base.with_risk(new).with_endpoints(pos, g), post_optimisation=True))
                except NoPathFound:
                    continue
                t_bl, bl = timed(lambda st=st, new=new, pos_i=pos_i: borderland_repair(st, new, pos_i))
                rows.append((t_scr, t_bl, scr.cost, bl.result.cost, scr.length_m,  # type: ignore[attr-defined]
                             bl.result.length_m, bl.report.cases))  # type: ignore[attr-defined]
            if not rows:
                continue
            A = np.array([r[:6] for r in rows], dtype=float)
            speed = A[:, 0] / A[:, 1]
            cost_r = A[:, 3] / A[:, 2]
            cases: dict[str, int] = {}
            for r in rows:
                for c in r[6]:
                    cases[c] = cases.get(c, 0) + 1
            print(f"  {name} {risk.shape[0]}x{risk.shape[1]}, {kind}, {len(rows)} trials; cases {cases}")
            print(f"    PO riskA* from scratch: {A[:, 0].mean():.4f} s, cost {A[:, 2].mean():.3f}, "
                  f"length {A[:, 4].mean():.1f} m")
            dt = 100 * (A[:, 1].mean() / A[:, 0].mean() - 1)
            print(f"    Borderland           : {A[:, 1].mean():.4f} s ({dt:+.1f}%), "
                  f"cost {A[:, 3].mean():.3f} ({100 * (cost_r.mean() - 1):+.2f}% mean, "
                  f"{100 * (cost_r.max() - 1):+.2f}% worst), length {A[:, 5].mean():.1f} m")
            print(f"    speed-up: mean-time ratio {A[:, 0].mean() / A[:, 1].mean():.1f}x, median per-trial "
                  f"{np.median(speed):.1f}x  (target >= 10x, cost within 10%)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seed", type=int, default=2019)
    ap.add_argument("--risk-npy", type=Path, default=None, help="a risk_per_h grid (.npy) instead of streets")
    ap.add_argument("--cell-m", type=float, default=CELL_M)
    ap.add_argument("--only", choices=("speed", "k", "algos", "borderland"), default=None)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    loaders = ([npy_loader(args.risk_npy, args.cell_m)] if args.risk_npy
               else [street_loader("Berlin_0_512"), street_loader("Boston_0_512")])
    t0 = time.perf_counter()
    if args.only in (None, "speed"):
        bench_speed(rng, args.quick)
    if args.only in (None, "k"):
        bench_k_sweep(loaders, rng, args.quick)
    if args.only in (None, "algos"):
        bench_algorithms(loaders, rng, args.quick)
    if args.only in (None, "borderland"):
        bench_borderland([*loaders, synthetic_1024], rng, args.quick)
    print(f"\n(total {time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
