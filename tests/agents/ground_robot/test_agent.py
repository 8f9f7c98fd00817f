"""The robot agent in-process, stepped with the simulated world (no Zenoh: the link is never started and
its state is set by the test, a unit test of the agent's logic): path following with PF-MPEPC from a
RobotPath, its reports, old/cancelled paths, the safety stop, the degraded-link stop and resume, docking."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.common import AgentLinkConfig
from agents.ground_robot.agent import RobotAgent
from agents.ground_robot.control import PFMPEPCParams
from agents.ground_robot.follower import NavigationParams, PathNavigator
from agents.ground_robot.velocity_manager import StopReason, VelocitySource
from protocol import (
    CommandRequest,
    CommandResult,
    LinkState,
    Pose,
    RobotControl,
    RobotPath,
    RobotScan,
    encode,
)
from sim.robot import DiffDriveBase, Lidar, LidarConfig, Pose2D, RobotWorld, grid_from_rectangles
from sim.world_driver import WorldDriver

DT = 0.05  # the agent's 20 Hz control period; the world steps at the same rate


class Rig:
    def __init__(self, start=(1.0, 2.0, 0.0), obstacles=(), dock=None, static_map=False) -> None:
        grid = grid_from_rectangles(12.0, 4.0, 0.05, list(obstacles), wall_thickness_m=0.1)
        rows, cols = np.nonzero(grid.occupied)
        static_xy = np.stack(grid.cell_to_world(rows, cols), axis=1) if static_map else None
        lidar = Lidar(LidarConfig(n_beams=271, range_max_m=5.5))
        world = RobotWorld(grid, DiffDriveBase(Pose2D(*start)), lidar, np.random.default_rng(0),
                           robot_radius_m=0.25, dt_s=DT)
        self.driver = WorldDriver(world, autostart=False)
        self.t = 0.0
        nav = PathNavigator(NavigationParams(pfmpepc=PFMPEPCParams(n_candidates=120, n_particles=20)),
                            np.random.default_rng(1))
        self.agent = RobotAgent("r1", self.driver, AgentLinkConfig(kind="robot", agent_id="r1"),
                                map_id="room", clock=lambda: self.t, sensors=self.driver, navigator=nav,
                                dock_pose=dock, static_obstacles_xy_m=static_xy)
        self.set_link(LinkState.CONNECTED)

    def set_link(self, state: LinkState) -> None:
        self.agent.link._state = state  # the link's own logic is tested with real Zenoh elsewhere

    def run(self, seconds: float, until=None):
        for _ in range(round(seconds / DT)):
            d = self.agent.control_step()
            self.driver.step()
            self.t += DT
            if until is not None and until(d):
                return d
        return d

    def pose(self) -> Pose2D:
        return self.driver.truth().true_pose


def _path(x0: float, x1: float, y: float = 2.0, seq: int = 0, pid: str = "p1",
          status: str = "active") -> RobotPath:
    xs = np.linspace(x0, x1, int((x1 - x0) / 0.1) + 1)
    return RobotPath(robot_id="r1", path_id=pid, seq=seq, t_unix_s=0.0,
                     goal=Pose(x_m=x1, y_m=y, theta_rad=0.0),
                     waypoints_xy_m=[(float(x), y) for x in xs], status=status)


def test_follows_a_cloud_path_reports_state_and_reaches_the_goal() -> None:
    rig = Rig()
    rig.agent.handle_path_bytes(encode(_path(1.0, 6.0)))
    rig.run(2.0)
    ctl = RobotControl.model_validate(rig.agent.control_state().model_dump())
    assert (ctl.planner, ctl.state, ctl.path_id) == ("pfmpepc", "following", "p1")
    assert ctl.local_goal is not None and ctl.local_goal.y_m == pytest.approx(2.0)
    assert len(ctl.predicted_xy_m) == 21
    scan = RobotScan.model_validate(rig.agent.scan_message().model_dump())
    assert len(scan.ranges_m) == math.ceil(271 / 4) and scan.map_id == "room"
    rig.run(25.0, until=lambda d: d.source is VelocitySource.IDLE)
    p = rig.pose()
    assert math.hypot(p.x_m - 6.0, p.y_m - 2.0) < 0.2
    assert rig.agent.control_state().state == "goal_reached"
    assert rig.driver.collisions == 0
    tel = rig.agent.telemetry()
    assert tel.mode == "idle"


def test_invalid_foreign_old_and_cancelled_paths() -> None:
    rig = Rig()
    rig.agent.handle_path_bytes(b'{"type": "robot.path", "robot_id": "r1"}')  # invalid: dropped
    rig.agent.handle_path(_path(1.0, 6.0).model_copy(update={"robot_id": "r2"}))  # someone else's
    assert rig.agent.control_state().state == "idle"
    rig.agent.handle_path(_path(1.0, 6.0, seq=3))
    rig.agent.handle_path(_path(1.0, 2.0, seq=2))  # older seq of the same path: ignored
    assert rig.agent.navigator.path_xy_m[-1, 0] == pytest.approx(6.0)
    rig.run(1.0)
    rig.agent.handle_path(_path(1.0, 6.0, seq=4, status="cancelled"))
    d = rig.run(0.2)
    assert d.source is VelocitySource.IDLE and d.v_mps == 0.0


def test_safety_stop_on_a_close_obstacle_ahead_and_teleop_still_turns() -> None:
    rig = Rig(obstacles=[(3.0, 0.0, 3.3, 4.0)])  # a wall across the room at x = 3
    ack = rig.agent.handle_command(CommandRequest(name="velocity", params={"v_mps": 0.3, "w_radps": 0.0,
                                                                          "duration_s": 20.0},
                                                  issued_unix_s=0.0))
    assert ack.result is CommandResult.ACCEPTED
    d = rig.run(15.0, until=lambda d: d.stop_reason is StopReason.OBSTACLE)
    assert d.stop_reason is StopReason.OBSTACLE and d.v_mps == 0.0
    rig.run(2.0)
    assert rig.driver.collisions == 0
    gap = 3.0 - rig.pose().x_m - 0.25
    assert 0.0 < gap < 0.35  # stopped close to, but not into, the wall


def _teleop(rig: Rig, v: float, w: float = 0.0, duration_s: float = 20.0) -> None:
    ack = rig.agent.handle_command(CommandRequest(name="velocity", params={"v_mps": v, "w_radps": w,
                                                                          "duration_s": duration_s},
                                                  issued_unix_s=0.0))
    assert ack.result is CommandResult.ACCEPTED


# a pillar 0.2 m wide straight behind the robot, at x = 0.9: in the laser's 90 deg blind sector
PILLAR = (0.7, 1.9, 0.9, 2.1)


def test_reverse_teleop_stops_before_a_pillar_in_the_blind_sector_on_the_static_map() -> None:
    rig = Rig(start=(2.0, 2.0, 0.0), obstacles=[PILLAR], static_map=True)
    _teleop(rig, -0.4)
    d = rig.run(15.0, until=lambda d: d.stop_reason is StopReason.OBSTACLE)
    assert d.stop_reason is StopReason.OBSTACLE and d.v_mps == 0.0
    rig.run(2.0)  # still pushing backwards: held
    gap = rig.pose().x_m - 0.25 - 0.9
    assert rig.driver.collisions == 0 and 0.0 < gap < 0.3, gap
    _teleop(rig, 0.0, 0.5, 2.0)  # turning in place stays allowed
    th0 = rig.pose().theta_rad
    rig.run(1.5)
    assert abs(rig.pose().theta_rad - th0) > 0.3 and rig.driver.collisions == 0


def test_reverse_teleop_without_a_static_map_is_limited_per_run() -> None:
    rig = Rig(start=(2.0, 2.0, 0.0), obstacles=[PILLAR])  # the scan never sees the pillar
    _teleop(rig, -0.4)
    rig.run(1.0)
    assert rig.driver.truth().velocity[0] == pytest.approx(-0.15, abs=0.01)
    d = rig.run(10.0, until=lambda d: d.stop_reason is StopReason.REVERSE_LIMIT)
    assert d.stop_reason is StopReason.REVERSE_LIMIT and rig.agent.telemetry().stop_reason == "reverse_limit"
    rig.run(2.0)
    assert 1.64 < rig.pose().x_m < 1.72 and rig.driver.collisions == 0  # 0.3 m run + braking
    _teleop(rig, -0.4)  # a new command of the same run: still held
    rig.run(1.0)
    assert rig.pose().x_m > 1.64
    _teleop(rig, 0.1, 0.0, 0.5)  # forward: the run ends, the next reverse may go 0.3 m again
    rig.run(1.0)
    _teleop(rig, -0.4)
    rig.run(10.0)
    assert rig.pose().x_m < 1.5 and rig.driver.collisions == 0


def test_degraded_link_stops_path_following_and_it_resumes() -> None:
    rig = Rig()
    rig.agent.handle_path(_path(1.0, 9.0))
    rig.run(3.0)
    x_before = rig.pose().x_m
    rig.set_link(LinkState.DEGRADED)
    d = rig.run(2.0)
    assert d.stop_reason is StopReason.LINK_DEGRADED and rig.agent.telemetry().stop_reason == "link_degraded"
    assert rig.agent.control_state().state == "stopped"
    assert rig.driver.truth().velocity == (0.0, 0.0)
    x_stop = rig.pose().x_m
    rig.run(1.0)
    assert rig.pose().x_m == pytest.approx(x_stop)
    rig.set_link(LinkState.CONNECTED)
    rig.run(3.0)
    assert rig.pose().x_m > x_stop + 0.3 > x_before


def test_dock_command_backs_into_the_dock_pose() -> None:
    rig = Rig(start=(6.0, 2.0, math.pi), dock=(2.0, 2.0, 0.0))
    ack = rig.agent.handle_command(CommandRequest(name="dock", params={}, issued_unix_s=0.0))
    assert ack.result is CommandResult.ACCEPTED
    rig.run(0.1)
    assert rig.agent.control_state().planner == "docking"
    d = rig.run(80.0, until=lambda d: d.source is VelocitySource.IDLE)
    p = rig.pose()
    assert d.source is VelocitySource.IDLE
    est = rig.driver.read()  # docking runs on the pose estimate; the truth is off by the localisation error
    assert math.hypot(est.x_m - 2.0, est.y_m - 2.0) < 0.06 and abs(est.theta_rad) < 0.1
    assert math.hypot(p.x_m - 2.0, p.y_m - 2.0) < 0.15 and abs(p.theta_rad) < 0.15
    bad = rig.agent.handle_command(CommandRequest(name="dock", params={"x_m": "a"}, issued_unix_s=0.0))
    assert bad.result is CommandResult.INVALID
    none = Rig().agent.handle_command(CommandRequest(name="dock", params={}, issued_unix_s=0.0))
    assert none.result is CommandResult.INVALID and "dock pose" in none.message


def test_patrol_with_sensors_uses_the_local_planner_around_an_obstacle() -> None:
    rig = Rig(obstacles=[(4.0, 1.7, 4.4, 2.3)])  # a pillar on the straight line between the waypoints
    patrol = {"waypoints": [[7.0, 2.0], [1.0, 2.0]]}
    ack = rig.agent.handle_command(CommandRequest(name="patrol", params=patrol, issued_unix_s=0.0))
    assert ack.result is CommandResult.ACCEPTED
    rig.run(1.0)
    assert rig.agent.control_state().planner == "pfmpepc"
    reached = rig.run(60.0, until=lambda d: rig.pose().x_m > 6.8)
    assert rig.pose().x_m > 6.8 and reached.source is VelocitySource.LOCAL_PLANNER
    assert rig.driver.collisions == 0
    rig.run(40.0, until=lambda d: rig.pose().x_m < 1.2)
    assert rig.pose().x_m < 1.2 and rig.driver.collisions == 0  # and back: the patrol loops
