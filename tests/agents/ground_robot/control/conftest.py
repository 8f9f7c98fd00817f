"""A tiny kinematic world for the local-planner tests: wall segments, a 2-D lidar, a unicycle loop.

The full simulator is another package's; this is the minimum to close the loop in tests.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pytest


def lidar_scan(pose, segments, n_beams=271, fov_rad=np.deg2rad(270.0), max_range_m=5.5):
    """Map-frame endpoints of the beams that hit one of ``segments`` (K, 2, 2) (ray casting)."""
    seg = np.asarray(segments, dtype=float).reshape(-1, 2, 2)
    if seg.shape[0] == 0:
        return np.empty((0, 2))
    ang = pose[2] + np.linspace(-fov_rad / 2, fov_rad / 2, n_beams)
    d = np.stack([np.cos(ang), np.sin(ang)], axis=-1)  # (B, 2)
    p = np.asarray(pose[:2], dtype=float)
    a, b = seg[:, 0], seg[:, 1]
    e = b - a  # (K, 2)
    # p + t d = a + s e
    den = d[:, None, 0] * (-e[None, :, 1]) - d[:, None, 1] * (-e[None, :, 0])
    q = a[None] - p[None, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (q[..., 0] * (-e[None, :, 1]) - q[..., 1] * (-e[None, :, 0])) / den
        s = (d[:, None, 0] * q[..., 1] - d[:, None, 1] * q[..., 0]) / den
    ok = (np.abs(den) > 1e-12) & (t > 0) & (s >= 0) & (s <= 1) & (t <= max_range_m)
    t = np.where(ok, t, np.inf).min(axis=1)
    hit = np.isfinite(t)
    return p + t[hit, None] * d[hit]


def dist_to_segments(xy, segments):
    """Distance (m) from points (..., 2) to the nearest segment."""
    seg = np.asarray(segments, dtype=float).reshape(-1, 2, 2)
    p = np.asarray(xy, dtype=float)[..., None, :]
    a, b = seg[:, 0], seg[:, 1]
    e = b - a
    t = np.clip(((p - a) * e).sum(-1) / (e * e).sum(-1), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * e), axis=-1).min(axis=-1)


def box(cx, cy, hx, hy):
    """Four segments of an axis-aligned box."""
    c = [(cx - hx, cy - hy), (cx + hx, cy - hy), (cx + hx, cy + hy), (cx - hx, cy + hy)]
    return [[c[i], c[(i + 1) % 4]] for i in range(4)]


@dataclass
class Run:
    poses: list = field(default_factory=list)
    commands: list = field(default_factory=list)
    statuses: list = field(default_factory=list)


def run_closed_loop(plan: Callable, start, goal, segments, dt_s, t_max_s, tol_m=0.15, people=None):
    """Apply ``plan(pose, vel, scan) -> result`` at ``dt_s`` on an ideal unicycle until the goal."""
    from agents.ground_robot.control.unicycle import unicycle_step

    pose = np.asarray(start, dtype=float)
    vel = (0.0, 0.0)
    run = Run(poses=[pose.copy()])
    for _ in range(int(t_max_s / dt_s)):
        scan = lidar_scan(pose, segments)
        res = plan(pose, vel, scan)
        run.statuses.append(res.status)
        vel = tuple(float(x) for x in res.command)
        run.commands.append(vel)
        pose = unicycle_step(pose, vel[0], vel[1], dt_s)
        run.poses.append(pose.copy())
        if np.hypot(*(pose[:2] - np.asarray(goal[:2]))) < tol_m:
            break
    run.poses = np.asarray(run.poses)
    run.commands = np.asarray(run.commands)
    return run


@pytest.fixture
def world():
    """The helpers above, as a namespace."""

    class W:
        pass

    w = W()
    w.lidar_scan = lidar_scan
    w.dist_to_segments = dist_to_segments
    w.box = box
    w.run_closed_loop = run_closed_loop
    return w
