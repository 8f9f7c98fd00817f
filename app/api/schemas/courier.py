"""The Courier service (thesis §9.2): the kiosk's visit request, and the resources the kiosk, receiver and
robot-tablet apps show (visits, robot services, the directory, service events)."""

from __future__ import annotations

from typing import Any

from pydantic import Field

from app.api.schemas.common import CreateModel, PublicModel

__all__ = ["CourierDirectoryPublic", "CourierEventPublic", "CourierMetricsPublic", "CourierRobotPublic",
           "VisitCreate", "VisitPublic"]


class VisitCreate(CreateModel):
    """The reception kiosk's form: who the visitor is, whom they visit, whether they go alone."""

    visitor_name: str = Field(max_length=120, description="the visitor's name as typed (not empty)")
    receiver_id: str = Field(max_length=64, description="a person's id from GET /api/v1/courier/directory")
    alone: bool = Field(default=False, description="true: the visitor walks alone; false: a robot escorts")


class PosePublic(PublicModel):
    x_m: float
    y_m: float
    theta_rad: float


class PersonPublic(PublicModel):
    id: str
    name: str
    office: str
    pose: PosePublic


class DockPublic(PublicModel):
    id: str
    pose: PosePublic = Field(description="the robot's pose when docked")
    robot_id: str | None


class ReceptionPublic(PublicModel):
    ready: PosePublic = Field(description="where a robot waits for Start near the kiosk")


class CourierDirectoryPublic(PublicModel):
    """The people a visitor may ask for and their offices, on the office map."""

    map_id: str
    reception: ReceptionPublic
    docks: list[DockPublic]
    people: list[PersonPublic]


class VisitPublic(PublicModel):
    """A visit and where it is."""

    id: str
    visitor_name: str
    receiver_id: str
    receiver_name: str | None
    office: str | None
    alone: bool
    state: str = Field(description="registered, awaiting_receiver, accepted (goes alone), declined, "
                                   "no_answer, "
                                   "waiting_for_robot, escorting, arrived, cancelled, failed")
    since_unix_s: float = Field(description="when it entered this state (time-outs count from it)")
    created_unix_s: float
    updated_unix_s: float
    robot_id: str | None = Field(description="the robot escorting the visitor, once assigned")
    reason: str | None = Field(description="why it ended this way, for people")
    deadline_unix_s: float | None = Field(description="when the current state times out, if it does")


class CourierRobotPublic(PublicModel):
    """A robot's Courier service (Fig. 9.7) and what its tablet may do now."""

    robot_id: str
    state: str = Field(description="docked, going_to_ready, ready, escorting, paused, arrived, returning, "
                                   "docking, recovery, blocked, unavailable")
    since_unix_s: float
    visit_id: str | None
    reason: str | None = Field(description="unavailable / blocked: battery, link, stuck, "
                                               "recovery_timeout ...")
    resume: str | None = Field(description="the state it goes back to after a pause, recovery or link loss")
    battery_pct: float | None
    link_ok: bool
    available: bool = Field(description="may take a new visit now")
    unavailable_reason: str | None = Field(description="battery, link, busy, blocked, operator_hold")
    dock_id: str
    commands: list[str] = Field(description="the commands the state takes now (start, pause, resume, home, "
                                            "reset)")
    pose: PosePublic | None
    goal: PosePublic | None
    lights: list[str] = Field(description="the robot's light signals: turn_left, turn_right, brake, hazard, "
                                          "rotate")
    recovery: str | None = Field(description="the recovery behaviour running, if any")
    updated_unix_s: float


class CourierEventPublic(PublicModel):
    """Something that happened in the service, in ``seq`` order (one sequence for the whole service)."""

    seq: int
    t_unix_s: float
    name: str = Field(description="visit.<state>, visit.help (the visitor with the robot needs the "
                                  "receiver), robot.<state>, robot.availability (available or not without "
                                  "a state change: an operator's hold or release, the battery or link "
                                  "rule), courier.notify, courier.alert, ...")
    severity: str
    message: str
    robot_id: str | None
    visit_id: str | None
    receiver_id: str | None
    audience: str = Field(description="who it is for: all, kiosk, receiver, tablet, operator")
    data: dict[str, Any] = Field(description="robot.<state>: state, from, destination (reception, office, "
                                             "dock or null); robot.availability: available, reason (battery, "
                                             "link, busy, blocked, operator_hold or null), state, "
                                             "was_available, was_reason; visit.<state>: state, reason; "
                                             "visit.help: reason (no_path, blocked, link), robot_state")


class DurationPublic(PublicModel):
    count: int = Field(description="visits that reached this milestone")
    mean_s: float | None = Field(description="their mean (s); null when none")


class RobotStatePublic(PublicModel):
    robot_id: str
    state: str


class CourierMetricsPublic(PublicModel):
    """The service metrics of the visits registered since ``since_unix_s`` (issue 11), from the store."""

    since_unix_s: float
    visits: int = Field(description="visits registered")
    open: int = Field(description="visits not ended yet")
    by_outcome: dict[str, int] = Field(description="ended visits: arrived, accepted (walked alone), "
                                                   "declined, no_answer, cancelled, failed")
    failures: dict[str, int] = Field(description="no_answer, cancelled and failed visits by reason: "
                                                 "no_robot, no_answer, robot_blocked, robot_link, "
                                                 "paused_too_long, ...")
    wait_ready: DurationPublic = Field(description="registration -> the robot waiting at the ready pose")
    wait_start: DurationPublic = Field(description="registration -> Start pressed on the tablet")
    escort: DurationPublic = Field(description="Start -> arrived at the office")
    robots: list[RobotStatePublic] = Field(description="each Courier robot's service state")
