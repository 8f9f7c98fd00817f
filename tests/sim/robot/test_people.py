"""Pedestrian replay against the raw files (parsed here with numpy, not the loader) and a lidar scan."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.robot.base import Pose2D
from sim.robot.lidar import Lidar, LidarConfig
from sim.robot.maps import grid_from_rectangles
from sim.robot.people import (
    PedestrianDataError,
    PedestrianReplay,
    RigidTransform2D,
    load_pedestrians,
    parse_eth_ucy,
)


def test_replayed_zara01_person_appears_in_the_scan_where_the_data_says(datasets):
    path = datasets / "pedestrians" / "ucy" / "crowds_zara01.txt"
    raw = np.loadtxt(path)
    frame, pid = 2400.0, None
    rows = raw[raw[:, 0] == frame]
    assert rows.shape[0] >= 3
    pid, x_d, y_d = int(rows[0, 1]), rows[0, 2], rows[0, 3]
    yaw, tx, ty, offset = 0.6, 20.0, 3.0, 50.0
    rep = PedestrianReplay(load_pedestrians(path), RigidTransform2D(yaw, tx, ty), time_offset_s=offset)
    t = frame * 0.04 - offset  # frame step 10 = 0.4 s
    state = rep.state_at(t)
    # everyone of that frame, and nobody else, is present, at R p + t
    assert sorted(state.ids.tolist()) == sorted(rows[:, 1].astype(int).tolist())
    k = int(np.flatnonzero(state.ids == pid)[0])
    xm = math.cos(yaw) * x_d - math.sin(yaw) * y_d + tx
    ym = math.sin(yaw) * x_d + math.cos(yaw) * y_d + ty
    assert state.xy_m[k] == pytest.approx([xm, ym], abs=1e-9)
    # a robot 3 m east of that person, facing west, sees them on its centre beam at 3 m - radius
    grid = grid_from_rectangles(60.0, 60.0, 0.05, [])
    lidar = Lidar(LidarConfig(n_beams=541))
    robot = Pose2D(xm + 3.0, ym, math.pi)
    others = np.delete(state.xy_m, k, axis=0)
    if others.size:  # keep the test about one person: drop anyone between robot and target
        near_line = (np.abs(others[:, 1] - ym) < 0.6) & (others[:, 0] > xm) & (others[:, 0] < xm + 3.0)
        assert not near_line.any(), "pick another frame: someone blocks the line of sight"
    scan = lidar.scan(grid, robot, np.random.default_rng(0), people_xy_m=state.xy_m,
                      people_radius_m=state.radius_m)
    centre = int(np.argmin(np.abs(scan.angles_rad)))
    assert scan.angles_rad[centre] == pytest.approx(0.0, abs=1e-12)
    assert scan.ranges_m[centre] == pytest.approx(3.0 - 0.25, abs=1e-9)


def test_interpolation_and_presence_match_the_raw_rows(datasets):
    path = datasets / "pedestrians" / "ucy" / "crowds_zara01.txt"
    raw = np.loadtxt(path)
    rep = PedestrianReplay(load_pedestrians(path))
    first = {int(i): raw[raw[:, 1] == i, 0].min() for i in np.unique(raw[:, 1])}
    last = {int(i): raw[raw[:, 1] == i, 0].max() for i in np.unique(raw[:, 1])}
    rng = np.random.default_rng(2)
    for f in rng.uniform(raw[:, 0].min() - 50, raw[:, 0].max() + 50, 40):
        expected = sorted(i for i in first if first[i] <= f <= last[i])
        assert sorted(rep.state_at(f * 0.04).ids.tolist()) == expected
    # half-way between two consecutive samples of one person: the midpoint; velocity = step / 0.4 s
    pid = int(raw[0, 1])
    mine = raw[raw[:, 1] == pid]
    mine = mine[np.argsort(mine[:, 0])]
    a, b = mine[3], mine[4]
    assert b[0] - a[0] == 10
    s = rep.state_at((a[0] + 5) * 0.04)
    k = int(np.flatnonzero(s.ids == pid)[0])
    assert s.xy_m[k] == pytest.approx((a[2:4] + b[2:4]) / 2, abs=1e-9)
    assert s.vel_mps[k] == pytest.approx((b[2:4] - a[2:4]) / 0.4, abs=1e-9)


def test_obsmat_replay_speed_matches_the_annotated_velocities(datasets):
    """With zara01's 25 frames per second, finite-difference speeds match obsmat's own v columns."""
    path = datasets / "pedestrians" / "ucy" / "original" / "zara01" / "obsmat.txt"
    raw = np.loadtxt(path)
    tracks = load_pedestrians(path)
    assert tracks.frame_dt_s == pytest.approx(1.0 / 25)
    rep = PedestrianReplay(tracks)
    ratios = []
    for row in raw[::15]:
        f, i, _x, _z, _y, vx, _vz, vy = row
        s = rep.state_at(f * tracks.frame_dt_s + 0.05)
        j = np.flatnonzero(s.ids == int(i))
        if j.size and math.hypot(vx, vy) > 0.5:
            ratios.append(math.hypot(*s.vel_mps[j[0]]) / math.hypot(vx, vy))
    assert len(ratios) > 200
    assert np.median(ratios) == pytest.approx(1.0, abs=0.05)  # a 15 fps reading would give 1.67


def test_transform_placing_sends_the_data_point_onto_the_map_point():
    tr = RigidTransform2D.placing((1.0, 2.0), (10.0, -3.0), yaw_rad=1.1)
    assert tr.apply(np.array([[1.0, 2.0]]))[0] == pytest.approx([10.0, -3.0])
    d = tr.apply(np.array([[2.0, 2.0]]))[0] - np.array([10.0, -3.0])
    assert d == pytest.approx([math.cos(1.1), math.sin(1.1)])


def test_biwi_eth_is_refused_without_explicit_step(tmp_path):
    path = tmp_path / "biwi_eth.txt"  # ETH is not carried: the rule is on the file name
    path.write_text("0\t1\t1.0\t2.0\n10\t1\t1.5\t2.0\n")
    with pytest.raises(PedestrianDataError, match="obsmat"):
        load_pedestrians(path)
    assert load_pedestrians(path, frame_dt_s=0.0667).frame_dt_s == 0.0667


def test_empty_tracks_and_bad_rows():
    rep = PedestrianReplay(parse_eth_ucy(""))
    assert rep.state_at(0.0).ids.size == 0
    with pytest.raises(PedestrianDataError):
        parse_eth_ucy("0 1 a b\n")
