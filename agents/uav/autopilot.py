"""MAVLink client of the on-board UAS agent: telemetry snapshot, link health and acknowledged commands.

The agent bridges this client to Zenoh. It speaks MAVLink 2 through pymavlink to a PX4 or ArduPilot
autopilot (or ``sim.uav``), over any pymavlink connection string (``udpin:127.0.0.1:14540``,
``udpout:…``, ``tcp:…``, a serial device).

Rules it follows (CONVENTIONS §8):

* presence comes from heartbeats, and only *autopilot* heartbeats count (MAVProxy's
  ``heartbeat_is_from_autopilot``: not a GCS / onboard controller / gimbal / ADS-B / camera, and
  ``autopilot != MAV_AUTOPILOT_INVALID``);
* every COMMAND_LONG waits for its matching COMMAND_ACK, is retransmitted (``confirmation`` 1, 2)
  inside its timeout, and ends in a result, :class:`CommandRejected` or :class:`CommandTimeout`;
* one reader thread owns the receive side; writes are serialised by a lock; ``close()`` joins;
* missions go through the mission protocol (:mod:`agents.uav.mission`): ``upload_mission``,
  ``download_mission``, ``clear_mission``, ``set_mission_current``, ``start_mission``; the progress
  (MISSION_CURRENT, MISSION_ITEM_REACHED) is in :meth:`Autopilot.state` and :meth:`Autopilot.on_mission`.

Example
-------
>>> ap = Autopilot("udpin:127.0.0.1:14540")          # doctest: +SKIP
>>> ap.connect(timeout_s=10.0)                        # doctest: +SKIP
>>> ap.arm(); ap.takeoff(30.0)                        # doctest: +SKIP
>>> ap.state().alt_rel_m                              # doctest: +SKIP
>>> ap.upload_mission([MissionItem(22, alt_m=20.0), MissionItem(21)])   # doctest: +SKIP
>>> ap.start_mission()                                # doctest: +SKIP
"""

from __future__ import annotations

import contextlib
import functools
import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from agents.uav.exceptions import (
    AutopilotTimeout,
    CommandRejected,
    CommandTimeout,
    NotConnected,
)
from agents.uav.mission import MissionClient, MissionEvent, MissionItem, mission_state_name

__all__ = [
    "PX4_AUTO_SUB_MODES",
    "PX4_MAIN_MODES",
    "Autopilot",
    "MissionEvent",
    "MissionItem",
    "VehicleState",
    "heartbeat_is_from_autopilot",
    "mode_name_from_heartbeat",
    "px4_custom_mode",
    "serial_device",
]

_log = logging.getLogger(__name__)

M = mavlink2  # MAVLink 2 constants and message classes (ardupilotmega includes common)

# PX4 custom_mode = main_mode << 16 | sub_mode << 24 (px4_custom_mode.h)
PX4_MAIN_MODES: dict[str, int] = {
    "MANUAL": 1, "ALTCTL": 2, "POSCTL": 3, "AUTO": 4, "ACRO": 5, "OFFBOARD": 6, "STABILIZED": 7,
    "RATTITUDE": 8,
}
PX4_AUTO_SUB_MODES: dict[str, int] = {
    "READY": 1, "TAKEOFF": 2, "LOITER": 3, "MISSION": 4, "RTL": 5, "LAND": 6, "RTGS": 7,
    "FOLLOW_TARGET": 8, "PRECLAND": 9,
}
_PX4_AUTO_TO_NAME = {
    1: "READY", 2: "TAKEOFF", 3: "HOLD", 4: "MISSION", 5: "RTL", 6: "LAND", 7: "RTGS",
    8: "FOLLOW_TARGET", 9: "PRECLAND",
}
_PX4_MAIN_TO_NAME = {v: k for k, v in PX4_MAIN_MODES.items()}
# ArduPilot mode names normalised to the agent's vocabulary
_ARDU_NORMALISE = {"LOITER": "HOLD", "AUTO": "MISSION", "STABILIZE": "MANUAL", "POSHOLD": "POSCTL"}

_NON_AUTOPILOT_TYPES = frozenset({
    M.MAV_TYPE_GCS, M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_TYPE_GIMBAL, M.MAV_TYPE_ADSB,
    M.MAV_TYPE_CAMERA, M.MAV_TYPE_ANTENNA_TRACKER, M.MAV_TYPE_SERVO, M.MAV_TYPE_ODID,
})


def px4_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """Encode a PX4 custom_mode (``main << 16 | sub << 24``).

    >>> px4_custom_mode(PX4_MAIN_MODES["AUTO"], PX4_AUTO_SUB_MODES["LOITER"])
    50593792
    >>> px4_custom_mode(PX4_MAIN_MODES["MANUAL"])
    65536
    """
    return (int(main_mode) & 0xFF) << 16 | (int(sub_mode) & 0xFF) << 24


def serial_device(url: str) -> tuple[str, int]:
    """``(device, baud)`` of a pymavlink connection string: a serial port may carry its baud rate after a
    comma, as MAVProxy's ``--master`` does (``/dev/ttyUSB0,57600``); anything else keeps 115200.

    >>> serial_device("/dev/ttyUSB0,57600"), serial_device("udpin:0.0.0.0:14540")
    (('/dev/ttyUSB0', 57600), ('udpin:0.0.0.0:14540', 115200))
    """
    head, sep, tail = url.rpartition(",")
    if sep and ":" not in head and tail.isdigit():
        return head, int(tail)
    return url, 115200


def heartbeat_is_from_autopilot(msg: Any) -> bool:
    """True when a HEARTBEAT comes from a flight controller (MAVProxy's rule).

    GCSs, companion computers, gimbals, cameras, ADS-B receivers and anything with
    ``autopilot == MAV_AUTOPILOT_INVALID`` do not count.
    """
    return bool(msg.type not in _NON_AUTOPILOT_TYPES and msg.autopilot != M.MAV_AUTOPILOT_INVALID)


def _autopilot_kind(autopilot: int) -> str:
    if autopilot == M.MAV_AUTOPILOT_PX4:
        return "px4"
    if autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return "ardupilot"
    return "generic"


def mode_name_from_heartbeat(msg: Any) -> str:
    """Flight mode name of an autopilot HEARTBEAT, in the agent's vocabulary.

    PX4 AUTO sub-modes become ``"HOLD"`` (AUTO.LOITER), ``"TAKEOFF"``, ``"LAND"``, ``"RTL"``,
    ``"MISSION"``…; PX4 main modes keep their names (``"MANUAL"``, ``"POSCTL"``, ``"OFFBOARD"``).
    ArduPilot modes use pymavlink's table (LOITER -> HOLD, AUTO -> MISSION). Without the
    custom-mode flag the result is ``"UNKNOWN"``.
    """
    if not msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return "UNKNOWN"
    kind = _autopilot_kind(msg.autopilot)
    if kind == "px4":
        main = (msg.custom_mode >> 16) & 0xFF
        sub = (msg.custom_mode >> 24) & 0xFF
        if main == PX4_MAIN_MODES["AUTO"]:
            return _PX4_AUTO_TO_NAME.get(sub, f"AUTO.{sub}")
        return _PX4_MAIN_TO_NAME.get(main, f"MODE{main}")
    if kind == "ardupilot":
        mapping = mavutil.mode_mapping_bynumber(msg.type) or {}
        name = str(mapping.get(msg.custom_mode, f"MODE{msg.custom_mode}"))
        return _ARDU_NORMALISE.get(name, name)
    return f"MODE{msg.custom_mode}"


@dataclass(frozen=True)
class VehicleState:
    """Latest telemetry snapshot of the vehicle.

    Positions are WGS84 (``lat_deg``/``lon_deg``), altitudes in metres above home (``alt_rel_m``)
    and above mean sea level (``alt_amsl_m``); velocities NED in m/s; heading in degrees from
    north, clockwise. ``last_heartbeat_age_s`` is the age of the last *autopilot* heartbeat when
    the snapshot was taken.

    Mission progress (None until the autopilot reports it): ``mission_seq`` is the current item
    and ``mission_count`` the number of items (MISSION_CURRENT), ``mission_state`` the MISSION_STATE
    name without its prefix (``"ACTIVE"``, ``"PAUSED"``, ``"COMPLETE"``…), ``last_item_reached``
    the item of the last MISSION_ITEM_REACHED. Items count from 0 = the first real item (ArduPilot's
    home item excluded).
    """

    lat_deg: float
    lon_deg: float
    alt_rel_m: float
    alt_amsl_m: float
    vn_mps: float
    ve_mps: float
    vd_mps: float
    heading_deg: float
    armed: bool
    mode: str
    landed: bool
    battery_pct: float
    battery_v: float
    system_id: int
    autopilot: str
    last_heartbeat_age_s: float
    mission_seq: int | None = None
    mission_count: int | None = None
    mission_state: str | None = None
    last_item_reached: int | None = None


class _Pending:
    """One in-flight COMMAND_LONG waiting for its COMMAND_ACK."""

    __slots__ = ("command", "event", "in_progress", "result")

    def __init__(self, command: int) -> None:
        self.command = command
        self.event = threading.Event()
        self.result: int | None = None
        self.in_progress = False


class Autopilot:
    """Thread-safe MAVLink 2 client of one autopilot.

    Parameters
    ----------
    url : str
        pymavlink connection string, e.g. ``"udpin:127.0.0.1:14540"``.
    source_system : int
        Our MAVLink system id (245 is the usual companion/agent id, not a GCS's 255).
    heartbeat_timeout_s : float
        The link counts as lost when no autopilot heartbeat arrived for this long.
    source_component : int
        Our component id (MAV_COMP_ID_ONBOARD_COMPUTER by default).
    target_system : int or None
        Accept only this autopilot system id; ``None`` locks onto the first autopilot heard.
    mission_retry_interval_s, mission_max_retries : float, int
        Mission-protocol waits: re-send after this long without an answer, give up after this many
        silent waits in a row (:class:`agents.uav.mission.MissionClient`).
    """

    def __init__(
        self,
        url: str,
        *,
        source_system: int = 245,
        heartbeat_timeout_s: float = 3.0,
        source_component: int = M.MAV_COMP_ID_ONBOARD_COMPUTER,
        target_system: int | None = None,
        mission_retry_interval_s: float = 0.5,
        mission_max_retries: int = 5,
    ) -> None:
        if heartbeat_timeout_s <= 0:
            raise ValueError(f"heartbeat_timeout_s must be > 0, got {heartbeat_timeout_s}")
        self.url = url
        self.source_system = int(source_system)
        self.source_component = int(source_component)
        self.heartbeat_timeout_s = float(heartbeat_timeout_s)
        self._wanted_system = target_system
        self._conn: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.RLock()          # guards telemetry fields and the pending table
        self._write_lock = threading.Lock()     # serialises writes on the link
        self._cmd_locks: dict[int, threading.Lock] = {}
        self._pending: dict[int, _Pending] = {}
        self._callbacks: list[Callable[[VehicleState], None]] = []
        self._target_system = 0
        self._target_component = 0
        self._last_hb_mono: float | None = None
        self._f: dict[str, Any] = {
            "lat_deg": math.nan, "lon_deg": math.nan, "alt_rel_m": math.nan, "alt_amsl_m": math.nan,
            "vn_mps": 0.0, "ve_mps": 0.0, "vd_mps": 0.0, "heading_deg": math.nan,
            "armed": False, "mode": "UNKNOWN", "landed": True, "battery_pct": math.nan,
            "battery_v": math.nan, "autopilot": "generic",
            "mission_seq": None, "mission_count": None, "mission_state": None, "last_item_reached": None,
        }
        self._home_amsl_m: float | None = None
        self._home_known = threading.Event()  # home AMSL altitude known (HOME_POSITION or position)
        self._extended_landed_seen = False
        self._last_own_hb = 0.0
        self._mission_callbacks: list[Callable[[MissionEvent], None]] = []
        self._mission = MissionClient(
            self._send_to_target, self.command_long, lambda t: self.arm(timeout_s=t),
            lambda: bool(self._f["armed"]), lambda: str(self._f["autopilot"]),
            retry_interval_s=mission_retry_interval_s, max_retries=mission_max_retries)

    # ------------------------------------------------------------------ lifecycle
    def connect(self, timeout_s: float = 10.0) -> None:
        """Open the link, wait for an autopilot heartbeat and start the reader thread.

        Raises
        ------
        AutopilotTimeout
            No autopilot heartbeat within ``timeout_s`` (the link is closed again).
        """
        if self._thread is not None:
            return
        device, baud = serial_device(self.url)
        conn = mavutil.mavlink_connection(
            device, baud=baud, source_system=self.source_system, source_component=self.source_component
        )
        # Speak MAVLink 2 from the first byte, without touching pymavlink's process-wide dialect.
        conn.mav = mavlink2.MAVLink(conn, srcSystem=self.source_system, srcComponent=self.source_component)
        conn.mav.robust_parsing = True
        conn.WIRE_PROTOCOL_VERSION = "2.0"
        conn.first_byte = False
        self._conn = conn
        deadline = time.monotonic() + timeout_s
        try:
            while True:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise AutopilotTimeout(self.url, timeout_s)
                self._send_own_heartbeat_if_due()
                msg = conn.recv_match(blocking=True, timeout=min(remaining, 0.2))
                if msg is None:
                    continue
                if self._is_wanted_autopilot_heartbeat(msg):
                    self._target_system = msg.get_srcSystem()
                    self._target_component = msg.get_srcComponent()
                    self._handle(msg)
                    break
        except BaseException:
            self._conn = None
            with contextlib.suppress(Exception):
                conn.close()
            raise
        self._stop.clear()
        self._mission.reopen()
        self._thread = threading.Thread(target=self._reader, name=f"autopilot-reader-{self.url}", daemon=True)
        self._thread.start()
        self._request_streams()

    def close(self) -> None:
        """Stop the reader thread (joined) and close the link; a running mission transaction raises
        :class:`NotConnected`. Idempotent."""
        self._stop.set()
        self._mission.close()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(timeout=5.0)
        conn, self._conn = self._conn, None
        if conn is not None:
            with contextlib.suppress(Exception):
                conn.close()
        with self._lock:
            for pending in self._pending.values():
                pending.event.set()

    def __enter__(self) -> Autopilot:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ telemetry
    @property
    def link_ok(self) -> bool:
        """True when an autopilot heartbeat was received within ``heartbeat_timeout_s``."""
        with self._lock:
            last = self._last_hb_mono
        return last is not None and self._conn is not None and (
            time.monotonic() - last) < self.heartbeat_timeout_s

    @property
    def system_id(self) -> int:
        """MAVLink system id of the autopilot (0 before connect)."""
        return self._target_system

    def state(self) -> VehicleState:
        """Latest snapshot of the vehicle.

        Raises
        ------
        NotConnected
            Before ``connect()`` succeeded or after ``close()``.
        """
        if self._conn is None or self._thread is None:
            raise NotConnected(f"autopilot client on {self.url!r} is not connected")
        with self._lock:
            return self._snapshot_locked()

    def on_state(self, callback: Callable[[VehicleState], None]) -> None:
        """Register ``callback(state)``, called from the reader thread after each telemetry update.

        Keep it short; exceptions it raises are logged and swallowed so the link keeps running.
        """
        with self._lock:
            self._callbacks.append(callback)

    def on_mission(self, callback: Callable[[MissionEvent], None]) -> None:
        """Register ``callback(event)`` for mission progress, called from the reader thread.

        ``event.kind`` is ``"current"`` when MISSION_CURRENT's (seq, total, state) changed and
        ``"item_reached"`` on each MISSION_ITEM_REACHED. Exceptions are logged and swallowed.
        """
        with self._lock:
            self._mission_callbacks.append(callback)

    # ------------------------------------------------------------------ commands
    def command_long(
        self, command: int, params: Sequence[float], timeout_s: float = 3.0, *, check: bool = False
    ) -> int:
        """Send COMMAND_LONG and wait for the matching COMMAND_ACK.

        Retransmits up to twice inside ``timeout_s`` (``confirmation`` 1, 2); an
        ``MAV_RESULT_IN_PROGRESS`` ack stops retransmission and keeps waiting for the final ack.

        Parameters
        ----------
        command : int
            MAV_CMD id.
        params : sequence of float
            Up to 7 parameters; missing ones are sent as 0.
        timeout_s : float
            Total wait in seconds.
        check : bool
            Raise :class:`CommandRejected` unless the result is MAV_RESULT_ACCEPTED.

        Returns
        -------
        int
            The MAV_RESULT of the ack.

        Raises
        ------
        NotConnected, CommandTimeout, CommandRejected (only with ``check=True``)
        """
        if self._conn is None or self._thread is None:
            raise NotConnected(f"autopilot client on {self.url!r} is not connected")
        if len(params) > 7:
            raise ValueError(f"COMMAND_LONG takes at most 7 params, got {len(params)}")
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        with self._lock:
            cmd_lock = self._cmd_locks.setdefault(int(command), threading.Lock())
        # one in-flight command per id: acks carry only the command id
        if not cmd_lock.acquire(timeout=timeout_s):
            raise CommandTimeout(command, timeout_s)
        try:
            pending = _Pending(int(command))
            with self._lock:
                self._pending[int(command)] = pending
            deadline = time.monotonic() + timeout_s
            resend_interval_s = timeout_s / 3.0
            confirmation = 0
            while True:
                if not pending.in_progress and confirmation < 3:
                    self._send(functools.partial(self._send_command_long, int(command), confirmation, p))
                    confirmation += 1
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise CommandTimeout(command, timeout_s)
                if pending.event.wait(min(resend_interval_s, remaining)):
                    if pending.result is None:  # woken by close()
                        raise NotConnected("link closed while waiting for COMMAND_ACK")
                    break
            result = pending.result
        finally:
            with self._lock:
                if self._pending.get(int(command)) is pending:
                    del self._pending[int(command)]
            cmd_lock.release()
        if check and result != M.MAV_RESULT_ACCEPTED:
            raise CommandRejected(command, _result_name(result))
        return result

    def arm(self, timeout_s: float = 3.0) -> None:
        """Arm the motors (MAV_CMD_COMPONENT_ARM_DISARM, param1 = 1)."""
        self.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, [1.0], timeout_s, check=True)

    def disarm(self, timeout_s: float = 3.0) -> None:
        """Disarm the motors (MAV_CMD_COMPONENT_ARM_DISARM, param1 = 0); autopilots refuse it in the air."""
        self.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, [0.0], timeout_s, check=True)

    def takeoff(self, altitude_m: float, timeout_s: float = 3.0) -> None:
        """Take off and climb to ``altitude_m`` above home (MAV_CMD_NAV_TAKEOFF).

        PX4 reads param7 as AMSL, so the home altitude is added for PX4; ArduPilot and generic
        autopilots get the relative altitude. Latitude/longitude/yaw are NaN (= current).
        """
        if not math.isfinite(altitude_m) or altitude_m <= 0:
            raise ValueError(f"altitude_m must be a positive number, got {altitude_m}")
        alt_param = float(altitude_m)
        # PX4 needs home's AMSL altitude: right after connect it may not have arrived yet
        if self._f["autopilot"] == "px4" and not self._home_known.wait(timeout_s):
            raise CommandRejected(M.MAV_CMD_NAV_TAKEOFF, "NO_HOME_ALTITUDE_YET")
        with self._lock:
            kind = self._f["autopilot"]
            home = self._home_amsl_m
            if home is None and math.isfinite(self._f["alt_amsl_m"]) and math.isfinite(self._f["alt_rel_m"]):
                home = self._f["alt_amsl_m"] - self._f["alt_rel_m"]
        if kind == "px4":
            if home is None:
                raise CommandRejected(M.MAV_CMD_NAV_TAKEOFF, "NO_HOME_ALTITUDE_YET")
            alt_param += home
        nan = math.nan
        self.command_long(M.MAV_CMD_NAV_TAKEOFF, [nan, 0.0, 0.0, nan, nan, nan, alt_param], timeout_s,
                          check=True)

    def land(self, timeout_s: float = 3.0) -> None:
        """Land where the vehicle is (MAV_CMD_NAV_LAND with NaN position = current)."""
        nan = math.nan
        self.command_long(M.MAV_CMD_NAV_LAND, [0.0, 0.0, 0.0, nan, nan, nan, nan], timeout_s, check=True)

    def hold(self, timeout_s: float = 3.0) -> None:
        """Hold position (PX4 AUTO.LOITER, ArduPilot LOITER, else MAV_CMD_NAV_LOITER_UNLIM)."""
        with self._lock:
            kind = self._f["autopilot"]
        flag = float(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        if kind == "px4":
            params = [flag, float(PX4_MAIN_MODES["AUTO"]), float(PX4_AUTO_SUB_MODES["LOITER"])]
            self.command_long(M.MAV_CMD_DO_SET_MODE, params, timeout_s, check=True)
        elif kind == "ardupilot":
            self.command_long(M.MAV_CMD_DO_SET_MODE, [flag, 5.0], timeout_s, check=True)  # copter LOITER
        else:
            nan = math.nan
            self.command_long(M.MAV_CMD_NAV_LOITER_UNLIM, [0.0, 0.0, 0.0, nan, nan, nan, nan], timeout_s,
                              check=True)

    def return_to_launch(self, timeout_s: float = 3.0) -> None:
        """Return home and land (MAV_CMD_NAV_RETURN_TO_LAUNCH)."""
        self.command_long(M.MAV_CMD_NAV_RETURN_TO_LAUNCH, [], timeout_s, check=True)

    def set_message_interval(self, message_id: int, interval_s: float, timeout_s: float = 3.0) -> None:
        """Ask for ``message_id`` every ``interval_s`` seconds (MAV_CMD_SET_MESSAGE_INTERVAL)."""
        interval_us = -1.0 if interval_s < 0 else interval_s * 1e6
        self.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, [float(message_id), interval_us], timeout_s,
                          check=True)

    # ------------------------------------------------------------------ missions
    def upload_mission(self, items: Sequence[MissionItem], timeout_s: float = 30.0, *,
                       mission_type: int = M.MAV_MISSION_TYPE_MISSION) -> None:
        """Replace the vehicle's mission with ``items`` (MISSION_COUNT / MISSION_REQUEST_INT / MISSION_ACK).

        A vehicle flying the old mission usually stops (PX4 holds); call :meth:`set_mission_current`
        and :meth:`start_mission` to go on. Raises :class:`MissionRejected`, :class:`MissionTimeout`,
        ``ValueError`` (an item fails :meth:`MissionItem.check`), :class:`NotConnected`.
        ``mission_type`` 1 / 2 uploads a geofence / rally points instead (MAV_MISSION_TYPE).
        """
        self._require_connected()
        self._mission.upload(items, timeout_s, mission_type=mission_type)
        with self._lock:
            self._f["last_item_reached"] = None  # it was an item of the old mission

    def download_mission(self, timeout_s: float = 30.0, *,
                         mission_type: int = M.MAV_MISSION_TYPE_MISSION) -> list[MissionItem]:
        """The vehicle's current mission (MISSION_REQUEST_LIST / MISSION_REQUEST_INT / MISSION_ACK)."""
        self._require_connected()
        return self._mission.download(timeout_s, mission_type=mission_type)

    def clear_mission(self, timeout_s: float = 5.0, *,
                      mission_type: int = M.MAV_MISSION_TYPE_MISSION) -> None:
        """Delete the vehicle's mission (MISSION_CLEAR_ALL; ``mission_type`` 255 = every type)."""
        self._require_connected()
        self._mission.clear(timeout_s, mission_type=mission_type)
        with self._lock:
            self._f["last_item_reached"] = None

    def set_mission_current(self, seq: int, timeout_s: float = 3.0) -> None:
        """Make item ``seq`` current (MAV_CMD_DO_SET_MISSION_CURRENT, else MISSION_SET_CURRENT)."""
        self._require_connected()
        self._mission.set_current(seq, timeout_s)

    def start_mission(self, first_item: int = 0, last_item: int = -1, timeout_s: float = 3.0) -> None:
        """Arm if disarmed, then fly the mission from ``first_item`` (MAV_CMD_MISSION_START)."""
        self._require_connected()
        self._mission.start(first_item, last_item, timeout_s)

    # ------------------------------------------------------------------ internals
    def _require_connected(self) -> None:
        if self._conn is None or self._thread is None:
            raise NotConnected(f"autopilot client on {self.url!r} is not connected")

    def _send_to_target(self, build: Callable[[Any, int, int], object]) -> None:
        self._send(lambda: build(self._conn.mav, self._target_system, self._target_component))

    def _on_mission_message(self, msg: Any, mtype: str) -> MissionEvent | None:
        """Track MISSION_CURRENT / MISSION_ITEM_REACHED (lock held); the event to report, if any."""
        f = self._f
        off = self._mission.offset()
        if mtype == "MISSION_ITEM_REACHED":
            seq = max(int(msg.seq) - off, 0)
            f["last_item_reached"] = seq
            return MissionEvent("item_reached", seq, f["mission_count"], f["mission_state"])
        if mtype != "MISSION_CURRENT":
            return None
        state = mission_state_name(int(getattr(msg, "mission_state", 0)))
        total = int(getattr(msg, "total", 0))
        if state == "NO_MISSION" or total == 65535:
            count: int | None = 0
        elif total == 0:
            count = None  # not supported by this autopilot
        else:
            count = total
        seq = max(int(msg.seq) - off, 0)
        new = (seq, count, state)
        if new == (f["mission_seq"], f["mission_count"], f["mission_state"]):
            return None
        f["mission_seq"], f["mission_count"], f["mission_state"] = new
        return MissionEvent("current", seq, count, state)

    def _is_wanted_autopilot_heartbeat(self, msg: Any) -> bool:
        if msg.get_type() != "HEARTBEAT" or not heartbeat_is_from_autopilot(msg):
            return False
        src = msg.get_srcSystem()
        if src == self.source_system:
            return False
        if self._target_system:
            return bool(src == self._target_system)
        return self._wanted_system is None or src == self._wanted_system

    def _send(self, fn: Callable[[], object]) -> None:
        with self._write_lock:
            if self._conn is not None:
                try:
                    fn()
                except OSError as exc:  # link down: the heartbeat timeout reports it
                    _log.debug("send failed on %s: %s", self.url, exc)

    def _send_command_long(self, command: int, confirmation: int, p: list[float]) -> None:
        self._conn.mav.command_long_send(
            self._target_system, self._target_component, command, confirmation, *p)

    def _send_own_heartbeat_if_due(self) -> None:
        now = time.monotonic()
        if now - self._last_own_hb < 1.0 or self._conn is None:
            return
        self._last_own_hb = now
        self._send(lambda: self._conn.mav.heartbeat_send(
            M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE))

    def _request_streams(self) -> None:
        """Ask for HOME_POSITION once; a PX4-like autopilot streams the rest by default."""
        self._send(lambda: self._conn.mav.command_long_send(
            self._target_system, self._target_component, M.MAV_CMD_REQUEST_MESSAGE, 0,
            float(M.MAVLINK_MSG_ID_HOME_POSITION), 0, 0, 0, 0, 0, 0))

    def _reader(self) -> None:
        while not self._stop.is_set():
            conn = self._conn
            if conn is None:
                break
            self._send_own_heartbeat_if_due()
            try:
                msg = conn.recv_match(blocking=True, timeout=0.1)
            except (OSError, ValueError) as exc:  # socket closed under us, or garbage
                _log.debug("receive failed on %s: %s", self.url, exc)
                time.sleep(0.05)
                continue
            if msg is None:
                continue
            try:
                self._handle(msg)
            except Exception:  # a bad message must not kill the link
                _log.exception("error handling %s", msg.get_type())

    def _handle(self, msg: Any) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            return
        src = msg.get_srcSystem()
        if self._target_system and src != self._target_system:
            return
        changed = True
        mission_event: MissionEvent | None = None
        if mtype.startswith("MISSION_"):
            target = getattr(msg, "target_system", 0)
            target_comp = getattr(msg, "target_component", 0)
            if target not in (0, self.source_system) or target_comp not in (0, self.source_component):
                return
            self._mission.feed(msg)
        with self._lock:
            f = self._f
            if mtype in ("MISSION_CURRENT", "MISSION_ITEM_REACHED"):
                mission_event = self._on_mission_message(msg, mtype)
                changed = mission_event is not None
            elif mtype == "HEARTBEAT":
                if not self._is_wanted_autopilot_heartbeat(msg) or msg.get_srcComponent() != (
                        self._target_component or msg.get_srcComponent()):
                    return
                self._last_hb_mono = time.monotonic()
                f["autopilot"] = _autopilot_kind(msg.autopilot)
                f["armed"] = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
                f["mode"] = mode_name_from_heartbeat(msg)
                if not self._extended_landed_seen:
                    f["landed"] = not f["armed"]
            elif mtype == "GLOBAL_POSITION_INT":
                f["lat_deg"] = msg.lat * 1e-7
                f["lon_deg"] = msg.lon * 1e-7
                f["alt_amsl_m"] = msg.alt * 1e-3
                f["alt_rel_m"] = msg.relative_alt * 1e-3
                f["vn_mps"] = msg.vx * 1e-2
                f["ve_mps"] = msg.vy * 1e-2
                f["vd_mps"] = msg.vz * 1e-2
                self._home_known.set()
                if msg.hdg != 65535:
                    f["heading_deg"] = msg.hdg * 1e-2
            elif mtype == "SYS_STATUS":
                if msg.voltage_battery != 65535:
                    f["battery_v"] = msg.voltage_battery * 1e-3
                if msg.battery_remaining >= 0:
                    f["battery_pct"] = float(msg.battery_remaining)
            elif mtype == "BATTERY_STATUS":
                if msg.battery_remaining >= 0:
                    f["battery_pct"] = float(msg.battery_remaining)
            elif mtype == "EXTENDED_SYS_STATE":
                if msg.landed_state != M.MAV_LANDED_STATE_UNDEFINED:
                    self._extended_landed_seen = True
                    f["landed"] = msg.landed_state == M.MAV_LANDED_STATE_ON_GROUND
            elif mtype == "HOME_POSITION":
                self._home_amsl_m = msg.altitude * 1e-3
                self._home_known.set()
                changed = False
            elif mtype == "COMMAND_ACK":
                changed = False
                target = getattr(msg, "target_system", 0)
                if target not in (0, self.source_system):
                    return
                pending = self._pending.get(msg.command)
                if pending is not None:
                    if msg.result == M.MAV_RESULT_IN_PROGRESS:
                        pending.in_progress = True
                    else:
                        pending.result = int(msg.result)
                        pending.event.set()
            else:
                changed = False
            if not changed:
                return
            snapshot = self._snapshot_locked()
            callbacks = list(self._callbacks)
            mission_callbacks = list(self._mission_callbacks) if mission_event is not None else []
        for cb in callbacks:
            try:
                cb(snapshot)
            except Exception:
                _log.exception("on_state callback failed")
        if mission_event is None:
            return
        for mcb in mission_callbacks:
            try:
                mcb(mission_event)
            except Exception:
                _log.exception("on_mission callback failed")

    def _snapshot_locked(self) -> VehicleState:
        f = self._f
        age = math.inf if self._last_hb_mono is None else time.monotonic() - self._last_hb_mono
        return VehicleState(
            lat_deg=f["lat_deg"], lon_deg=f["lon_deg"], alt_rel_m=f["alt_rel_m"], alt_amsl_m=f["alt_amsl_m"],
            vn_mps=f["vn_mps"], ve_mps=f["ve_mps"], vd_mps=f["vd_mps"], heading_deg=f["heading_deg"],
            armed=f["armed"], mode=f["mode"], landed=f["landed"], battery_pct=f["battery_pct"],
            battery_v=f["battery_v"], system_id=self._target_system, autopilot=f["autopilot"],
            last_heartbeat_age_s=age, mission_seq=f["mission_seq"], mission_count=f["mission_count"],
            mission_state=f["mission_state"], last_item_reached=f["last_item_reached"],
        )


def _result_name(result: int | None) -> str:
    if result is None:
        return "NONE"
    entry = M.enums["MAV_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_RESULT_{result}"
