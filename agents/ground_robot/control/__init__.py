"""On-board local planners of the ground robot: PF-MPEPC (thesis Ch. 8) and VFH+ [202].

Pure cores (numpy only, no I/O, randomness passed in as ``rng``). Public surface:

* :func:`pfmpepc_plan` one PF-MPEPC cycle; :func:`predict` the vectorised prediction + cost (8.28);
* :func:`vfh_plan` one VFH+ cycle (state for the hysteresis in :class:`VFHState`);
* :class:`LocalPlanProblem` / :class:`LocalPlanResult` / :class:`PlanStatus` the shared contract,
  :func:`local_goal_on_path` the lookahead target pose on a global path;
* :mod:`.unicycle` kinematics (8.1)-(8.5), control law (8.8)-(8.9), odometry motion model;
* :mod:`.costmap` the obstacle costmap; :mod:`.params` the parameters (Table 9.1);
* :mod:`.reference` the plain loop implementation (test oracle, bench baseline).
"""

from .contract import LocalPlanProblem, LocalPlanResult, PlanStatus, local_goal_on_path
from .costmap import Costmap, build_costmap, rolling_costmap
from .exceptions import EmptyPath, InvalidProblem, LocalPlannerError
from .params import CostmapParams, MotionNoise, PFMPEPCParams, VFHParams
from .pfmpepc import PredictionNoise, draw_prediction_noise, pfmpepc_plan, predict
from .unicycle import control_law, polar_to_pose, pose_to_polar, saturate_velocity
from .vfh import VFHState, polar_histograms, vfh_plan

__all__ = [
    "Costmap",
    "CostmapParams",
    "EmptyPath",
    "InvalidProblem",
    "LocalPlanProblem",
    "LocalPlanResult",
    "LocalPlannerError",
    "MotionNoise",
    "PFMPEPCParams",
    "PlanStatus",
    "PredictionNoise",
    "VFHParams",
    "VFHState",
    "build_costmap",
    "control_law",
    "draw_prediction_noise",
    "local_goal_on_path",
    "pfmpepc_plan",
    "polar_histograms",
    "polar_to_pose",
    "pose_to_polar",
    "predict",
    "rolling_costmap",
    "saturate_velocity",
    "vfh_plan",
]
