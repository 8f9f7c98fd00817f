"""The Courier Service Manager (thesis §9.2, Fig. 9.7): the pure state machines of a visit and of a robot's
service (:mod:`~app.coordinator.courier.machine`), the directory of people and their offices
(:mod:`~app.coordinator.courier.directory`), and the manager that runs them against the fleet
(:mod:`~app.coordinator.courier.service`, imported on its own: it does I/O)."""

from app.coordinator.courier.directory import Directory, DirectoryError, Person, load_directory
from app.coordinator.courier.machine import (
    ROBOT_TRANSITIONS,
    VISIT_TRANSITIONS,
    Action,
    ActionRefused,
    Context,
    CourierConfig,
    Ev,
    Poses,
    RobotService,
    RobotState,
    Timeouts,
    Visit,
    VisitState,
    assign_robot,
    step,
    step_visit,
)

__all__ = [
    "ROBOT_TRANSITIONS",
    "VISIT_TRANSITIONS",
    "Action",
    "ActionRefused",
    "Context",
    "CourierConfig",
    "Directory",
    "DirectoryError",
    "Ev",
    "Person",
    "Poses",
    "RobotService",
    "RobotState",
    "Timeouts",
    "Visit",
    "VisitState",
    "assign_robot",
    "load_directory",
    "step",
    "step_visit",
]
