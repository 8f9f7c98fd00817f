"""On-board rates of the robot agent, side by side, in the real G4S office map with 30 social-force people.

Printed (Hz, and the ratio to the baseline on the same inputs):

1. one navigation cycle as the agent runs it (obstacle memory -> costmap -> PF-MPEPC, Table 9.1:
   300 candidates, 20 steps, 50 particles; and the §8.6 set-up, 40 steps) against the plain-loop
   reference implementation of the same controller on the same problem (the test oracle);
2. one simulator step (541-beam lidar, 30 people, localisation) — it must beat the 10 Hz it simulates;
3. one agent control cycle (20 Hz loop; navigation every 4th) and the RobotScan message (decimated, encoded).

Targets: navigation >= 5 Hz (f_c of Table 9.1; the thesis ran 10 Hz on §8.6), PF-MPEPC 300/40/50 >= 20 Hz.
The cloud planner loop with 30 people against replanning from scratch is ``bench/dynamic_planner.py``.

Run: ``.venv/bin/python bench/robot_rates.py [--reps 20] [--reference-reps 2]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from agents.common import AgentLinkConfig  # noqa: E402
from agents.ground_robot.agent import RobotAgent  # noqa: E402
from agents.ground_robot.control import LocalPlanProblem, PFMPEPCParams, local_goal_on_path, pfmpepc_plan  # noqa: E402
from agents.ground_robot.control.reference import reference_plan  # noqa: E402
from agents.ground_robot.follower import NavigationParams, PathNavigator, predict_people  # noqa: E402
from app.navigation.crowd.planner import DynamicPlanner, DynamicPlannerParams  # noqa: E402
from app.resources import default_datasets_dir  # noqa: E402
from protocol import LinkState, encode  # noqa: E402
from sim.robot import Pose2D  # noqa: E402
from sim.world_driver import WorldDriver, build_world  # noqa: E402

MAP = default_datasets_dir() / "maps" / "g4s_office" / "g4s_y2.yaml"


def rate(fn: Any, reps: int) -> float:
    fn()
    t = time.perf_counter()
    for _ in range(reps):
        fn()
    return reps / (time.perf_counter() - t)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--reference-reps", type=int, default=2)
    args = ap.parse_args(argv)
    start, goal = (-2.5, 6.8), (7.4, 7.3)
    world = build_world(MAP, Pose2D(*start, 0.0), "social:30", seed=0)
    drv = WorldDriver(world, autostart=False)
    for _ in range(30):  # let the people spread
        drv.step()
    path = DynamicPlanner(world.grid, goal, DynamicPlannerParams(replan_max_time_s=2.0),
                          np.random.default_rng(0)).step(np.zeros((0, 2)), None, (*start, 0.0), 0.0).path_xy_m
    s = drv.latest_scan()
    pose = (s.pose.x_m, s.pose.y_m, s.pose.theta_rad)
    ppl = drv.people_seen()
    rows: list[tuple[str, float, float | None, str]] = []

    # 1. the navigation cycle as the agent runs it, and the controller against its reference
    for label, pf in (("Table 9.1 (300 cand, 20 steps, 50 part)", PFMPEPCParams()),
                      ("Sec. 8.6 (300 cand, 40 steps, 50 part)", PFMPEPCParams.chapter8())):
        nav = PathNavigator(NavigationParams(pfmpepc=pf), np.random.default_rng(1))
        nav.set_path(path)
        nav.observe(s.scan.points_world(), pose[:2])
        hz_nav = rate(lambda nav=nav: nav.step(pose, (0.3, 0.0), ppl.xy_m, ppl.vel_mps), args.reps)
        pf_r = replace(pf, robot_radius_m=nav.params.robot_radius_m)
        goal_pose = local_goal_on_path(path, pose[:2], nav.params.lookahead_m)
        costmap = nav._costmap(pose, nav.obstacle_points(), nav.params.costmap)
        prob = LocalPlanProblem(pose, (0.3, 0.0), goal_pose, np.zeros((0, 2)),
                                people_xy_m=predict_people(ppl.xy_m, ppl.vel_mps, pf.horizon_steps, pf.dt_s),
                                costmap=costmap)
        hz_fast = rate(lambda p=prob, q=pf_r: pfmpepc_plan(p, q, np.random.default_rng(2)), args.reps)
        hz_ref = rate(lambda p=prob, q=pf_r: reference_plan(p, q, np.random.default_rng(2)),
                      args.reference_reps)
        a = pfmpepc_plan(prob, pf_r, np.random.default_rng(3))
        b = reference_plan(prob, pf_r, np.random.default_rng(3))
        same = np.allclose(a.equilibrium_point, b.equilibrium_point, atol=1e-6)
        note = f"ref {hz_ref:.2f} Hz, {'same choice' if same else 'DIFFERENT choice'}"
        rows.append((f"navigation cycle, {label}", hz_nav, None, f"{len(ppl.ids)} people seen"))
        rows.append((f"PF-MPEPC {label} vs reference", hz_fast, hz_fast / hz_ref, note))

    # 2. the simulator
    hz_world = rate(drv.step, args.reps * 3)
    rows.append(("simulator step (541 beams, 30 people)", hz_world, hz_world / 10.0,
                 "ratio to real time (10 Hz)"))

    # 3. the agent's control cycle and its scan message
    agent = RobotAgent("r1", drv, AgentLinkConfig(kind="robot", agent_id="r1"), sensors=drv,
                       navigator=PathNavigator(NavigationParams(), np.random.default_rng(4)))
    agent.link._state = LinkState.CONNECTED
    agent.navigator.set_path(path)  # type: ignore[union-attr]
    agent._following_path = True
    from agents.ground_robot.velocity_manager import VelocitySource

    agent._source = VelocitySource.LOCAL_PLANNER
    hz_ctl = rate(agent.control_step, args.reps * 4)
    rows.append(("agent control cycle (nav every 4th)", hz_ctl, hz_ctl / 20.0, "ratio to the 20 Hz loop"))
    hz_scan = rate(lambda: encode(agent.scan_message()), args.reps * 4)  # type: ignore[arg-type]
    n_bytes = len(encode(agent.scan_message()))  # type: ignore[arg-type]
    rows.append(("RobotScan build + encode", hz_scan, hz_scan / 5.0, f"ratio to 5 Hz, {n_bytes} bytes"))

    print("| what | rate (Hz) | ratio | note |\n|---|---|---|---|")
    for what, hz, ratio, note in rows:
        print(f"| {what} | {hz:.1f} | {'-' if ratio is None else f'{ratio:.1f}x'} | {note} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
