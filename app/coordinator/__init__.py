"""The Coordination Manager's pure logic (thesis §2.2.1, SPEC §4): the mission state machine, priorities,
operational areas, timetables and their monitoring, ASTM F3548 operational-intent volumes and the
space-time separation checks. No I/O, no clock: times come in as arguments; positions are WGS84
``(lat_deg, lon_deg)``.
"""

from app.coordinator.areas import OperationalArea, area_of_path, local_frame, operational_area
from app.coordinator.intent import (
    INTENT_STATES,
    expected_track,
    intent_document,
    keep_out_mask,
    timetables_conflict,
    track_separation,
    unix_s_of,
    volumes_of,
)
from app.coordinator.machine import (
    TERMINAL,
    TRANSITIONS,
    InvalidMissionTransition,
    MissionState,
    check_transition,
)
from app.coordinator.priorities import (
    DEFAULT_PRIORITIES,
    EMERGENCY_DECLARED_PRIORITY,
    MissionType,
    UnknownMissionType,
    priority_of,
)
from app.coordinator.timetable import Deviation, Timetable, Tolerances, off_schedule

__all__ = [
    "DEFAULT_PRIORITIES",
    "EMERGENCY_DECLARED_PRIORITY",
    "INTENT_STATES",
    "TERMINAL",
    "TRANSITIONS",
    "Deviation",
    "InvalidMissionTransition",
    "MissionState",
    "MissionType",
    "OperationalArea",
    "Timetable",
    "Tolerances",
    "UnknownMissionType",
    "area_of_path",
    "check_transition",
    "expected_track",
    "intent_document",
    "keep_out_mask",
    "local_frame",
    "off_schedule",
    "operational_area",
    "priority_of",
    "timetables_conflict",
    "track_separation",
    "unix_s_of",
    "volumes_of",
]
