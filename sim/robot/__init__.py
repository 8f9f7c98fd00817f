"""Simulated world for ground robots: maps, differential-drive base, lidar, people, localisation."""

from sim.robot.base import DiffDriveBase, DiffDriveLimits, Pose2D, sample_motion_model_odometry

__all__ = ["DiffDriveBase", "DiffDriveLimits", "Pose2D", "sample_motion_model_odometry"]
