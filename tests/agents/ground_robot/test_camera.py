"""The agent's camera seam: the streamer's frames (seq, capture stamp, header as attachment), the camera and
set_pose commands (no Zenoh: the link's raw publisher is replaced by a list)."""

from __future__ import annotations

import math

import numpy as np

from agents.common import AgentLinkConfig
from agents.ground_robot.agent import RobotAgent
from agents.ground_robot.camera import CameraStreamer
from agents.ground_robot.velocity_manager import VelocitySource
from protocol import CameraFrameHeader, CommandRequest, CommandResult, LinkState, camera_key, decode
from sim.camera import SimCamera
from sim.robot import DiffDriveBase, Lidar, LidarConfig, Pose2D, RobotWorld, grid_from_rectangles
from sim.robot.camera import CameraConfig
from sim.world_driver import WorldDriver


class FakeCamera:
    source = "fake"
    width_px, height_px = 4, 3

    def __init__(self) -> None:
        self.t = 100.0
        self.fail = False

    def frame(self) -> tuple[bytes, float]:
        if self.fail:
            raise OSError("unplugged")
        self.t += 0.25
        return b"\xff\xd8jpeg\xff\xd9", self.t

    def point(self, pan_rad: float, tilt_rad: float) -> tuple[float, float]:
        return pan_rad, tilt_rad


def test_the_streamer_publishes_frames_with_seq_stamp_and_header():
    sent: list[tuple[str, bytes, bytes]] = []
    cam = FakeCamera()
    s = CameraStreamer("r1", cam, lambda k, p, a: sent.append((k, p, a)), rate_hz=4.0)
    s.publish_one()
    s.point(0.5, -0.1)
    s.publish_one()
    cam.fail = True
    assert s.publish_one() is None  # a failed grab is skipped, not counted
    cam.fail = False
    s.publish_one()
    heads = [decode(a, CameraFrameHeader) for _, _, a in sent]
    assert [k for k, _, _ in sent] == [camera_key("r1")] * 3
    assert [h.seq for h in heads] == [0, 1, 2]
    assert [h.t_unix_s for h in heads] == [100.25, 100.5, 100.75]
    assert (heads[0].pan_rad, heads[1].pan_rad, heads[1].tilt_rad) == (0.0, 0.5, -0.1)
    assert heads[0].width_px == 4 and heads[0].source == "fake" and sent[0][1] == b"\xff\xd8jpeg\xff\xd9"


def _agent():
    grid = grid_from_rectangles(8.0, 4.0, 0.05, [], wall_thickness_m=0.1)
    world = RobotWorld(grid, DiffDriveBase(Pose2D(2.0, 2.0, 0.0)), Lidar(LidarConfig(n_beams=31)),
                       np.random.default_rng(0), robot_radius_m=0.25, dt_s=0.05)
    driver = WorldDriver(world, autostart=False)
    cam = SimCamera(driver, CameraConfig(width_px=64, height_px=48))
    agent = RobotAgent("r1", driver, AgentLinkConfig(kind="robot", agent_id="r1"), sensors=driver, camera=cam)
    agent.link._state = LinkState.CONNECTED
    return agent, driver, cam


def _cmd(name: str, **params: object) -> CommandRequest:
    return CommandRequest(name=name, params=params, issued_unix_s=0.0)


def test_camera_command_points_the_sim_camera_and_later_frames_say_so():
    agent, _, cam = _agent()
    sent: list[bytes] = []
    agent.camera._put = lambda k, p, a: sent.append(a)  # type: ignore[union-attr]
    ack = agent.handle_command(_cmd("camera", pan_rad=1.0, tilt_rad=0.2))
    assert ack.result is CommandResult.ACCEPTED and cam.pan_tilt == (1.0, 0.2)
    agent.camera.publish_one()  # type: ignore[union-attr]
    assert decode(sent[-1], CameraFrameHeader).pan_rad == 1.0
    assert agent.handle_command(_cmd("camera", pan_rad=9.0)).result is CommandResult.INVALID


def test_set_pose_resets_the_localisation_and_stops():
    agent, driver, _ = _agent()
    agent.handle_command(_cmd("velocity", v_mps=0.3, w_radps=0.0, duration_s=5.0))
    agent.control_step()
    ack = agent.handle_command(_cmd("set_pose", x_m=5.0, y_m=1.0, theta_rad=math.pi / 2))
    assert ack.result is CommandResult.ACCEPTED
    r = driver.read()
    assert (r.x_m, r.y_m, r.theta_rad) == (5.0, 1.0, math.pi / 2)
    assert driver.truth().true_pose.x_m < 2.1  # the truth did not jump: only the estimate
    assert agent.control_step().source is VelocitySource.IDLE
    assert agent.handle_command(_cmd("set_pose", y_m=1.0)).result is CommandResult.INVALID


def test_an_agent_without_camera_or_pose_setter_says_unsupported():
    from sim.base_driver import SimulatedBaseDriver

    agent = RobotAgent("r1", SimulatedBaseDriver(Pose2D(0.0, 0.0, 0.0)), AgentLinkConfig(kind="robot",
                                                                                         agent_id="r1"))
    assert agent.handle_command(_cmd("camera", pan_rad=0.1)).result is CommandResult.UNSUPPORTED
    assert agent.handle_command(_cmd("set_pose", x_m=1.0, y_m=1.0)).result is CommandResult.UNSUPPORTED
