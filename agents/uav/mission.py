"""Client side of the MAVLink mission protocol, used by :class:`agents.uav.autopilot.Autopilot`.

Implements the ground-station half of https://mavlink.io/en/services/mission.html for a PX4 or
ArduPilot autopilot (or ``sim.uav``):

* **upload** — MISSION_COUNT, then answer every MISSION_REQUEST_INT (and the legacy float
  MISSION_REQUEST) with MISSION_ITEM_INT until MISSION_ACK. The autopilot drives the transfer and
  re-requests items it did not get; on our side each wait lasts ``retry_interval_s``: with no first
  request MISSION_COUNT is sent again, later the last item is sent again; after ``max_retries``
  silent waits in a row (or when ``timeout_s`` is spent) the upload ends in :class:`MissionTimeout`.
  A MISSION_ACK other than MAV_MISSION_ACCEPTED raises :class:`MissionRejected` with its name;
* **download** — MISSION_REQUEST_LIST, MISSION_COUNT, one MISSION_REQUEST_INT per item (re-sent
  after each silent wait), MISSION_ACK at the end (MAV_MISSION_OPERATION_CANCELLED when we give up);
* **clear** (MISSION_CLEAR_ALL -> MISSION_ACK), **set_current** (MAV_CMD_DO_SET_MISSION_CURRENT,
  falling back to MISSION_SET_CURRENT + MISSION_CURRENT for autopilots without the command) and
  **start** (arm when disarmed — PX4 starts a mission only armed — then MAV_CMD_MISSION_START).

One transaction runs at a time (a lock): the protocol has no transaction id, so two interleaved
uploads would answer each other's requests.

ArduPilot keeps its home position as mission item 0. For the mission type, :class:`MissionClient`
hides that: the items a caller passes or receives, and every ``seq`` it passes, count from the
first real item on both autopilots (an ArduPilot upload sends a placeholder item 0, which
ArduPilot replaces with home; a download drops item 0).

Example
-------
>>> item = MissionItem(command=16, lat_deg=45.0628, lon_deg=7.6624, alt_m=20.0)
>>> item.wire()[4:6]                      # x, y: degrees × 1e7 on the wire
(450628000, 76624000)
>>> item.same_on_wire(MissionItem(command=16, lat_deg=45.06280000001, lon_deg=7.6624, alt_m=20.0))
True
"""

from __future__ import annotations

import contextlib
import logging
import math
import queue
import struct
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from agents.uav.exceptions import CommandRejected, MissionRejected, MissionTimeout, NotConnected

__all__ = [
    "GLOBAL_FRAMES",
    "MISSION_FRAME",
    "MissionClient",
    "MissionEvent",
    "MissionItem",
    "first_mismatch",
    "mission_result_name",
    "mission_state_name",
]

_log = logging.getLogger(__name__)
M = mavlink2

# frames whose x / y are WGS84 latitude / longitude (× 1e7 in MISSION_ITEM_INT)
GLOBAL_FRAMES = frozenset({
    M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_INT,
    M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
})
MISSION_FRAME = M.MAV_FRAME_MISSION  # no position: x / y are param5 / param6, sent as plain integers

_TRANSACTION_TYPES = frozenset({
    "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_COUNT", "MISSION_ITEM_INT",
    "MISSION_ITEM",
})

_CLOSED = object()  # put into the inbox by close(): the waiting transaction ends at once

# build(mav, target_system, target_component) sends one message
Sender = Callable[[Callable[[Any, int, int], object]], None]


def _f32(x: float) -> float | str:
    """``x`` as the float32 the wire carries; NaN as ``"nan"`` so that tuples compare equal."""
    if math.isnan(x):
        return "nan"
    return float(struct.unpack("<f", struct.pack("<f", x))[0])


@dataclass(frozen=True)
class MissionItem:
    """One mission item (a MISSION_ITEM_INT without seq and target ids).

    ``lat_deg``/``lon_deg`` are WGS84 for the global frames (:data:`GLOBAL_FRAMES`; on the wire
    degrees × 1e7); for :data:`MISSION_FRAME` (items without a position) they are param5 / param6
    and travel as plain integers. ``alt_m`` is in metres in the frame's reference (home for
    ``frame=6``, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT; mean sea level for 0 / 5). ``param4`` is usually
    the yaw in degrees, NaN = keep the current one.

    Items decoded from an autopilot in another frame keep x / y × 1e-7 in ``lat_deg``/``lon_deg``
    (they encode back unchanged); :meth:`check` refuses to upload them.
    """

    command: int
    frame: int = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_m: float = 0.0
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = math.nan
    autocontinue: bool = True

    def check(self) -> None:
        """Raise ``ValueError`` unless this item can be uploaded.

        Refused: a command outside 0..65535, a frame other than :data:`GLOBAL_FRAMES` and
        :data:`MISSION_FRAME` (local frames are not supported by this client), a non-finite or
        out-of-WGS84 position. Params and altitude may be NaN (= "unset" to the autopilot).
        """
        if not 0 <= int(self.command) <= 65535:
            raise ValueError(f"command must be a MAV_CMD id in 0..65535, got {self.command}")
        if self.frame not in GLOBAL_FRAMES and self.frame != MISSION_FRAME:
            raise ValueError(f"frame {self.frame} is not supported: use a global frame "
                             f"{sorted(GLOBAL_FRAMES)} or MAV_FRAME_MISSION ({MISSION_FRAME})")
        if not (math.isfinite(self.lat_deg) and math.isfinite(self.lon_deg)):
            raise ValueError(f"position ({self.lat_deg}, {self.lon_deg}) must be finite")
        in_wgs84 = -90.0 <= self.lat_deg <= 90.0 and -180.0 <= self.lon_deg <= 180.0
        if self.frame in GLOBAL_FRAMES and not in_wgs84:
            raise ValueError(f"({self.lat_deg}, {self.lon_deg}) is not a WGS84 position")

    def xy_int(self) -> tuple[int, int]:
        """(x, y) as MISSION_ITEM_INT carries them."""
        if self.frame == MISSION_FRAME:
            return round(self.lat_deg), round(self.lon_deg)
        return round(self.lat_deg * 1e7), round(self.lon_deg * 1e7)

    def wire(self) -> tuple[Any, ...]:
        """(frame, command, autocontinue, params 1..4, x, y, z) exactly as MISSION_ITEM_INT carries them."""
        x, y = self.xy_int()
        return (self.frame, self.command, int(self.autocontinue), _f32(self.param1), x, y, _f32(self.alt_m),
                _f32(self.param2), _f32(self.param3), _f32(self.param4))

    def same_on_wire(self, other: MissionItem) -> bool:
        """True when both items encode to the same MISSION_ITEM_INT (NaN equals NaN)."""
        return self.wire() == other.wire()

    @classmethod
    def from_message(cls, msg: Any) -> MissionItem:
        """Decode a MISSION_ITEM_INT or a legacy float MISSION_ITEM."""
        frame = int(msg.frame)
        if msg.get_type() == "MISSION_ITEM_INT" and frame != MISSION_FRAME:
            lat, lon = msg.x * 1e-7, msg.y * 1e-7
        else:
            lat, lon = float(msg.x), float(msg.y)
        return cls(command=int(msg.command), frame=frame, lat_deg=lat, lon_deg=lon, alt_m=float(msg.z),
                   param1=float(msg.param1), param2=float(msg.param2), param3=float(msg.param3),
                   param4=float(msg.param4), autocontinue=bool(msg.autocontinue))


def first_mismatch(sent: Sequence[MissionItem], received: Sequence[MissionItem]) -> int | None:
    """Index of the first item that differs on the wire, ``len`` of the shorter list on a length
    mismatch, None when both lists encode identically.

    >>> a = [MissionItem(command=22, alt_m=20.0)]
    >>> first_mismatch(a, a), first_mismatch(a, []), first_mismatch([], [])
    (None, 0, None)
    """
    for i, (a, b) in enumerate(zip(sent, received, strict=False)):
        if not a.same_on_wire(b):
            return i
    if len(sent) != len(received):
        return min(len(sent), len(received))
    return None


def mission_result_name(result: int) -> str:
    """Name of a MAV_MISSION_RESULT (``"MAV_MISSION_NO_SPACE"``), ``"MAV_MISSION_RESULT_<n>"`` if unknown.

    >>> mission_result_name(4), mission_result_name(200)
    ('MAV_MISSION_NO_SPACE', 'MAV_MISSION_RESULT_200')
    """
    entry = M.enums["MAV_MISSION_RESULT"].get(int(result))
    if entry is None or entry.name.endswith("ENUM_END"):
        return f"MAV_MISSION_RESULT_{result}"
    return str(entry.name)


def mission_state_name(state: int) -> str | None:
    """MISSION_STATE without its prefix (``"ACTIVE"``); None for MISSION_STATE_UNKNOWN (not reported).

    >>> mission_state_name(3), mission_state_name(0)
    ('ACTIVE', None)
    """
    if state == M.MISSION_STATE_UNKNOWN:
        return None
    entry = M.enums["MISSION_STATE"].get(int(state))
    if entry is None or entry.name.endswith("ENUM_END"):
        return f"STATE_{state}"
    return str(entry.name).removeprefix("MISSION_STATE_")


@dataclass(frozen=True)
class MissionEvent:
    """A change of the autopilot's mission progress.

    ``kind`` is ``"current"`` (MISSION_CURRENT changed: ``seq`` is the current item, ``total`` the
    item count or None when not reported, ``state`` a :func:`mission_state_name`) or
    ``"item_reached"`` (MISSION_ITEM_REACHED: ``seq`` is the item reached). ``seq`` counts from the
    first real item (ArduPilot's home item 0 excluded).
    """

    kind: Literal["current", "item_reached"]
    seq: int
    total: int | None = None
    state: str | None = None


class MissionClient:
    """Mission-protocol transactions over an autopilot link (see the module docstring).

    Parameters
    ----------
    send : callable
        ``send(build)`` serialises ``build(mav, target_system, target_component)`` onto the link.
    command_long : callable
        ``command_long(command, params, timeout_s, check=...) -> MAV_RESULT`` (the Autopilot's).
    arm : callable
        ``arm(timeout_s)``, raising on rejection.
    armed : callable
        ``armed() -> bool``, from the latest heartbeat.
    autopilot_kind : callable
        ``autopilot_kind() -> "px4" | "ardupilot" | "generic"``.
    retry_interval_s : float
        How long one wait for the autopilot's next message lasts before we re-send.
    max_retries : int
        Silent waits in a row after which a transaction gives up with :class:`MissionTimeout`.
    """

    def __init__(
        self,
        send: Sender,
        command_long: Callable[..., int],
        arm: Callable[[float], None],
        armed: Callable[[], bool],
        autopilot_kind: Callable[[], str],
        *,
        retry_interval_s: float = 0.5,
        max_retries: int = 5,
    ) -> None:
        if not retry_interval_s > 0 or max_retries < 0:
            raise ValueError("retry_interval_s must be > 0 and max_retries >= 0")
        self._send = send
        self._command_long = command_long
        self._arm = arm
        self._armed = armed
        self._kind = autopilot_kind
        self.retry_interval_s = float(retry_interval_s)
        self.max_retries = int(max_retries)
        self._lock = threading.Lock()  # one transaction at a time
        self._inbox: queue.Queue[Any] | None = None
        self._current = threading.Condition()
        self._current_wire_seq: int | None = None
        self._total: int | None = None
        self._closed = threading.Event()

    def close(self) -> None:
        """End a running transaction with :class:`NotConnected` (the link is going away)."""
        self._closed.set()
        inbox = self._inbox
        if inbox is not None:
            inbox.put(_CLOSED)
        with self._current:
            self._current.notify_all()

    def reopen(self) -> None:
        """Accept transactions again after :meth:`close` (the link was connected again)."""
        self._closed.clear()

    # ------------------------------------------------------------------ receive side
    def feed(self, msg: Any) -> None:
        """Hand over a MISSION_* message from the autopilot (called by the reader thread)."""
        mtype = msg.get_type()
        if mtype == "MISSION_CURRENT":
            with self._current:
                self._current_wire_seq = int(msg.seq)
                total = int(getattr(msg, "total", 0))
                if 0 < total < 65535:
                    self._total = total
                self._current.notify_all()
            return
        inbox = self._inbox
        if inbox is not None and mtype in _TRANSACTION_TYPES:
            inbox.put(msg)

    def offset(self, mission_type: int = M.MAV_MISSION_TYPE_MISSION) -> int:
        """1 when the autopilot keeps home as mission item 0 (ArduPilot's mission type), else 0."""
        return 1 if mission_type == M.MAV_MISSION_TYPE_MISSION and self._kind() == "ardupilot" else 0

    # ------------------------------------------------------------------ transactions
    def upload(self, items: Sequence[MissionItem], timeout_s: float = 30.0, *,
               mission_type: int = M.MAV_MISSION_TYPE_MISSION) -> None:
        """Replace the autopilot's mission with ``items`` (an empty list clears it).

        Raises
        ------
        MissionRejected
            MISSION_ACK other than MAV_MISSION_ACCEPTED (``result_name`` says which).
        MissionTimeout
            The autopilot went silent for ``max_retries`` waits in a row, or ``timeout_s`` is spent.
        ValueError
            An item fails :meth:`MissionItem.check`, or ``mission_type`` is not 0..254
            (MAV_MISSION_TYPE_ALL is not uploadable).
        """
        if not 0 <= int(mission_type) < M.MAV_MISSION_TYPE_ALL:
            raise ValueError(f"mission_type must be in 0..254, got {mission_type}")
        wire_items = list(items)
        for i, item in enumerate(wire_items):
            try:
                item.check()
            except ValueError as exc:
                raise ValueError(f"mission item {i}: {exc}") from None
        if self.offset(mission_type):
            # ArduPilot overwrites item 0 with home: any placeholder will do
            wire_items.insert(0, MissionItem(command=M.MAV_CMD_NAV_WAYPOINT, frame=M.MAV_FRAME_GLOBAL))
        n = len(wire_items)

        def send_count(mav: Any, ts: int, tc: int) -> None:
            mav.mission_count_send(ts, tc, n, mission_type)

        with self._transaction("upload", timeout_s) as inbox:
            deadline = time.monotonic() + timeout_s
            self._send(send_count)
            last_sent: int | None = None
            highest = -1
            silent = 0
            while True:
                msg = self._next(inbox, deadline)
                if msg is None:
                    stage = ("the first MISSION_REQUEST" if last_sent is None
                             else f"MISSION_REQUEST / MISSION_ACK after item {last_sent}")
                    silent = self._silent(silent, "upload", stage, deadline, timeout_s)
                    if last_sent is None:
                        self._send(send_count)
                    else:
                        self._send_item(wire_items[last_sent], last_sent, mission_type)
                    continue
                if int(getattr(msg, "mission_type", 0)) != mission_type:
                    continue
                mtype = msg.get_type()
                if mtype == "MISSION_ACK":
                    if msg.type != M.MAV_MISSION_ACCEPTED:
                        raise MissionRejected("upload", mission_result_name(msg.type))
                    if highest == n - 1:
                        return
                    _log.debug("ignoring an early MISSION_ACK (a previous transaction's?)")
                elif mtype in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                    seq = int(msg.seq)
                    if not 0 <= seq < n:
                        _log.warning("autopilot requested item %d of a %d-item upload", seq, n)
                        continue
                    self._send_item(wire_items[seq], seq, mission_type)
                    last_sent = seq
                    if seq > highest:
                        highest, silent = seq, 0

    def download(self, timeout_s: float = 30.0, *,
                 mission_type: int = M.MAV_MISSION_TYPE_MISSION) -> list[MissionItem]:
        """Read the autopilot's mission (ArduPilot's home item 0 left out).

        Raises
        ------
        MissionRejected
            The autopilot answered with a MISSION_ACK error (e.g. MAV_MISSION_UNSUPPORTED).
        MissionTimeout
            Silent for ``max_retries`` waits in a row, or ``timeout_s`` spent (we then send
            MISSION_ACK MAV_MISSION_OPERATION_CANCELLED).
        """
        if not 0 <= int(mission_type) < M.MAV_MISSION_TYPE_ALL:
            raise ValueError(f"mission_type must be in 0..254, got {mission_type}")

        def request_list(mav: Any, ts: int, tc: int) -> None:
            mav.mission_request_list_send(ts, tc, mission_type)

        def request(seq: int) -> None:
            self._send(lambda mav, ts, tc: mav.mission_request_int_send(ts, tc, seq, mission_type))

        def ack(result: int) -> None:
            self._send(lambda mav, ts, tc: mav.mission_ack_send(ts, tc, result, mission_type))

        with self._transaction("download", timeout_s) as inbox:
            deadline = time.monotonic() + timeout_s
            self._send(request_list)
            count: int | None = None
            items: list[MissionItem] = []
            silent = 0
            while True:
                msg = self._next(inbox, deadline)
                if msg is None:
                    stage = "MISSION_COUNT" if count is None else f"MISSION_ITEM_INT {len(items)}"
                    try:
                        silent = self._silent(silent, "download", stage, deadline, timeout_s)
                    except MissionTimeout:
                        if count is not None:
                            ack(M.MAV_MISSION_OPERATION_CANCELLED)
                        raise
                    if count is None:
                        self._send(request_list)
                    else:
                        request(len(items))
                    continue
                if int(getattr(msg, "mission_type", 0)) != mission_type:
                    continue
                mtype = msg.get_type()
                if mtype == "MISSION_COUNT":
                    if count is None:
                        count, silent = int(msg.count), 0
                        if count == 0:
                            ack(M.MAV_MISSION_ACCEPTED)
                            return []
                        request(0)
                elif mtype in ("MISSION_ITEM_INT", "MISSION_ITEM"):
                    if count is None or int(msg.seq) != len(items):
                        continue  # a duplicate answer to a re-sent request
                    items.append(MissionItem.from_message(msg))
                    silent = 0
                    if len(items) == count:
                        ack(M.MAV_MISSION_ACCEPTED)
                        return items[self.offset(mission_type):]
                    request(len(items))
                elif mtype == "MISSION_ACK" and msg.type != M.MAV_MISSION_ACCEPTED:
                    raise MissionRejected("download", mission_result_name(msg.type))

    def clear(self, timeout_s: float = 5.0, *, mission_type: int = M.MAV_MISSION_TYPE_MISSION) -> None:
        """Delete the autopilot's mission (MISSION_CLEAR_ALL; ``mission_type`` 255 clears all types).

        Raises
        ------
        MissionRejected, MissionTimeout
        """

        def send_clear(mav: Any, ts: int, tc: int) -> None:
            mav.mission_clear_all_send(ts, tc, mission_type)

        with self._transaction("clear", timeout_s) as inbox:
            deadline = time.monotonic() + timeout_s
            self._send(send_clear)
            silent = 0
            while True:
                msg = self._next(inbox, deadline)
                if msg is None:
                    silent = self._silent(silent, "clear", "MISSION_ACK", deadline, timeout_s)
                    self._send(send_clear)
                    continue
                if msg.get_type() != "MISSION_ACK" or int(getattr(msg, "mission_type", 0)) != mission_type:
                    continue
                if msg.type != M.MAV_MISSION_ACCEPTED:
                    raise MissionRejected("clear", mission_result_name(msg.type))
                return

    def set_current(self, seq: int, timeout_s: float = 3.0) -> None:
        """Make item ``seq`` (0-based) the current one; a running mission flies on to it.

        MAV_CMD_DO_SET_MISSION_CURRENT first; when the autopilot answers MAV_RESULT_UNSUPPORTED,
        MISSION_SET_CURRENT (re-sent each ``retry_interval_s``) until MISSION_CURRENT reports ``seq``.

        Raises
        ------
        CommandRejected
            The command was answered with an error other than UNSUPPORTED (e.g. no such item).
        CommandTimeout, MissionTimeout
        """
        if seq < 0:
            raise ValueError(f"seq must be >= 0, got {seq}")
        wire_seq = int(seq) + self.offset()
        with self._transaction("set_current", timeout_s):
            deadline = time.monotonic() + timeout_s
            cmd = M.MAV_CMD_DO_SET_MISSION_CURRENT
            result = self._command_long(cmd, [float(wire_seq)], timeout_s)
            if result == M.MAV_RESULT_ACCEPTED:
                return
            if result != M.MAV_RESULT_UNSUPPORTED:
                raise CommandRejected(cmd, _mav_result_name(result))
            while True:
                self._send(lambda mav, ts, tc: mav.mission_set_current_send(ts, tc, wire_seq))
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise MissionTimeout("set_current", f"MISSION_CURRENT with seq {seq}", timeout_s)
                with self._current:
                    if self._current.wait_for(
                            lambda: self._current_wire_seq == wire_seq or self._closed.is_set(),
                            timeout=min(self.retry_interval_s, remaining)):
                        if self._closed.is_set():
                            raise NotConnected("link closed during a mission transaction")
                        return

    def start(self, first_item: int = 0, last_item: int = -1, timeout_s: float = 3.0) -> None:
        """Fly the stored mission from ``first_item`` (MAV_CMD_MISSION_START), arming first when disarmed.

        ``last_item`` -1 means to the end (sent as the last item of the known mission; PX4 and
        ArduPilot ignore param2 anyway).

        Raises
        ------
        CommandRejected, CommandTimeout
            From arming or from MAV_CMD_MISSION_START.
        """
        if first_item < 0 or (last_item >= 0 and last_item < first_item):
            raise ValueError(f"need 0 <= first_item <= last_item (or last_item -1), got {first_item}, "
                             f"{last_item}")
        off = self.offset()
        with self._transaction("start", timeout_s):
            if not self._armed():
                self._arm(timeout_s)
            if last_item >= 0:
                last = last_item + off
            else:
                with self._current:
                    total = self._total
                last = max(first_item + off, total - 1 + off) if total else first_item + off
            self._command_long(M.MAV_CMD_MISSION_START, [float(first_item + off), float(last)], timeout_s,
                               check=True)

    # ------------------------------------------------------------------ internals
    @contextlib.contextmanager
    def _transaction(self, operation: str, timeout_s: float) -> Iterator[queue.Queue[Any]]:
        if not self._lock.acquire(timeout=max(timeout_s, 0.0)):
            raise MissionTimeout(operation, "the end of another mission transaction", timeout_s)
        inbox: queue.Queue[Any] = queue.Queue()
        self._inbox = inbox
        try:
            if self._closed.is_set():
                raise NotConnected(f"link closed: mission {operation} not started")
            yield inbox
        finally:
            self._inbox = None
            self._lock.release()

    def _next(self, inbox: queue.Queue[Any], deadline: float) -> Any:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return None
        try:
            msg = inbox.get(timeout=min(self.retry_interval_s, remaining))
        except queue.Empty:
            return None
        if msg is _CLOSED:
            raise NotConnected("link closed during a mission transaction")
        return msg

    def _silent(self, silent: int, operation: str, stage: str, deadline: float, timeout_s: float) -> int:
        """Count one silent wait; raise :class:`MissionTimeout` when retries or time are used up."""
        if time.monotonic() >= deadline:
            raise MissionTimeout(operation, stage, timeout_s)
        silent += 1
        if silent > self.max_retries:
            raise MissionTimeout(operation, stage, self.retry_interval_s * silent)
        _log.debug("mission %s: no %s, retry %d", operation, stage, silent)
        return silent

    def _send_item(self, item: MissionItem, seq: int, mission_type: int) -> None:
        x, y = item.xy_int()

        def build(mav: Any, ts: int, tc: int) -> None:
            mav.mission_item_int_send(ts, tc, seq, item.frame, item.command, 1 if seq == 0 else 0,
                                      int(item.autocontinue), item.param1, item.param2, item.param3,
                                      item.param4, x, y, item.alt_m, mission_type)

        self._send(build)


def _mav_result_name(result: int) -> str:
    entry = M.enums["MAV_RESULT"].get(int(result))
    return str(entry.name) if entry is not None else f"MAV_RESULT_{result}"
