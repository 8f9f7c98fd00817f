"""The simulated camera's rendered view: walls by distance, people as coloured columns, pan turns it."""

from __future__ import annotations

import io
import math

import numpy as np
from PIL import Image

from sim.robot.base import DiffDriveBase, Pose2D
from sim.robot.camera import PERSON_COLOURS, CameraConfig, render_view
from sim.robot.lidar import Lidar, LidarConfig
from sim.robot.maps import grid_from_rectangles
from sim.robot.world import RobotWorld

CFG = CameraConfig(width_px=160, height_px=120)


def _room():
    return grid_from_rectangles(10.0, 6.0, 0.05, [], wall_thickness_m=0.2)


def test_a_person_walking_in_front_of_the_robot_changes_the_view():
    g = _room()
    pose = Pose2D(2.0, 3.0, 0.0)  # looking east at the wall 7.8 m away
    before = render_view(g, pose, CFG)
    centre = CFG.width_px // 2
    after = render_view(g, pose, CFG, people_xy_m=np.array([[4.0, 3.0]]), people_radius_m=0.25,
                        people_ids=np.array([1]))
    changed = np.any(before != after, axis=2)
    assert changed[:, centre].sum() > 20  # the person's column, in the middle of the image
    assert not changed[:, :10].any() and not changed[:, -10:].any()  # the edges still see the wall
    assert (after[CFG.height_px // 2, centre] == PERSON_COLOURS[1]).all()
    # walking on to the left of the view (y up = left when looking east): the column moves left
    left = render_view(g, pose, CFG, people_xy_m=np.array([[4.0, 3.6]]), people_ids=np.array([1]))
    cols = np.flatnonzero(np.any(left != before, axis=2).any(axis=0))
    assert cols.size and cols.mean() < centre - 10


def test_nearer_walls_are_brighter_and_taller():
    g = _room()
    far = render_view(g, Pose2D(2.0, 3.0, 0.0), CFG)
    near = render_view(g, Pose2D(8.5, 3.0, 0.0), CFG)
    c, mid = CFG.width_px // 2, CFG.height_px // 2
    assert int(near[mid, c, 0]) > int(far[mid, c, 0])

    def wall_rows(img):
        col = img[:, c].astype(int)
        return int(np.sum(np.all(col[:, :1] == col[:, 1:], axis=1) & (col[:, 0] == col[mid, 0])))

    assert wall_rows(near) > 2 * wall_rows(far)


def test_pan_turns_the_view_like_turning_the_robot():
    g = grid_from_rectangles(10.0, 6.0, 0.05, [(6.0, 0.0, 6.5, 2.0)], wall_thickness_m=0.2)
    p = Pose2D(3.0, 3.0, 0.0)
    panned = render_view(g, p, CFG, pan_rad=math.pi / 2)
    turned = render_view(g, Pose2D(3.0, 3.0, math.pi / 2), CFG)
    assert np.array_equal(panned, turned)
    assert not np.array_equal(panned, render_view(g, p, CFG))


def test_the_sim_camera_gives_jpeg_frames_of_the_world(tmp_path):
    from sim.camera import SimCamera
    from sim.world_driver import WorldDriver

    world = RobotWorld(_room(), DiffDriveBase(Pose2D(2.0, 3.0, 0.0)), Lidar(LidarConfig(n_beams=9)),
                       np.random.default_rng(0))
    driver = WorldDriver(world, autostart=False)
    cam = SimCamera(driver, CameraConfig(width_px=320, height_px=240), clock=lambda: 123.5)
    jpeg, stamp = cam.frame()
    assert stamp == 123.5 and jpeg[:2] == b"\xff\xd8" and jpeg[-2:] == b"\xff\xd9"
    with Image.open(io.BytesIO(jpeg)) as im:
        assert im.format == "JPEG" and im.size == (320, 240)
    assert cam.point(4.0, -0.2) == (3.14159, -0.2)  # clamped pan
