"""Bench: one PF-MPEPC cycle (300 candidates, 40 steps, 50 particles), vectorised vs plain reference.

Run: ``.venv/bin/python bench/pfmpepc.py [--reference-reps N] [--reps N] [--react]``.
``--react``: the two people walk (constant-velocity prediction over the horizon, one head-on at
1.2 m/s) and the cycle predicts them reacting to every candidate's robot path and keeps right
(``PFMPEPCParams.people_react``, ``keep_right``; issue 11). Prints the rate (Hz)
of the compiled (numba) and numpy paths and of the plain-loop reference in the same process, on
the same inputs and rng stream, their ratios, and checks that they chose the same equilibrium
point with the same cost. Target: >= 20 Hz for the vectorised cycle (the thesis ran 10 Hz).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from agents.ground_robot.control import LocalPlanProblem, PFMPEPCParams, pfmpepc_plan
from agents.ground_robot.control.params import KeepRight, PeopleReaction
from agents.ground_robot.control.reference import reference_plan


def scenario(walking: bool = False, steps: int = 40, dt_s: float = 0.1) -> LocalPlanProblem:
    """Robot at the origin at 0.3 m/s, local goal 1.8 m ahead, a box and a wall in the scan, two people
    (standing, or ``walking``: predicted at constant velocity over ``steps`` of ``dt_s``)."""
    box_y = np.linspace(-0.3, 0.3, 25)
    box = np.column_stack([np.full_like(box_y, 1.2), box_y])
    wall_x = np.linspace(-1.0, 3.0, 161)
    wall = np.column_stack([wall_x, np.full_like(wall_x, -1.1)])
    people = np.array([[1.5, 0.9], [2.5, -0.4]])
    if walking:
        vel = np.array([[0.0, -0.5], [-1.2, 0.0]])
        people = people[:, None, :] + vel[:, None, :] * (np.arange(steps + 1) * dt_s)[None, :, None]
    return LocalPlanProblem((0.0, 0.0, 0.05), (0.3, 0.0), (1.8, 0.1, 0.0),
                            obstacle_points_xy_m=np.vstack([box, wall]), people_xy_m=people)


def rate(fn, reps: int) -> tuple[float, object]:
    out = fn()
    t = time.perf_counter()
    for _ in range(reps):
        out = fn()
    return reps / (time.perf_counter() - t), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--reps", type=int, default=30)
    ap.add_argument("--reference-reps", type=int, default=1)
    ap.add_argument("--react", action="store_true", help="walking people who react; keep right")
    args = ap.parse_args()
    params = PFMPEPCParams.chapter8(n_candidates=300, n_particles=50)
    if args.react:
        params = replace(params, people_react=PeopleReaction(), keep_right=KeepRight())
    assert params.horizon_steps == 40
    prob = scenario(args.react, params.horizon_steps, params.dt_s)
    seed = 2024

    def vec():
        return pfmpepc_plan(prob, params, np.random.default_rng(seed))

    def vec_numpy():
        return pfmpepc_plan(prob, params, np.random.default_rng(seed), backend="numpy")

    def ref():
        return reference_plan(prob, params, np.random.default_rng(seed))

    hz_vec, r_vec = rate(vec, args.reps)
    hz_np, r_np = rate(vec_numpy, max(3, args.reps // 5))
    hz_ref, r_ref = rate(ref, args.reference_reps)
    print(f"PF-MPEPC cycle: {params.n_candidates} candidates x {params.horizon_steps} steps x "
          f"{params.n_particles} particles"
          + (" (people walking and reacting, keep right)" if args.react else ""))
    print(f"{'implementation':<28}{'rate (Hz)':>12}{'ms/cycle':>12}{'x reference':>14}")
    for name, hz in (("vectorised (numba kernel)", hz_vec), ("vectorised (numpy arrays)", hz_np),
                     ("plain reference (loops)", hz_ref)):
        print(f"{name:<28}{hz:>12.2f}{1000.0 / hz:>12.1f}{hz / hz_ref:>14.1f}")
    same = (abs(r_vec.cost - r_ref.cost) <= 1e-9 * abs(r_ref.cost)
            and np.allclose(r_vec.equilibrium_point, r_ref.equilibrium_point, atol=1e-12)
            and abs(r_np.cost - r_ref.cost) <= 1e-9 * abs(r_ref.cost))
    print(f"same choice as the reference: {same}  (J = {r_vec.cost:.6f}, "
          f"EP = {tuple(round(x, 4) for x in r_vec.equilibrium_point)}, "
          f"command = ({r_vec.command[0]:.3f} m/s, {r_vec.command[1]:.3f} rad/s))")
    print(f"target >= 20 Hz: {'met' if hz_vec >= 20.0 else 'NOT met'}")


if __name__ == "__main__":
    main()
