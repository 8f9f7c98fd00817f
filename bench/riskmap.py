"""Benchmark of the risk-map physics (app.riskmap.assess_risk): phases, sizes, FFT vs direct.

Run: ``.venv/bin/python bench/riskmap.py [--aircraft phantom4] [--samples 200000]``.

For 250x250, 500x500 and 1000x1000 cells of 10 m it times each phase (Monte Carlo + kernel,
correlations) of the four events and the total, then runs the plain per-cell summation reference
(``RiskParams(method="direct")``) on the same input and seed where it finishes in reasonable time
and prints the ratio side by side. Phase times come from the ``progress`` callback.
"""

from __future__ import annotations

import argparse
import itertools
import time
from collections import defaultdict

import numpy as np

from app.riskmap import EVENTS, MissionProfile, RiskLayers, RiskParams, assess_risk, get_aircraft


def synthetic_layers(n: int, cell_size_m: float, seed: int = 0) -> RiskLayers:
    """A city-like map: population 1000-20000 /km2 with blocks, buildings (S = 7.5, 10-40 m)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:n, 0:n] / n
    pop = 0.001 + 0.019 * np.exp(-((xx - 0.4) ** 2 + (yy - 0.5) ** 2) / 0.08)
    blocks = rng.random((max(1, n // 10), max(1, n // 10)))
    pop *= 0.5 + np.kron(blocks, np.ones((10, 10)))[:n, :n]
    buildings = rng.random((n, n)) < 0.3
    return RiskLayers(
        population_per_m2=pop,
        obstacle_height_m=np.where(buildings, rng.uniform(10.0, 40.0, (n, n)), 0.0),
        sheltering=np.where(buildings, 7.5, 2.5),
        no_fly=np.zeros((n, n)),
        coverage=np.full((n, n), 8.0),
        cell_size_m=cell_size_m,
    )


def timed_run(
    layers: RiskLayers, aircraft_id: str, params: RiskParams, seed: int
) -> tuple[float, dict[str, float]]:
    """Total seconds and seconds per phase kind (``monte carlo``, ``correlation``, ``merging``)."""
    marks: list[tuple[float, str]] = []
    t0 = time.perf_counter()
    assess_risk(
        layers,
        get_aircraft(aircraft_id),
        MissionProfile(),
        params,
        np.random.default_rng(seed),
        progress=lambda _f, phase: marks.append((time.perf_counter(), phase)),
    )
    total = time.perf_counter() - t0
    phases: dict[str, float] = defaultdict(float)
    for (t_a, phase), (t_b, _) in itertools.pairwise(marks):
        phases[phase.split(": ")[-1]] += t_b - t_a
    return total, dict(phases)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--aircraft", default="phantom4")
    ap.add_argument("--samples", type=int, default=200_000)
    ap.add_argument("--sizes", type=int, nargs="+", default=[250, 500, 1000])
    ap.add_argument(
        "--direct-all-size", type=int, default=100, help="size for the direct run of all 4 events"
    )
    ap.add_argument(
        "--direct-local-size", type=int, default=250, help="size for the direct run without fly-away"
    )
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    cell = 10.0
    print(f"aircraft {args.aircraft}, {args.samples} samples/event, cells {cell:g} m, best of {args.repeat}")
    print(f"{'cells':>11} {'events':>10} {'method':>7} {'MC+kernel s':>12} {'correl. s':>10} {'total s':>8}")

    def best(n: int, params: RiskParams, repeat: int) -> tuple[float, dict[str, float]]:
        layers = synthetic_layers(n, cell)
        runs = [timed_run(layers, args.aircraft, params, seed=1) for _ in range(repeat)]
        return min(runs, key=lambda r: r[0])

    def row(n: int, label: str, method: str, res: tuple[float, dict[str, float]]) -> None:
        total, ph = res
        print(
            f"{n:>5}x{n:<5} {label:>10} {method:>7} {ph.get('monte carlo', 0):>12.3f} "
            f"{ph.get('correlation', 0):>10.3f} {total:>8.3f}"
        )

    for n in args.sizes:
        res = best(n, RiskParams(n_samples=args.samples), args.repeat)
        row(n, "all 4", "fft", res)
    print()
    print("ratio against the plain per-cell summation (same input, same seed):")
    for n, events, label in (
        (args.direct_all_size, EVENTS, "all 4"),
        (args.direct_local_size, ("ballistic", "glide", "parachute"), "no flyaway"),
    ):
        fft = best(n, RiskParams(n_samples=args.samples, events=events), args.repeat)
        direct = best(n, RiskParams(n_samples=args.samples, events=events, method="direct"), 1)
        row(n, label, "fft", fft)
        row(n, label, "direct", direct)
        c_fft, c_dir = fft[1].get("correlation", 0.0), direct[1].get("correlation", 0.0)
        print(
            f"{'':>11} {label:>10}   ratio direct/fft: total {direct[0] / fft[0]:.1f}x, "
            f"correlations {c_dir / max(c_fft, 1e-9):.0f}x"
        )


if __name__ == "__main__":
    main()
