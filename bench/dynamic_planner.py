"""Dynamic planner loop (Alg. 9-11) vs replanning from scratch every loop, 30 people, side by side.

Both planners see the same closed-loop world (social-force crowd of 30, a 5.5 m lidar, a robot that
follows the path handed out at 0.5 m/s, one loop = 0.1 s of world time) on the real office and museum
maps. Printed per map and planner: loop rate (mean, and over the slowest 5 % of loops), share of loops
with a complete valid path, path length to go, min clearance, path change between loops (mean distance
of the new path's first 3 m from the old one: indecision), and keep/repair/replan counts. By default a
from-scratch solve is capped at one loop period while the robot has a path to follow
(``hold_rate_while_following``); the "no hold" row lets it grow up to ``replan_max_time_s`` (0.5 s) instead.

Run: ``.venv/bin/python bench/dynamic_planner.py [--loops 200]``. Thesis: >= 2 Hz needed, 4 Hz reached.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "app" / "navigation" / "crowd"))

from crowd_world import CrowdWorld, free_points  # noqa: E402

from app.navigation.crowd.baseline import ReplanEveryLoop  # noqa: E402
from app.navigation.crowd.planner import DynamicPlanner, DynamicPlannerParams  # noqa: E402
from app.navigation.crowd.postprocess import interpolate  # noqa: E402
from app.resources import default_datasets_dir  # noqa: E402
from sim.robot.maps import load_map  # noqa: E402

DATA = default_datasets_dir() / "maps"


def _change(old: np.ndarray, new: np.ndarray) -> float:
    if len(old) < 2 or len(new) < 2:
        return float("nan")
    a = interpolate(new, 0.1)[:30]
    d = np.min(np.hypot(*(a[:, None] - old[None]).transpose(2, 0, 1)), axis=1)
    return float(d.mean())


def run(grid, start, goal, cls, params: DynamicPlannerParams, loops: int, seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    world = CrowdWorld(grid, start.copy(), 30, rng, tuple(start))
    pl = cls(grid, goal, params, np.random.default_rng(seed + 1))
    times, ok, changes, clear = [], 0, [], []
    prev = np.zeros((0, 2))
    n = 0
    for k in range(loops):
        sp, people = world.scan_points(), world.people()
        t = time.perf_counter()
        out = pl.step(sp, people, (*world.robot_xy, 0.0), 0.1 * k)
        times.append(time.perf_counter() - t)
        if out.action.value == "goal_reached":
            break
        n += 1
        if out.result.ok:
            ok += 1
            clear.append(out.result.min_clearance_m)
            changes.append(_change(prev, out.path_xy_m))
            prev = out.path_xy_m
        world.advance(out.path_or_partial_xy_m, 0.1)
    t_arr = np.array(times)
    slow = np.sort(t_arr)[-max(1, len(t_arr) // 20):]
    return {"hz": 1.0 / t_arr.mean(), "hz_p95": 1.0 / slow.mean(), "ok": ok / max(n, 1),
            "min_clear": float(np.nanmin(clear)) if clear else float("nan"),
            "change": float(np.nanmean(changes)) if changes else float("nan"),
            "to_go": float(np.hypot(*(world.robot_xy - goal))), "loops": n, **pl.counts}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--loops", type=int, default=200)
    ap.add_argument("--seeds", type=int, default=2)
    args = ap.parse_args()
    maps = {"office": DATA / "g4s_office/g4s_y2.yaml",
            "museum": DATA / "collection_museum/collection1-cropped.yaml"}
    print(f"{'map':7s} {'planner':24s} {'Hz':>6s} {'Hz(slow5%)':>10s} {'ok':>5s} {'minclr':>6s} "
          f"{'change_m':>8s} {'to_go_m':>7s}  keep/repair/replan/failed")
    for name, path in maps.items():
        grid = load_map(path)
        rng = np.random.default_rng(7)
        pts = free_points(grid, 0.8, 200, rng)
        d = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
        d[d > 20.0] = 0.0
        a, b = np.unravel_index(np.argmax(d), d.shape)
        rows = {}
        default = DynamicPlannerParams(loop_rate_hz=10.0)
        unheld = DynamicPlannerParams(loop_rate_hz=10.0, hold_rate_while_following=False)
        for label, cls, prm in (("DynamicPlanner", DynamicPlanner, default),
                                ("DynamicPlanner, no hold", DynamicPlanner, unheld),
                                ("ReplanEveryLoop", ReplanEveryLoop, default)):
            res = [run(grid, pts[a], pts[b], cls, prm, args.loops, 100 + s) for s in range(args.seeds)]
            m = {k: float(np.nanmean([r[k] for r in res])) for k in res[0]}
            rows[label] = m
            print(f"{name:7s} {label:24s} {m['hz']:6.1f} {m['hz_p95']:10.1f} {m['ok']:5.2f} "
                  f"{m['min_clear']:6.2f} {m['change']:8.3f} {m['to_go']:7.1f}  "
                  f"{m['keep']:.0f}/{m['repair']:.0f}/{m['replan']:.0f}/{m['failed']:.0f}")
        for label in ("DynamicPlanner", "DynamicPlanner, no hold"):
            r = rows[label]["hz"] / rows["ReplanEveryLoop"]["hz"]
            print(f"{name:7s} rate ratio {label} / replan-every-loop = {r:.1f}x")


if __name__ == "__main__":
    main()
