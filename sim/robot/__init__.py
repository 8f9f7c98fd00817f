"""Simulated world for ground robots: maps, differential-drive base, lidar, people, localisation.

Frames: the map frame is ENU-like (x right/east, y up/north, theta CCW from +x), metres and radians.
Occupancy grids index ``[row, col]`` with row 0 at the bottom (see :mod:`sim.robot.maps`).
"""

from sim.robot.base import (
    DiffDriveBase,
    DiffDriveLimits,
    Pose2D,
    integrate_unicycle,
    odometry_deltas,
    sample_motion_model_odometry,
    wrap_angle,
)
from sim.robot.lidar import LaserScan, Lidar, LidarConfig, cast_rays_circles, cast_rays_grid
from sim.robot.localisation import (
    LikelihoodField,
    LocalisationParams,
    OdometryCorrectedLocalisation,
    ScanMatchLocalisation,
    ScanMatchParams,
    compose,
    match_scan,
    relative,
)
from sim.robot.maps import (
    CellClass,
    MapFormatError,
    MapMetadata,
    OccupancyGrid,
    grid_from_image,
    grid_from_rectangles,
    load_map,
)
from sim.robot.people import (
    PedestrianDataError,
    PedestrianReplay,
    PedestrianTracks,
    PeopleState,
    RigidTransform2D,
    load_pedestrians,
    parse_eth_ucy,
    parse_obsmat,
)
from sim.robot.social_force import (
    ShuttleCrowd,
    SocialForceCrowd,
    SocialForceParams,
    WallField,
    circle_crossing,
)
from sim.robot.world import RobotObservation, RobotWorld, disc_hits_cells

__all__ = [
    "CellClass",
    "DiffDriveBase",
    "DiffDriveLimits",
    "LaserScan",
    "Lidar",
    "LidarConfig",
    "LikelihoodField",
    "LocalisationParams",
    "MapFormatError",
    "MapMetadata",
    "OccupancyGrid",
    "OdometryCorrectedLocalisation",
    "PedestrianDataError",
    "PedestrianReplay",
    "PedestrianTracks",
    "PeopleState",
    "Pose2D",
    "RigidTransform2D",
    "RobotObservation",
    "RobotWorld",
    "ScanMatchLocalisation",
    "ScanMatchParams",
    "ShuttleCrowd",
    "SocialForceCrowd",
    "SocialForceParams",
    "WallField",
    "cast_rays_circles",
    "cast_rays_grid",
    "circle_crossing",
    "compose",
    "disc_hits_cells",
    "grid_from_image",
    "grid_from_rectangles",
    "integrate_unicycle",
    "load_map",
    "load_pedestrians",
    "match_scan",
    "odometry_deltas",
    "parse_eth_ucy",
    "parse_obsmat",
    "relative",
    "sample_motion_model_odometry",
    "wrap_angle",
]
