"""The crowd benchmark (SPEC §5; issue 5): our navigation against baselines among simulated and real crowds.

Scenarios
    ``circle_invisible_{5,10,20}``  CrowdNav circle crossing (radius 4 m, robot (0,-4) -> (0,4)), people
                                    who do not see the robot (CrowdNav's "invisible" setting);
    ``circle_social_{5,10,20}``     the same, people who react to the robot (social force);
    ``corridor_social_{1,3}``       a 14 m corridor 1.8 m wide (a robot and a person fit side by side with
                                    0.7 m to spare), people who react walking head-on at the robot from
                                    the far end (lateral offset, speed and spacing per seed): the meeting
                                    that the cloud planner alone cannot resolve (no path past a person);
    ``replay_{zara01,zara02,hotel,students003}``  real ETH/UCY trajectories (data frame = map frame, an
                                    open map over the scene), the robot crossing the main flow through the
                                    scene centre, each seed a different time window.
Planners
    ``ours``      the dynamic planner of Ch. 7 (keep / repair / replan) + PF-MPEPC (Ch. 8, Table 9.1);
    ``scratch``   Informed-RRT* replanned from scratch every loop + PF-MPEPC;
    ``vfh``       VFH+ alone on the straight line to the goal (a reactive baseline);
    ``straight``  straight-line pure pursuit (the waypoint follower) with the safety stop.
All share the on-board velocity manager (safety stop 0.1 m ahead) and the recovery sequence; ours and
scratch also the navigator's turn on the spot towards a local goal behind
(``NavigationParams.rotate_in_place_rad``; ``--no-rotate`` is the ablation).

Metrics (CrowdNav / HuNavSim): success, collision and timeout rates; time to goal and path length ratio
(successful episodes); minimum distance to people (surface to surface); danger frequency (share of time
closer than 0.2 m); time stopped; the longest stop of an episode (mean over episodes; any stop, path or not,
from the driven poses: slower than 0.02 m/s and 0.05 rad/s); freezing (share of episodes with a stop > 2 s
while the planner's latest path reaches the goal);
jerk (mean |d^3 x / dt^3| of the forward speed). An episode ends at the first collision (CrowdNav).

Usage: ``python bench/crowd.py [--seeds 3] [--scenarios a,b] [--planners ours,vfh] [--react] [--keep-right]
[--passing] [--pass-walking 1.0] [--inflation M]``
(``--react``: PF-MPEPC predicts that people react to each candidate's robot path,
``PFMPEPCParams.people_react``; ``--keep-right``: it passes a person walking head-on on the right,
``PFMPEPCParams.keep_right``; ``--passing``: the navigator's passing manoeuvre, a lane on the right of a
narrow free space driven without stopping while someone walks head-on, ``NavigationParams.passing``;
``--pass-walking M``: a partial path whose end is within M of a walking person is not stopped at, the last
complete path is followed, ``NavigationParams.pass_walking_m``; ``--inflation``: the PF-MPEPC scan costmap's
inflation radius; all off by default, issue 11; the corridor figures of the README use
``--passing --pass-walking 1.0``).
The default (3 seeds, everything) takes about 12 minutes on one core of the shared 2-core machine.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from agents.ground_robot.control.params import KeepRight, PeopleReaction  # noqa: E402
from agents.ground_robot.control.passing import Passing  # noqa: E402
from agents.ground_robot.follower import LocalPlannerKind, NavigationParams, PathNavigator  # noqa: E402
from app.navigation.crowd.baseline import ReplanEveryLoop  # noqa: E402
from app.navigation.crowd.planner import DynamicPlanner, DynamicPlannerParams  # noqa: E402
from app.resources import default_datasets_dir  # noqa: E402
from cloudnav.closed_loop import EpisodeConfig, EpisodeResult, StraightLine, run_episode  # noqa: E402
from sim.robot import (  # noqa: E402
    DiffDriveBase,
    Lidar,
    LidarConfig,
    OccupancyGrid,
    PedestrianReplay,
    Pose2D,
    RigidTransform2D,
    RobotWorld,
    SocialForceCrowd,
    circle_crossing,
    grid_from_rectangles,
    load_pedestrians,
)
from sim.world_driver import REPLAY_SCENES  # noqa: E402

DATA = default_datasets_dir() / "pedestrians"
R_ROBOT = 0.25
PLAN_EVERY = 4  # world steps (0.1 s) per global-planner loop: 2.5 Hz
CIRCLE_TIME_S = 45.0  # CrowdNav's 25 s is for a 1 m/s robot; at 0.4 m/s the 8 m take 20 s: allow 2.25x
CORRIDOR_W_M, CORRIDOR_L_M = 1.8, 14.0
PLANNERS = ("ours", "scratch", "vfh", "straight")
SCENARIOS = (
    "circle_invisible_5", "circle_invisible_10", "circle_invisible_20",
    "circle_social_5", "circle_social_10", "circle_social_20",
    "corridor_social_1", "corridor_social_3",
    "replay_zara01", "replay_zara02", "replay_hotel", "replay_students003",
)
#: the scenarios whose data is here (the ETH ``hotel`` replay needs a copy of your own: not carried)
AVAILABLE = tuple(s for s in SCENARIOS if not s.startswith("replay_")
                  or (DATA / REPLAY_SCENES[s.removeprefix("replay_")]).is_file())


@dataclass
class Scene:
    grid: OccupancyGrid
    start: np.ndarray
    goal: np.ndarray
    people: Any
    max_time_s: float


def _room(cx: float, cy: float, half_m: float) -> tuple[OccupancyGrid, np.ndarray]:
    """An open square room of side 2 half_m centred on (cx, cy), walls 0.1 m; returns grid and its offset."""
    size = 2.0 * half_m
    grid = grid_from_rectangles(size, size, 0.05, [], wall_thickness_m=0.1)
    return grid, np.array([cx - half_m, cy - half_m])


_TRACKS: dict[str, Any] = {}


def scene(name: str, seed: int) -> Scene:
    """Build the scenario ``name`` for ``seed``."""
    rng = np.random.default_rng(seed)
    if name.startswith("circle_"):
        _, kind, n = name.split("_")
        half = 7.0
        grid, off = _room(0.0, 0.0, half)
        robot = np.array([[0.0, -4.0], [0.0, 4.0]])
        for _ in range(1000):  # CrowdNav also keeps the people's starts and goals off the robot's
            starts, goals = circle_crossing(int(n), 4.0, rng)
            pts = np.concatenate([starts, goals])
            if np.hypot(*(pts[:, None] - robot[None]).transpose(2, 0, 1)).min() > 2 * 0.25 + 0.2:
                break
        # the room's grid frame starts at (0, 0): shift everything by +half
        shift = np.array([half, half])
        people = SocialForceCrowd(starts + shift, goals + shift, grid=grid, rng=rng,
                                  sees_robot=kind == "social")
        return Scene(grid, np.array([0.0, -4.0]) + shift, np.array([0.0, 4.0]) + shift, people, CIRCLE_TIME_S)
    if name.startswith("corridor_"):
        n = int(name.split("_")[-1])
        height = CORRIDOR_W_M + 4.0
        y0, y1 = 2.0, 2.0 + CORRIDOR_W_M
        grid = grid_from_rectangles(CORRIDOR_L_M, height, 0.05,
                                    [(0.0, 0.0, CORRIDOR_L_M, y0), (0.0, y1, CORRIDOR_L_M, height)],
                                    wall_thickness_m=0.1)
        mid = 0.5 * (y0 + y1)
        xs = CORRIDOR_L_M - 1.5 - np.cumsum(np.r_[0.0, rng.uniform(1.5, 3.0, n - 1)])
        ys = mid + rng.uniform(-0.3, 0.3, n)
        people = SocialForceCrowd(np.stack([xs, ys], 1), np.stack([np.full(n, 0.6), ys], 1), grid=grid,
                                  rng=rng, v0_mps=rng.uniform(1.0, 1.4, n))
        return Scene(grid, np.array([1.0, mid]), np.array([CORRIDOR_L_M - 1.0, mid]), people, 60.0)
    scene_name = name.removeprefix("replay_")
    tracks = _TRACKS.get(scene_name)
    if tracks is None:
        tracks = _TRACKS[scene_name] = load_pedestrians(DATA / REPLAY_SCENES[scene_name])
    xy = tracks.xy_m
    lo, hi = np.percentile(xy, 5, axis=0), np.percentile(xy, 95, axis=0)
    centre = 0.5 * (lo + hi)
    half = float(max(hi - lo)) / 2.0 + 3.0
    grid, off = _room(float(centre[0]), float(centre[1]), half)
    # main flow: principal axis of the per-person displacement directions
    disp = []
    for pid in np.unique(tracks.ped_id):
        p = xy[tracks.ped_id == pid]
        if len(p) > 1:
            d = p[-1] - p[0]
            if np.hypot(*d) > 1.0:
                disp.append(d / np.hypot(*d))
    dv = np.array(disp)
    _, v = np.linalg.eigh(dv.T @ dv)
    flow = v[:, -1]
    across = np.array([-flow[1], flow[0]])
    length = min(8.0, float(np.abs((hi - lo) @ np.abs(across))) + 2.0)
    start, goal = centre - 0.5 * length * across, centre + 0.5 * length * across
    tf = RigidTransform2D(0.0, -float(off[0]), -float(off[1]))  # data frame -> room grid frame
    t0, t1 = float(tracks.frame.min()) * tracks.frame_dt_s, float(tracks.frame.max()) * tracks.frame_dt_s
    offset = float(rng.uniform(t0, max(t0, t1 - 60.0)))
    people = PedestrianReplay(tracks, tf, time_offset_s=offset)
    return Scene(grid, tf.apply(start[None])[0], tf.apply(goal[None])[0], people, 40.0)


NAV = NavigationParams()


def run(name: str, planner_name: str, seed: int) -> EpisodeResult:
    """One episode."""
    sc = scene(name, seed)
    th = math.atan2(*(sc.goal - sc.start)[::-1])
    world = RobotWorld(sc.grid, DiffDriveBase(Pose2D(sc.start[0], sc.start[1], th)),
                       Lidar(LidarConfig(n_beams=541, range_max_m=5.5)), np.random.default_rng(seed + 1000),
                       people=sc.people, robot_radius_m=R_ROBOT)
    rng = np.random.default_rng(seed + 2000)
    dp = DynamicPlannerParams(robot_radius_m=0.3, loop_rate_hz=10.0 / PLAN_EVERY)
    planner: Any
    if planner_name == "ours":
        planner, kind = DynamicPlanner(sc.grid, sc.goal, dp, rng), LocalPlannerKind.PFMPEPC
    elif planner_name == "scratch":
        planner, kind = ReplanEveryLoop(sc.grid, sc.goal, dp, rng), LocalPlannerKind.PFMPEPC
    elif planner_name == "vfh":
        planner, kind = StraightLine(sc.goal), LocalPlannerKind.VFH
    elif planner_name == "straight":
        planner, kind = StraightLine(sc.goal), LocalPlannerKind.FOLLOWER
    else:
        raise ValueError(planner_name)
    nav_prm = replace(NAV, planner=kind, robot_radius_m=R_ROBOT)
    if planner_name in ("vfh", "straight"):  # the literature baselines as they are: no on-board additions
        nav_prm = replace(nav_prm, rotate_in_place_rad=None)
    nav = PathNavigator(nav_prm, rng)
    cfg = EpisodeConfig(goal_xy_m=(float(sc.goal[0]), float(sc.goal[1])), max_time_s=sc.max_time_s,
                        plan_every=PLAN_EVERY, stop_on_collision=True, people_from_scan_range_m=5.5)
    return run_episode(world, planner, nav, cfg)


def longest_stop_s(poses: np.ndarray, dt_s: float = 0.1, below_mps: float = 0.02,
                   below_radps: float = 0.05) -> float:
    """Longest run of world steps (s) in which the robot moved slower than ``below_mps`` and turned slower
    than ``below_radps``, from the driven poses ``(N, 3)`` (x_m, y_m, theta_rad) one world step apart.

    >>> longest_stop_s(np.array([[0, 0, 0], [0.1, 0, 0], [0.1, 0, 0], [0.1, 0, 0], [0.2, 0, 0]], float))
    0.2
    >>> longest_stop_s(np.zeros((1, 3)))   # no step
    0.0
    """
    p = np.asarray(poses, dtype=float)
    if len(p) < 2:
        return 0.0
    v = np.hypot(*np.diff(p[:, :2], axis=0).T) / dt_s
    w = np.abs(np.angle(np.exp(1j * np.diff(p[:, 2])))) / dt_s
    best = run = 0
    for still in (v < below_mps) & (w < below_radps):
        run = run + 1 if still else 0
        best = max(best, run)
    return round(best * dt_s, 9)


def summarise(results: list[EpisodeResult]) -> dict[str, float]:
    """Rates and means over episodes."""
    n = len(results)
    ok = [r for r in results if r.outcome == "success"]

    def mean(xs: list[float]) -> float:
        return float(np.mean(xs)) if xs else math.nan

    return {
        "success": sum(r.outcome == "success" for r in results) / n,
        "collision": sum(r.outcome == "collision" for r in results) / n,
        "timeout": sum(r.outcome == "timeout" for r in results) / n,
        "time_s": mean([r.time_s for r in ok]),
        "length_ratio": mean([r.path_length_ratio for r in ok]),
        "min_dist_m": mean([r.min_person_distance_m for r in results
                            if math.isfinite(r.min_person_distance_m)]),
        "danger": mean([r.danger_fraction for r in results]),
        "stopped_s": mean([r.time_stopped_s for r in results]),
        "longest_stop_s": mean([longest_stop_s(r.poses) for r in results]),
        "freezing": sum(r.longest_stop_with_path_s > 2.0 for r in results) / n,
        "jerk": mean([r.mean_jerk_mps3 for r in results]),
    }


COLS = ("success", "collision", "timeout", "time_s", "length_ratio", "min_dist_m", "danger", "stopped_s",
        "longest_stop_s", "freezing", "jerk")


def table(name: str, rows: dict[str, dict[str, float]], n_seeds: int) -> str:
    """One Markdown table per scenario."""
    out = [f"### {name} ({n_seeds} seeds)", "", "| planner | " + " | ".join(COLS) + " |",
           "|---" * (len(COLS) + 1) + "|"]
    for p, m in rows.items():
        out.append(f"| {p} | " + " | ".join("-" if math.isnan(m[c]) else f"{m[c]:.2f}" for c in COLS) + " |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    global NAV
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--scenarios", default=",".join(AVAILABLE))
    ap.add_argument("--planners", default=",".join(PLANNERS))
    ap.add_argument("--lookahead", type=float, default=NAV.lookahead_m, help="local goal distance (m)")
    ap.add_argument("--lambda-obstacle", type=float, default=NAV.pfmpepc.lambda_obstacle)
    ap.add_argument("--no-evade", action="store_true",
                    help="PF-MPEPC brakes whenever every candidate is likely to collide (evade_min_s None)")
    ap.add_argument("--no-rotate", action="store_true",
                    help="never turn on the spot towards a local goal behind (rotate_in_place_rad None)")
    ap.add_argument("--react", action="store_true",
                    help="PF-MPEPC predicts people reacting to each candidate's robot path (people_react)")
    ap.add_argument("--keep-right", action="store_true",
                    help="PF-MPEPC passes a person walking head-on on the right (keep_right)")
    ap.add_argument("--pass-walking", type=float, default=NAV.pass_walking_m, metavar="M",
                    help="follow the last complete path past a walking person within M of a partial path's "
                         "end (NavigationParams.pass_walking_m); <= 0: stop at the end of every partial path")
    ap.add_argument("--inflation", type=float, default=None, metavar="M",
                    help="inflation radius (m) of the PF-MPEPC scan costmap (NavigationParams.costmap)")
    ap.add_argument("--passing", action="store_true",
                    help="pass a person walking head-on in a narrow space on the right, without stopping "
                         "(NavigationParams.passing)")
    args = ap.parse_args(argv)
    if args.passing:
        NAV = replace(NAV, passing=Passing())
    if args.inflation is not None and NAV.costmap is not None:
        NAV = replace(NAV, costmap=replace(NAV.costmap, inflation_radius_m=args.inflation))
    NAV = replace(NAV, lookahead_m=args.lookahead,
                  pass_walking_m=args.pass_walking if args.pass_walking and args.pass_walking > 0 else None,
                  rotate_in_place_rad=None if args.no_rotate else NAV.rotate_in_place_rad,
                  pfmpepc=replace(NAV.pfmpepc, lambda_obstacle=args.lambda_obstacle,
                                  evade_min_s=None if args.no_evade else NAV.pfmpepc.evade_min_s,
                                  people_react=PeopleReaction() if args.react else NAV.pfmpepc.people_react,
                                  keep_right=KeepRight() if args.keep_right else NAV.pfmpepc.keep_right))
    scenarios = [s for s in args.scenarios.split(",") if s]
    planners = [p for p in args.planners.split(",") if p]
    t_all = time.perf_counter()
    run(scenarios[0], "ours", 0) if "ours" in planners or "scratch" in planners else None  # numba warm-up
    for name in scenarios:
        rows: dict[str, dict[str, float]] = {}
        for p in planners:
            t0 = time.perf_counter()
            res = [run(name, p, s) for s in range(args.first_seed, args.first_seed + args.seeds)]
            rows[p] = summarise(res)
            print(f"# {name} {p}: {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
        print(table(name, rows, args.seeds), "\n", flush=True)
    print(f"# total {time.perf_counter() - t_all:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
