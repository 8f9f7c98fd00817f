"""The on-board UAS agent: bridges a MAVLink autopilot to the cloud over Zenoh.

It publishes the vehicle's telemetry (with its own view of the link), turns cloud commands into MAVLink
commands that wait for their COMMAND_ACK, and runs the contingency of :mod:`agents.uav.contingency`
when the cloud is lost (the on-board half of the connection diagnostic, thesis §2.2.2).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Any, Protocol

from agents.common import AgentLink, AgentLinkConfig
from agents.uav.contingency import ContingencyAction, ContingencyPolicy, ContingencyTracker
from agents.uav.exceptions import CommandRejected, CommandTimeout
from protocol import CommandAck, CommandRequest, CommandResult, LinkState, UavCommand, UavTelemetry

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


MAX_TAKEOFF_ALTITUDE_M = 500.0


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

    # ---------------------------------------------------------------- commands
    def handle_command(self, request: CommandRequest) -> CommandAck:
        """Run one cloud command on the autopilot and say how it went."""

        def ack(result: CommandResult, message: str = "") -> CommandAck:
            return CommandAck(
                command_id=request.command_id, result=result, message=message, t_unix_s=time.time()
            )

        try:
            name = UavCommand(request.name)
        except ValueError:
            return ack(
                CommandResult.UNSUPPORTED,
                f"unknown command {request.name!r}; known: {[c.value for c in UavCommand]}",
            )
        timeout = min(request.timeout_s, 10.0)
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
