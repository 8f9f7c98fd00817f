"""The on-board UAS agent: bridges a MAVLink autopilot to the cloud over Zenoh.

It publishes the vehicle's telemetry (with its own view of the link), turns cloud commands into MAVLink
commands that wait for their COMMAND_ACK, and runs the contingency of :mod:`agents.uav.contingency`
when the cloud is lost (the on-board half of the connection diagnostic, thesis §2.2.2).

Missions (thesis Ch. 2/5) arrive as ``mission_upload`` / ``mission_download`` / ``mission_clear`` /
``mission_set_current`` / ``mission_start`` and run through the MAVLink mission protocol
(:mod:`agents.uav.mission`); progress goes out as ``mission.current`` / ``mission.item_reached``
events and in the telemetry (``mission_seq``, ``mission_count``, ``mission_state``).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol, TypeGuard

from pydantic import ValidationError

from agents.common import AgentLink, AgentLinkConfig
from agents.uav.contingency import ContingencyAction, ContingencyPolicy, ContingencyTracker
from agents.uav.exceptions import CommandRejected, CommandTimeout, MissionRejected, MissionTimeout
from agents.uav.mission import MissionEvent, MissionItem, first_mismatch
from protocol import (
    MAX_MISSION_ITEMS,
    CommandAck,
    CommandRequest,
    CommandResult,
    LinkState,
    MissionItemSpec,
    UavCommand,
    UavTelemetry,
)

log = logging.getLogger(__name__)


class AutopilotPort(Protocol):
    """What the agent needs of an autopilot (``agents.uav.autopilot.Autopilot`` implements it)."""

    @property
    def link_ok(self) -> bool: ...
    def state(self) -> Any: ...
    def arm(self, timeout_s: float = 3.0) -> None: ...
    def disarm(self, timeout_s: float = 3.0) -> None: ...
    def takeoff(self, altitude_m: float, timeout_s: float = 3.0) -> None: ...
    def land(self, timeout_s: float = 3.0) -> None: ...
    def hold(self, timeout_s: float = 3.0) -> None: ...
    def return_to_launch(self, timeout_s: float = 3.0) -> None: ...
    def upload_mission(self, items: Sequence[MissionItem], timeout_s: float = 30.0) -> None: ...
    def download_mission(self, timeout_s: float = 30.0) -> list[MissionItem]: ...
    def clear_mission(self, timeout_s: float = 5.0) -> None: ...
    def set_mission_current(self, seq: int, timeout_s: float = 3.0) -> None: ...
    def start_mission(self, first_item: int = 0, last_item: int = -1, timeout_s: float = 3.0) -> None: ...
    def on_mission(self, callback: Callable[[MissionEvent], None]) -> None: ...


MAX_TAKEOFF_ALTITUDE_M = 500.0
COMMAND_TIMEOUT_CAP_S = 10.0  # the longest an agent waits for the autopilot on a simple command
# A mission transfer costs one round trip per item (request -> item), plus retries on a lossy radio:
# uploads get COMMAND_TIMEOUT_CAP_S + MISSION_TIME_PER_ITEM_S per item, twice that per item when the
# upload is verified by a download; never more than the request's own timeout_s (the cloud's query
# gives up then). Downloads, whose size is unknown beforehand, get the request's timeout_s.
MISSION_TIME_PER_ITEM_S = 0.25
_MISSION_COMMANDS = frozenset({
    UavCommand.MISSION_UPLOAD, UavCommand.MISSION_DOWNLOAD, UavCommand.MISSION_CLEAR,
    UavCommand.MISSION_SET_CURRENT, UavCommand.MISSION_START,
})
_MISSION_PARAMS: dict[UavCommand, frozenset[str]] = {
    UavCommand.MISSION_UPLOAD: frozenset({"items", "verify"}),
    UavCommand.MISSION_DOWNLOAD: frozenset(),
    UavCommand.MISSION_CLEAR: frozenset(),
    UavCommand.MISSION_SET_CURRENT: frozenset({"seq"}),
    UavCommand.MISSION_START: frozenset({"first_item"}),
}


def mission_upload_timeout_s(n_items: int, verify: bool, requested_s: float) -> float:
    """Time budget of a mission upload of ``n_items`` items (see :data:`MISSION_TIME_PER_ITEM_S`).

    >>> mission_upload_timeout_s(4, True, 60.0)
    12.0
    >>> mission_upload_timeout_s(2000, True, 60.0)
    60.0
    """
    per_item = MISSION_TIME_PER_ITEM_S * (2 if verify else 1)
    return min(requested_s, COMMAND_TIMEOUT_CAP_S + per_item * n_items)


def item_from_spec(spec: MissionItemSpec) -> MissionItem:
    """The MAVLink item of a cloud :class:`~protocol.MissionItemSpec` (``param4`` None -> NaN)."""
    return MissionItem(
        command=spec.command, frame=spec.frame, lat_deg=spec.lat_deg, lon_deg=spec.lon_deg, alt_m=spec.alt_m,
        param1=spec.param1, param2=spec.param2, param3=spec.param3,
        param4=math.nan if spec.param4 is None else spec.param4, autocontinue=spec.autocontinue,
    )


def spec_dict(item: MissionItem) -> dict[str, Any]:
    """A downloaded item as a :class:`~protocol.MissionItemSpec` dict; NaN values become None.

    Items a MissionItemSpec cannot hold (NaN param1..3 or altitude, a position outside WGS84) keep
    the same keys with None for NaN, so the cloud can still show them.
    """

    def num(x: float) -> float | None:
        return None if math.isnan(x) else x

    raw: dict[str, Any] = {
        "command": item.command, "frame": item.frame, "lat_deg": item.lat_deg, "lon_deg": item.lon_deg,
        "alt_m": num(item.alt_m), "param1": num(item.param1), "param2": num(item.param2),
        "param3": num(item.param3), "param4": num(item.param4), "autocontinue": item.autocontinue,
    }
    try:
        return MissionItemSpec.model_validate(raw).model_dump()
    except ValidationError:
        return raw


class UavAgent:
    """One drone's agent: telemetry out, commands in, contingency on loss of the cloud."""

    def __init__(
        self,
        vehicle_id: str,
        autopilot: AutopilotPort,
        link_config: AgentLinkConfig,
        contingency: ContingencyPolicy,
        telemetry_rate_hz: float = 10.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.vehicle_id = vehicle_id
        self.autopilot = autopilot
        self.telemetry_period_s = 1.0 / telemetry_rate_hz
        self._clock = clock
        self._contingency = ContingencyTracker(contingency)
        self._contingency_lock = threading.Lock()
        self.link = AgentLink(
            link_config, on_command=self.handle_command, on_link_change=self._on_link_change, clock=clock
        )
        autopilot.on_mission(self._on_mission_event)

    # ---------------------------------------------------------------- commands
    def handle_command(self, request: CommandRequest) -> CommandAck:
        """Run one cloud command on the autopilot and say how it went."""

        def ack(result: CommandResult, message: str = "", data: dict[str, Any] | None = None) -> CommandAck:
            return CommandAck(
                command_id=request.command_id, result=result, message=message, t_unix_s=time.time(),
                data=data or {},
            )

        try:
            name = UavCommand(request.name)
        except ValueError:
            return ack(
                CommandResult.UNSUPPORTED,
                f"unknown command {request.name!r}; known: {[c.value for c in UavCommand]}",
            )
        if name in _MISSION_COMMANDS:
            return self._mission_command(name, request, ack)
        timeout = min(request.timeout_s, COMMAND_TIMEOUT_CAP_S)
        ap = self.autopilot
        try:
            if name is UavCommand.TAKEOFF:
                alt = request.params.get("altitude_m")
                if (
                    not isinstance(alt, int | float)
                    or isinstance(alt, bool)
                    or not 0 < alt <= MAX_TAKEOFF_ALTITUDE_M
                ):
                    return ack(
                        CommandResult.INVALID,
                        f"params.altitude_m must be a number in (0, {MAX_TAKEOFF_ALTITUDE_M}]",
                    )
                ap.takeoff(float(alt), timeout_s=timeout)
            elif name is UavCommand.ARM:
                ap.arm(timeout_s=timeout)
            elif name is UavCommand.DISARM:
                ap.disarm(timeout_s=timeout)
            elif name is UavCommand.LAND:
                ap.land(timeout_s=timeout)
            elif name is UavCommand.HOLD:
                ap.hold(timeout_s=timeout)
            elif name is UavCommand.RETURN:
                ap.return_to_launch(timeout_s=timeout)
        except CommandRejected as exc:
            return ack(CommandResult.REJECTED, str(exc))
        except CommandTimeout as exc:
            return ack(CommandResult.TIMEOUT, str(exc))
        with self._contingency_lock:
            self._contingency.clear()  # the operator has taken over
        log.info("command %s accepted by the autopilot", name.value)
        return ack(CommandResult.ACCEPTED, f"{name.value} acknowledged by the autopilot")

    def _mission_command(
        self, name: UavCommand, request: CommandRequest, ack: Callable[..., CommandAck]
    ) -> CommandAck:
        """Validate and run one of the five mission commands."""
        params = request.params
        unknown = sorted(set(params) - _MISSION_PARAMS[name])
        if unknown:
            return ack(CommandResult.INVALID, f"unknown params {unknown} for {name.value}; "
                                              f"known: {sorted(_MISSION_PARAMS[name])}")
        ap = self.autopilot
        timeout = min(request.timeout_s, COMMAND_TIMEOUT_CAP_S)
        data: dict[str, Any] = {}
        try:
            if name is UavCommand.MISSION_UPLOAD:
                parsed = _parse_items(params.get("items"))
                if isinstance(parsed, str):
                    return ack(CommandResult.INVALID, parsed)
                verify = params.get("verify", True)
                if not isinstance(verify, bool):
                    return ack(CommandResult.INVALID, "params.verify must be a boolean")
                budget = mission_upload_timeout_s(len(parsed), verify, request.timeout_s)
                end = self._clock() + budget
                ap.upload_mission(parsed, timeout_s=budget)
                data = {"count": len(parsed), "verified": verify}
                if verify:
                    remaining = end - self._clock()
                    if remaining <= 0:
                        return ack(CommandResult.TIMEOUT, "mission uploaded, no time left to verify it",
                                   {"count": len(parsed)})
                    back = ap.download_mission(timeout_s=remaining)
                    bad = first_mismatch(parsed, back)
                    if bad is not None:
                        return ack(CommandResult.FAILED,
                                   f"mission verification failed: item {bad} differs after the upload "
                                   f"({len(back)} items read back)",
                                   {"count": len(parsed), "mismatch_seq": bad})
            elif name is UavCommand.MISSION_DOWNLOAD:
                items = ap.download_mission(timeout_s=request.timeout_s)
                data = {"count": len(items), "items": [spec_dict(it) for it in items]}
            elif name is UavCommand.MISSION_CLEAR:
                ap.clear_mission(timeout_s=timeout)
            elif name is UavCommand.MISSION_SET_CURRENT:
                seq = params.get("seq")
                if not _is_index(seq):
                    return ack(CommandResult.INVALID, "params.seq must be an integer >= 0")
                ap.set_mission_current(int(seq), timeout_s=timeout)
                data = {"seq": int(seq)}
            elif name is UavCommand.MISSION_START:
                first = params.get("first_item", 0)
                if not _is_index(first):
                    return ack(CommandResult.INVALID, "params.first_item must be an integer >= 0")
                ap.start_mission(int(first), timeout_s=timeout)
                data = {"first_item": int(first)}
        except MissionRejected as exc:
            return ack(CommandResult.REJECTED, str(exc), {"mavlink_result": exc.result_name})
        except CommandRejected as exc:
            return ack(CommandResult.REJECTED, str(exc), {"mavlink_result": exc.result_name})
        except (MissionTimeout, CommandTimeout) as exc:
            return ack(CommandResult.TIMEOUT, str(exc))
        except ValueError as exc:  # an item the autopilot client cannot encode
            return ack(CommandResult.INVALID, str(exc))
        if name is not UavCommand.MISSION_DOWNLOAD:
            with self._contingency_lock:
                self._contingency.clear()  # the operator has taken over
        log.info("command %s accepted by the autopilot", name.value)
        return ack(CommandResult.ACCEPTED, f"{name.value} acknowledged by the autopilot", data)

    def _on_mission_event(self, event: MissionEvent) -> None:
        """Publish the autopilot's mission progress (called from the autopilot's reader thread)."""
        if event.kind == "current":
            total = "?" if event.total is None else str(event.total)
            self.link.event("mission.current", f"mission item {event.seq} of {total} ({event.state})",
                            seq=event.seq, total=event.total, state=event.state)
        else:
            self.link.event("mission.item_reached", f"mission item {event.seq} reached", seq=event.seq)

    # ------------------------------------------------------------- contingency
    def _on_link_change(self, old: LinkState, new: LinkState) -> None:
        severity = (
            "info" if new == LinkState.CONNECTED else ("warning" if new == LinkState.DEGRADED else "critical")
        )
        self.link.event(f"link.{new.value}", f"cloud link {old.value} -> {new.value}", severity=severity)

    def _check_contingency(self) -> None:
        try:
            st = self.autopilot.state()
            airborne = bool(st.armed and not st.landed)
        except Exception:
            airborne = False
        with self._contingency_lock:
            action = self._contingency.update(self.link.state, self._clock(), airborne)
        if action is None:
            return
        log.warning(
            "cloud lost for %.1f s: running contingency %s", self._contingency.policy.timeout_s, action.value
        )
        try:
            if action is ContingencyAction.HOLD:
                self.autopilot.hold()
            elif action is ContingencyAction.RETURN:
                self.autopilot.return_to_launch()
            elif action is ContingencyAction.LAND:
                self.autopilot.land()
            outcome = "ok"
        except Exception as exc:  # the autopilot itself may be gone too
            outcome = f"failed: {exc}"
        self.link.event(
            "contingency.started",
            f"cloud lost: contingency {action.value} ({outcome})",
            severity="critical",
            action=action.value,
            outcome=outcome,
        )

    # --------------------------------------------------------------- telemetry
    def telemetry(self) -> UavTelemetry | None:
        """The current telemetry message, or None before the autopilot has reported."""
        try:
            st = self.autopilot.state()
        except Exception:
            return None
        if not (math.isfinite(st.lat_deg) and math.isfinite(st.lon_deg)):
            return None  # no position from the autopilot yet
        active = self._contingency.active
        return UavTelemetry(
            vehicle_id=self.vehicle_id,
            t_unix_s=time.time(),
            lat_deg=st.lat_deg,
            lon_deg=st.lon_deg,
            alt_rel_m=st.alt_rel_m,
            alt_amsl_m=st.alt_amsl_m,
            vn_mps=st.vn_mps,
            ve_mps=st.ve_mps,
            vd_mps=st.vd_mps,
            heading_deg=st.heading_deg,
            armed=st.armed,
            mode=st.mode,
            landed=st.landed,
            battery_pct=st.battery_pct,
            battery_v=st.battery_v,
            autopilot=st.autopilot,
            autopilot_link_ok=self.autopilot.link_ok,
            link=self.link.report(),
            contingency=active.value if active is not None else None,
            mission_seq=getattr(st, "mission_seq", None),
            mission_count=getattr(st, "mission_count", None),
            mission_state=getattr(st, "mission_state", None),
        )

    def run(self, stop: threading.Event) -> None:
        """Publish telemetry and watch the link until ``stop`` is set."""
        self.link.start()
        try:
            next_t = self._clock()
            while not stop.is_set():
                try:
                    self._check_contingency()
                    msg = self.telemetry()
                    if msg is not None:
                        self.link.publish_telemetry(msg)
                except Exception:  # one bad reading must not end the agent
                    log.exception("telemetry cycle failed")
                next_t += self.telemetry_period_s
                stop.wait(max(0.0, next_t - self._clock()))
        finally:
            self.link.stop()


def _is_index(value: Any) -> TypeGuard[int]:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _parse_items(raw: Any) -> list[MissionItem] | str:
    """The MAVLink items of ``params.items``, or a message naming what is wrong."""
    if not isinstance(raw, list) or not 1 <= len(raw) <= MAX_MISSION_ITEMS:
        return f"params.items must be a list of 1..{MAX_MISSION_ITEMS} mission items"
    items: list[MissionItem] = []
    for i, entry in enumerate(raw):
        try:
            item = item_from_spec(MissionItemSpec.model_validate(entry))
            item.check()
        except ValidationError as exc:
            err = exc.errors()[0]
            where = ".".join(str(x) for x in err["loc"])
            return f"params.items[{i}]{'.' + where if where else ''}: {err['msg']}"
        except ValueError as exc:
            return f"params.items[{i}]: {exc}"
        items.append(item)
    return items
