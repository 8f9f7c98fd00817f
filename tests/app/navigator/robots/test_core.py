"""NavigatorCore with G's real dynamic planner: paths valid against an independent geometry (shapely), the
change rule, the statuses and the events; scan end points against a per-beam loop."""

from __future__ import annotations

import math

import numpy as np
from shapely.geometry import LineString, Point

from app.navigation.crowd.occupancy import SearchSpace
from app.navigator.robots.core import NavigatorCore, NavigatorParams, paths_equivalent, scan_points_xy_m
from app.navigator.robots.maps import MapOrigin, RobotMap, load_map
from protocol import NavGoal, Pose, RobotScan, TrackedPerson

R_ROBOT, R_PERSON = 0.3, 0.25


def room() -> RobotMap:
    """12 m x 6 m room with walls, 0.1 m cells, origin (-1, -1)."""
    occ = np.zeros((60, 120), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return RobotMap("room", occ, ~occ, 0.1, MapOrigin(-1.0, -1.0, 0.0))


def scan(pose, people=(), ranges=(), map_id="room", rid="r1", t=0.0):
    return RobotScan(robot_id=rid, t_unix_s=t, map_id=map_id,
                     pose=Pose(x_m=pose[0], y_m=pose[1], theta_rad=pose[2]), angle_min_rad=-math.pi,
                     angle_increment_rad=2 * math.pi / max(len(ranges), 1), range_max_m=8.0,
                     ranges_m=list(ranges), people=[TrackedPerson(x_m=x, y_m=y) for x, y in people])


def goal(x, y, planner="dynamic", rid="r1"):
    return NavGoal(robot_id=rid, action="goal", goal=Pose(x_m=x, y_m=y, theta_rad=0.0), planner=planner,
                   issued_unix_s=0.0)


def make_core(seed=0, **kw):
    m = room()
    rng = np.random.default_rng(seed)
    return NavigatorCore(lambda mid: m if mid == "room" else None, NavigatorParams(**kw), rng)


def clear_of(path_xy, people, walls_map: RobotMap, margin=1e-6) -> bool:
    """Independent check: the polyline keeps R_ROBOT + R_PERSON from every person (shapely distance) and its
    points stay in free cells farther than R_ROBOT from occupied cell centres."""
    line = LineString(path_xy) if len(path_xy) > 1 else Point(path_xy[0])
    if any(line.distance(Point(p)) < R_ROBOT + R_PERSON - margin for p in people):
        return False
    ii, jj = np.nonzero(walls_map.occupied)
    centres = np.stack([walls_map.origin.x_m + (jj + 0.5) * walls_map.resolution_m,
                        walls_map.origin.y_m + (ii + 0.5) * walls_map.resolution_m], 1)
    p = np.asarray(path_xy)
    d = np.min(np.hypot(p[:, None, 0] - centres[None, :, 0], p[:, None, 1] - centres[None, :, 1]), axis=1)
    return bool((d > R_ROBOT).all())


def test_scan_end_points_match_a_per_beam_loop():
    rng = np.random.default_rng(3)
    ranges = [None if rng.random() < 0.2 else float(rng.uniform(0.1, 9.0)) for _ in range(90)]
    s = scan((1.0, -2.0, 0.7), ranges=ranges)
    want = []
    for i, r in enumerate(ranges):
        if r is None or r > s.range_max_m:
            continue
        a = 0.7 + s.angle_min_rad + i * s.angle_increment_rad
        want.append((1.0 + r * math.cos(a), -2.0 + r * math.sin(a)))
    assert np.allclose(scan_points_xy_m(s), np.array(want))


def test_paths_equivalent_is_trimming_only():
    old = np.stack([np.linspace(0, 5, 51), np.zeros(51)], 1)
    assert paths_equivalent(old, np.concatenate([[[2.03, 0.02]], old[21:]]))
    moved = old[21:].copy()
    moved[10, 1] += 0.05
    assert not paths_equivalent(old, np.concatenate([[[2.03, 0.02]], moved]))
    assert not paths_equivalent(old, np.concatenate([[[2.03, 0.02]], old[21:-1]]))  # goal end changed


def test_goal_gives_a_valid_active_path_then_silence_while_nothing_changes():
    core = make_core()
    core.on_scan(scan((0.0, 2.0, 0.0)), 0.0)
    out = core.on_goal(goal(9.0, 2.0), 0.0)
    assert [e.name for e in out.events] == ["nav.goal_accepted"]
    out = core.tick(0.2)
    assert len(out.paths) == 1
    p = out.paths[0]
    assert p.status == "active" and p.seq == 0 and p.robot_id == "r1"
    xy = np.array(p.waypoints_xy_m)
    assert np.allclose(xy[0], [0.0, 2.0]) and np.hypot(*(xy[-1] - [9.0, 2.0])) < 1e-6
    steps = np.hypot(*np.diff(xy, axis=0).T)
    assert steps.max() <= 0.10 + 1e-6  # interpolated every 0.10 m (§7.4.1)
    assert clear_of(xy, [], room())
    assert "nav.path_found" in [e.name for e in out.events]
    core.on_scan(scan((0.0, 2.0, 0.0), t=0.3), 0.3)
    assert core.tick(0.4).paths == []  # unchanged: nothing sent
    assert core.tick(0.2 + 1.01).paths[0].seq == 1  # the republish period re-sends it


def test_person_on_the_path_changes_it_within_one_loop_and_the_new_path_clears_them():
    core = make_core(seed=1)
    core.on_scan(scan((0.0, 2.0, 0.0)), 0.0)
    core.on_goal(goal(9.0, 2.0), 0.0)
    first = core.tick(0.2).paths[0]
    path_id, current, seq, changes = first.path_id, np.array(first.waypoints_xy_m), first.seq, 0
    for k, person in enumerate([(3.0, 2.0), (3.2, 1.6), (3.4, 2.3), (5.0, 2.0), (2.0, 2.2)]):
        t = 0.4 + 0.2 * k
        core.on_scan(scan((0.0, 2.0, 0.0), people=[person], t=t), t)
        stale = not clear_of(current, [person], room())
        out = core.tick(t + 0.01)
        if stale:
            assert len(out.paths) == 1, f"no new path after a person stepped on it at {person}"
            assert out.paths[0].invalid_ratio is not None and out.paths[0].invalid_ratio > 0.0
            changes += 1
        for p in out.paths:
            assert p.status == "active" and p.path_id == path_id and p.seq == seq + 1
            current, seq = np.array(p.waypoints_xy_m), p.seq
        # whatever the robot now holds is valid for the person it was just told about
        assert clear_of(current, [person], room()), person
    assert changes >= 2


def test_no_path_when_people_wall_off_the_goal_then_recovery():
    core = make_core(seed=2)
    core.on_scan(scan((0.0, 2.0, 0.0)), 0.0)
    core.on_goal(goal(9.0, 2.0), 0.0)
    core.tick(0.2)
    wall = [(4.0, y) for y in np.arange(-1.0, 5.01, 0.3)]
    events = []
    for k in range(3):
        t = 0.4 + 0.2 * k
        core.on_scan(scan((0.0, 2.0, 0.0), people=wall, t=t), t)
        out = core.tick(t + 0.01)
        events += [e.name for e in out.events]
        if k == 0:
            assert out.paths and out.paths[0].status == "no_path"
            kept = np.array(out.paths[0].waypoints_xy_m)
            assert len(kept) == 0 or clear_of(kept, wall, room())  # only the valid part is kept
    assert events.count("nav.no_path") == 1  # once per episode, not every loop
    core.on_scan(scan((0.0, 2.0, 0.0), t=1.2), 1.2)
    out = core.tick(1.21)
    assert out.paths[0].status == "active" and "nav.path_recovered" in [e.name for e in out.events]


def test_goal_reached_stop_and_stale_scan():
    core = make_core(seed=3)
    core.on_scan(scan((0.0, 2.0, 0.0)), 0.0)
    core.on_goal(goal(2.0, 2.0), 0.0)
    assert core.tick(0.2).paths[0].status == "active"
    core.on_scan(scan((1.95, 2.0, 0.0), t=0.3), 0.3)
    out = core.tick(0.4)
    assert out.paths[0].status == "reached" and "nav.goal_reached" in [e.name for e in out.events]
    assert core.tick(0.6).paths == []  # no goal any more
    core.on_goal(goal(8.0, 1.0), 0.7)
    assert core.tick(0.75).paths[0].status == "active"
    out = core.on_goal(NavGoal(robot_id="r1", action="stop", issued_unix_s=0.8), 0.8)
    assert out.paths[0].status == "cancelled" and out.paths[0].waypoints_xy_m == []
    assert core.tick(0.9).paths == []
    assert core.on_goal(NavGoal(robot_id="r1", action="stop", issued_unix_s=1.0), 1.0).paths == []
    core.on_goal(goal(8.0, 1.0), 1.0)
    assert core.tick(0.3 + 2.01).paths == []  # the last scan is older than scan_timeout_s: no guessing


def test_unknown_map_reports_no_path_once():
    core = make_core()
    core.on_scan(scan((0.0, 2.0, 0.0), map_id="atlantis"), 0.0)
    core.on_goal(goal(3.0, 2.0), 0.0)
    out = core.tick(0.2)
    assert out.paths[0].status == "no_path" and out.events[0].data["reason"] == "map_unknown"
    assert core.tick(0.4).paths == []


def test_from_scratch_replans_every_loop_and_the_replan_event_is_throttled():
    core = make_core(seed=4, replan_event_every_s=5.0)
    core.on_scan(scan((0.0, 2.0, 0.0)), 0.0)
    core.on_goal(goal(9.0, 2.0, planner="from_scratch"), 0.0)
    names, replanned = [], []
    for k in range(6):
        t = 0.2 * (k + 1)
        core.on_scan(scan((0.0, 2.0, 0.0), t=t), t)
        out = core.tick(t + 0.01)
        names += [e.name for e in out.events]
        replanned += [p.replanned for p in out.paths]
    assert core.robots["r1"].last.action.value == "replan"
    assert all(replanned) and len(replanned) >= 1
    assert names.count("nav.replanned") <= 1


def test_courier_goal_on_a_real_office_map(datasets):
    m = load_map(datasets / "maps", "g4s_office")
    core = NavigatorCore(lambda mid: m, NavigatorParams(), np.random.default_rng(5))
    space = SearchSpace.from_map(m, R_ROBOT)
    free = np.argwhere(space.blocked_static_inflated == 0)
    rng = np.random.default_rng(0)
    # start and goal: free cells of the same connected region, several metres apart
    from scipy.ndimage import label
    lab, _ = label(space.blocked_static_inflated == 0)
    sizes = np.bincount(lab.ravel())
    sizes[0] = 0
    big = np.argwhere(lab == sizes.argmax())
    a, b = big[rng.integers(len(big))], None
    for _ in range(200):
        c = big[rng.integers(len(big))]
        if np.hypot(*(c - a)) * m.resolution_m > 8.0:
            b = c
            break
    assert b is not None and len(free)
    (sx, sy), (gx, gy) = space.cells_to_world(np.array([a[0], b[0]]), np.array([a[1], b[1]]))
    core.on_scan(scan((float(sx), float(sy), 0.0), map_id="g4s_office"), 0.0)
    core.on_goal(goal(float(gx), float(gy), planner="courier"), 0.0)
    # the navigator retries every loop: an active path within three (a random pair of the office's cells may
    # need the way through a one-cell gap, and OMPL's sampler is seeded once per process, so what ran before
    # in the same process decides the first try)
    for k in range(3):
        p = core.tick(0.2 * (k + 1)).paths[0]
        if p.status == "active":
            break
    assert p.status == "active" and p.planner == "courier_dynamic"
    assert space.path_valid(np.array(p.waypoints_xy_m))


def test_courier_plans_from_dock_2_to_the_reception_and_back_on_the_office_map(datasets):
    """The carried directory's dock-2 and ready pose with the navigator's defaults (0.30 m inflation, the 1 s
    Courier RRT* then the dynamic loop): an active path within three loops, for every seed, both ways."""
    import json

    doc = json.loads((datasets / "courier" / "directory.json").read_text())
    dock = next(d["pose"] for d in doc["docks"] if d["id"] == "dock-2")
    ready = doc["reception"]["ready"]
    pre = (dock["x_m"] + 0.8 * math.cos(dock["theta_rad"]), dock["y_m"] + 0.8 * math.sin(dock["theta_rad"]))
    m = load_map(datasets / "maps", "g4s_office")
    space = SearchSpace.from_map(m, R_ROBOT)
    lengths = []
    for seed in range(3):
        for start, end in (((dock["x_m"], dock["y_m"]), (ready["x_m"], ready["y_m"])),
                           ((ready["x_m"], ready["y_m"]), pre)):
            core = NavigatorCore(lambda mid: m, NavigatorParams(), np.random.default_rng(seed))
            core.on_scan(scan((start[0], start[1], 0.0), map_id="g4s_office"), 0.0)
            core.on_goal(goal(end[0], end[1], planner="courier"), 0.0)
            paths = [p for k in range(3) for p in core.tick(0.2 * (k + 1)).paths if p.status == "active"]
            assert paths, (seed, start, end)
            wp = np.array(paths[0].waypoints_xy_m)
            assert space.path_valid(wp) and math.dist(wp[-1], end) < 0.05
            lengths.append(float(np.hypot(*np.diff(wp, axis=0).T).sum()))
    print(f"dock-2 <-> reception: {min(lengths):.2f}-{max(lengths):.2f} m")
    assert max(lengths) < 6.0  # straight distances 4.25 m (dock-2) and 3.9 m (pre-dock)
