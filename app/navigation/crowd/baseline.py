"""The baseline: replan from scratch every loop (what §7.1 calls the state of the art).

Every :meth:`ReplanEveryLoop.step` runs Informed-RRT* from the robot to the goal in the updated search
space, with the same time budget, post-processing (shortcut, smoothing, 0.10 m interpolation) and result
type as :class:`~app.navigation.crowd.planner.DynamicPlanner`; only the keep / repair logic of Alg. 9
is missing. It is the comparison of ``bench/dynamic_planner.py`` and the oracle that a from-scratch path
is what the dynamic planner's REPLAN branch produces.

Examples
--------
>>> occ = np.zeros((40, 60), bool); occ[10:30, 28:32] = True
>>> class G:
...     occupied = occ; free = ~occ; resolution_m = 0.1
...     class origin: x_m = 0.0; y_m = 0.0; theta_rad = 0.0
>>> pl = ReplanEveryLoop(G(), (5.5, 2.0), DynamicPlannerParams(), np.random.default_rng(0))
>>> [pl.step(None, None, (0.5, 2.0, 0.0), t).action.value for t in (0.0, 0.1)]
['replan', 'replan']
"""

from __future__ import annotations

import numpy as np

from app.navigation.crowd.occupancy import SearchSpace
from app.navigation.crowd.planner import DynamicPlanner, DynamicPlannerParams, LoopAction

__all__ = ["DynamicPlannerParams", "ReplanEveryLoop"]

FloatArray = np.ndarray


class ReplanEveryLoop(DynamicPlanner):
    """Informed-RRT* from scratch at every loop (same parameters and API as :class:`DynamicPlanner`)."""

    def __init__(self, *args: object, name: str = "replan_informed_rrtstar", **kwargs: object) -> None:
        super().__init__(*args, name=name, **kwargs)  # type: ignore[arg-type]

    def _plan(self, space: SearchSpace, robot: FloatArray, start: FloatArray
              ) -> tuple[LoopAction, FloatArray, float, int]:
        self.path = np.zeros((0, 2))  # forget the old path: lines 8-10 every loop
        return super()._plan(space, robot, start)
