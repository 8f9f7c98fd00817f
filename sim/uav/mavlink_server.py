"""MAVLink 2 endpoint of the simulated vehicle over UDP, behaving like PX4 SITL.

Like PX4 SITL, the vehicle sends from an ephemeral UDP socket to ``127.0.0.1:<port>`` (default
14540 + instance, where MAVSDK / an offboard agent listens with ``udpin``) and answers whoever
talks back on that socket (the last sender becomes the peer).

What it does
------------
* streams HEARTBEAT (1 Hz; MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4, base_mode with armed/custom
  flags, PX4 custom_mode main/sub mode), SYS_STATUS, BATTERY_STATUS, GLOBAL_POSITION_INT,
  LOCAL_POSITION_NED, ATTITUDE, GPS_RAW_INT (3D fix), VFR_HUD, EXTENDED_SYS_STATE, HOME_POSITION,
  MISSION_CURRENT at PX4-like rates, changeable with MAV_CMD_SET_MESSAGE_INTERVAL;
* answers COMMAND_LONG / COMMAND_INT with COMMAND_ACK (ARM_DISARM, NAV_TAKEOFF (param7 AMSL, NaN =
  MIS_TAKEOFF_ALT), NAV_LAND, NAV_LOITER_UNLIM, DO_SET_MODE, NAV_RETURN_TO_LAUNCH, DO_REPOSITION,
  MISSION_START, DO_SET_MISSION_CURRENT, REQUEST_MESSAGE, SET_MESSAGE_INTERVAL,
  REQUEST_AUTOPILOT_CAPABILITIES); unknown commands get MAV_RESULT_UNSUPPORTED; rejections also
  send a STATUSTEXT with the reason;
* parameters (PARAM_REQUEST_LIST / _READ / PARAM_SET; PX4 bytewise encoding of integers), some
  of which drive the vehicle model (MIS_TAKEOFF_ALT, RTL_RETURN_ALT, MPC_XY_CRUISE…);
* the mission protocol: upload (MISSION_COUNT -> MISSION_REQUEST_INT* -> MISSION_ACK, with
  request retransmission and a transaction timeout), download (MISSION_REQUEST_LIST), clear,
  set current, MISSION_CURRENT and MISSION_ITEM_REACHED, mission / fence / rally types stored; a
  MISSION_COUNT above ``SimConfig.max_mission_items`` answered MAV_MISSION_NO_SPACE (storage full);
* answers TIMESYNC;
* wind (:class:`sim.uav.wind.Wind`, ``SimConfig.wind``, :meth:`MavlinkVehicleServer.set_wind`)
  drifting the vehicle (model in :mod:`sim.uav.vehicle`), reported as WIND_COV (1 Hz; the common
  dialect has no WIND message, that one is ArduPilot's): the true air velocity at the vehicle, NED,
  ``var_horiz`` the gust variance;
* battery drain and the PX4-like battery failsafe: STATUSTEXT warning below BAT_LOW_THR, the
  COM_LOW_BAT_ACT action (RTL / LAND / warn) below BAT_CRIT_THR, visible in HEARTBEAT;
* failure injection (:meth:`MavlinkVehicleServer.inject_failure` / ``clear_failure``, and
  MAV_CMD_INJECT_FAILURE when SYS_FAILURE_EN = 1, else DENIED): ``link_loss`` (FAILURE_UNIT_SYSTEM_
  MAVLINK_SIGNAL / OFF: nothing sent, everything received dropped; the NAV_DLL_ACT failsafe after
  COM_DL_LOSS_T), ``low_battery`` (FAILURE_UNIT_SYSTEM_BATTERY / WRONG: the charge set just below
  BAT_CRIT_THR, as PX4's default SYS_FAIL_BAT_LVL), ``motor_failure`` (FAILURE_UNIT_SYSTEM_MOTOR /
  OFF: an uncontrolled descent to the ground, :attr:`MavlinkVehicleServer.last_impact`);
  FAILURE_TYPE_OK clears a unit's failure; other units / types are UNSUPPORTED. HEARTBEAT's
  system_status is MAV_STATE_EMERGENCY while falling, MAV_STATE_CRITICAL armed on a critical battery.

Durations (link loss, COM_DL_LOSS_T) are in simulated seconds.

The vehicle itself is the pure model in :mod:`sim.uav.vehicle`; this module only adds I/O and
a clock. ``speedup`` runs simulated time faster than the wall clock (like PX4_SIM_SPEED_FACTOR);
telemetry rates stay in wall-clock time.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import select
import socket
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from sim.uav import vehicle as vh
from sim.uav.wind import CALM, Wind

__all__ = ["DEFAULT_PORT", "FailureKind", "MavlinkVehicleServer", "SimConfig", "px4_custom_mode_of"]

_log = logging.getLogger(__name__)
M = mavlink2
DEFAULT_PORT = 14540

# PX4 main / AUTO sub modes (px4_custom_mode.h)
_PX4_MAIN_MANUAL, _PX4_MAIN_ALTCTL, _PX4_MAIN_POSCTL, _PX4_MAIN_AUTO = 1, 2, 3, 4
_PX4_SUB = {"TAKEOFF": 2, "LOITER": 3, "MISSION": 4, "RTL": 5, "LAND": 6}
_MODE_TO_PX4: dict[vh.FlightMode, tuple[int, int]] = {
    vh.FlightMode.MANUAL: (_PX4_MAIN_MANUAL, 0),
    vh.FlightMode.POSCTL: (_PX4_MAIN_POSCTL, 0),
    vh.FlightMode.HOLD: (_PX4_MAIN_AUTO, _PX4_SUB["LOITER"]),
    vh.FlightMode.TAKEOFF: (_PX4_MAIN_AUTO, _PX4_SUB["TAKEOFF"]),
    vh.FlightMode.LAND: (_PX4_MAIN_AUTO, _PX4_SUB["LAND"]),
    vh.FlightMode.RTL: (_PX4_MAIN_AUTO, _PX4_SUB["RTL"]),
    vh.FlightMode.MISSION: (_PX4_MAIN_AUTO, _PX4_SUB["MISSION"]),
}
_PX4_TO_MODE = {v: k for k, v in _MODE_TO_PX4.items()}
_PX4_TO_MODE[(_PX4_MAIN_ALTCTL, 0)] = vh.FlightMode.POSCTL  # altitude control: hold too (no sticks)


def px4_custom_mode_of(mode: vh.FlightMode) -> int:
    """PX4 custom_mode (``main << 16 | sub << 24``) of a flight mode.

    >>> hex(px4_custom_mode_of(vh.FlightMode.HOLD))
    '0x3040000'
    """
    main, sub = _MODE_TO_PX4[mode]
    return main << 16 | sub << 24


# every sensor a PX4 multicopter reports, all present/enabled/healthy
_SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | M.MAV_SYS_STATUS_SENSOR_3D_MAG
            | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | M.MAV_SYS_STATUS_SENSOR_GPS
            | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
            | M.MAV_SYS_STATUS_AHRS | M.MAV_SYS_STATUS_SENSOR_BATTERY | M.MAV_SYS_STATUS_PREARM_CHECK)

_CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                 | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                 | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                 | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)

# default stream intervals in seconds (PX4 "onboard"-like); None = not streamed
_DEFAULT_INTERVALS_S: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 0.5,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.1,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 0.1,
    M.MAVLINK_MSG_ID_ATTITUDE: 0.1,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 0.5,
    M.MAVLINK_MSG_ID_VFR_HUD: 0.25,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 0.5,
    M.MAVLINK_MSG_ID_HOME_POSITION: 2.0,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    M.MAVLINK_MSG_ID_WIND_COV: 1.0,
}

# PX4 parameters served; float ones map onto MulticopterParams fields
_FLOAT_PARAMS: dict[str, str] = {
    "MIS_TAKEOFF_ALT": "takeoff_alt_m",
    "RTL_RETURN_ALT": "rtl_return_alt_m",
    "MPC_XY_CRUISE": "cruise_speed_mps",
    "MPC_XY_VEL_MAX": "max_horizontal_speed_mps",
    "MPC_ACC_HOR": "horizontal_accel_mps2",
    "MPC_Z_VEL_MAX_UP": "climb_speed_mps",
    "MPC_Z_VEL_MAX_DN": "descent_speed_mps",
    "MPC_LAND_SPEED": "land_speed_mps",
    "NAV_ACC_RAD": "acceptance_radius_m",
    "COM_DISARM_LAND": "disarm_after_land_s",
    "COM_DISARM_PRFLT": "disarm_preflight_s",
    "BAT1_V_CHARGED": "cell_full_v",
    "BAT1_V_EMPTY": "cell_empty_v",
    "BAT_LOW_THR": "low_battery_frac",
    "BAT_CRIT_THR": "critical_battery_frac",
    "COM_DL_LOSS_T": "dll_timeout_s",
}
# integer PX4 parameters that map onto MulticopterParams fields
_INT_MODEL_PARAMS: dict[str, str] = {
    "BAT1_N_CELLS": "battery_cells",
    "COM_LOW_BAT_ACT": "low_battery_action",
    "NAV_DLL_ACT": "dll_action",
}

_MISSION_TIMEOUT_S = 2.5     # a stalled upload is abandoned after this (PX4: ~2.5 s)
_MISSION_RETRY_S = 0.5       # MISSION_REQUEST_INT retransmission interval


class FailureKind(Enum):
    """Failures :meth:`MavlinkVehicleServer.inject_failure` can inject."""

    LINK_LOSS = "link_loss"
    LOW_BATTERY = "low_battery"
    MOTOR_FAILURE = "motor_failure"


@dataclass(frozen=True)
class SimConfig:
    """Identity, link, environment and failure-injection settings of one simulated vehicle.

    ``home_*`` is the WGS84 origin of the local ENU frame (altitude AMSL, metres). ``wind`` is the
    wind at start (meteorological: ``Wind.from_deg`` is where it blows from). ``failure_injection``
    is the initial SYS_FAILURE_EN (MAV_CMD_INJECT_FAILURE is DENIED unless it is 1; the Python
    :meth:`MavlinkVehicleServer.inject_failure` is not gated). ``link_loss_duration_s`` is how long
    a link loss injected over MAVLink lasts when the command's param4 does not say (simulated s);
    ``motor_failure_descent`` the descent a MAVLink motor failure starts. ``max_mission_items`` is the
    mission storage's capacity (None: unlimited): a MISSION_COUNT above it is answered MISSION_ACK
    ``MAV_MISSION_NO_SPACE`` and nothing is stored, as PX4 does when its dataman storage is full.
    """

    system_id: int = 1
    component_id: int = 1
    home_lat_deg: float = 45.0628
    home_lon_deg: float = 7.6624
    home_alt_m: float = 240.0
    target_host: str = "127.0.0.1"
    target_port: int = DEFAULT_PORT
    bind_host: str = "0.0.0.0"
    bind_port: int = 0
    physics_rate_hz: float = 50.0
    speedup: float = 1.0
    params: vh.MulticopterParams = field(default_factory=vh.MulticopterParams)
    wind: Wind = CALM
    failure_injection: bool = False
    link_loss_duration_s: float = 10.0
    motor_failure_descent: vh.DescentKind = vh.DescentKind.BALLISTIC
    max_mission_items: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "motor_failure_descent", vh.DescentKind(self.motor_failure_descent))
        if self.max_mission_items is not None and self.max_mission_items < 0:
            raise ValueError(f"max_mission_items must be >= 0 or None, got {self.max_mission_items}")
        if not self.link_loss_duration_s > 0:
            raise ValueError(f"link_loss_duration_s must be > 0, got {self.link_loss_duration_s}")
        if not 1 <= self.system_id <= 255:
            raise ValueError(f"system_id must be in 1..255, got {self.system_id}")
        if not self.physics_rate_hz > 0 or not self.speedup > 0:
            raise ValueError("physics_rate_hz and speedup must be > 0")
        if not (-90.0 <= self.home_lat_deg <= 90.0 and -180.0 <= self.home_lon_deg <= 180.0):
            raise ValueError(f"home ({self.home_lat_deg}, {self.home_lon_deg}) is not a WGS84 position")


@dataclass
class _Upload:
    """An incoming mission upload transaction."""

    peer: tuple[int, int]
    mission_type: int
    count: int
    items: list[vh.MissionItem] = field(default_factory=list)
    last_request_wall: float = 0.0
    last_progress_wall: float = 0.0
    use_int: bool = True


class _UdpLink:
    """MAVLink file object over an unconnected UDP socket: sends to the current peer."""

    def __init__(self, bind: tuple[str, int], target: tuple[str, int]) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.peer = target
        self.muted = False  # link loss: nothing leaves

    def write(self, buf: bytes) -> None:
        if self.muted:
            return
        with contextlib.suppress(OSError):
            self.sock.sendto(buf, self.peer)

    def close(self) -> None:
        self.sock.close()


class MavlinkVehicleServer:
    """One simulated PX4 multicopter speaking MAVLink 2 over UDP.

    Parameters
    ----------
    config : SimConfig
        Identity, home, link and model parameters.
    clock : callable
        Wall clock in seconds (``time.monotonic``); injectable for tests.

    Use :meth:`start` / :meth:`stop` for a background thread, or :meth:`run` in the caller's thread.
    """

    def __init__(self, config: SimConfig, *, clock: Callable[[], float] = time.monotonic) -> None:
        self.config = config
        self._clock = clock
        self.params = config.params
        frame = vh.LocalFrame(config.home_lat_deg, config.home_lon_deg, config.home_alt_m)
        self._state = vh.initial_state(self.params, frame)
        self._state_lock = threading.Lock()
        self._link = _UdpLink((config.bind_host, config.bind_port), (config.target_host, config.target_port))
        self.mav = M.MAVLink(self._link, srcSystem=config.system_id, srcComponent=config.component_id)
        self.mav.robust_parsing = True
        self._intervals_s = dict(_DEFAULT_INTERVALS_S)
        self._next_send: dict[int, float] = {}
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._t0 = clock()
        self._last_step_wall = self._t0
        self._missions: dict[int, tuple[vh.MissionItem, ...]] = {0: (), 1: (), 2: ()}
        self._upload: _Upload | None = None
        self._last_reached = -1
        self._last_current = -1
        self._recent_acks: dict[tuple[int, int, int], tuple[float, int]] = {}
        self._int_params: dict[str, int] = {
            "MAV_SYS_ID": config.system_id, "MAV_COMP_ID": config.component_id, "MAV_TYPE": 2,
            "SYS_AUTOSTART": 4001, "COM_RC_IN_MODE": 1, "SYS_FAILURE_EN": int(config.failure_injection),
        }
        self._int_params.update({name: int(getattr(self.params, attr))
                                 for name, attr in _INT_MODEL_PARAMS.items()})
        self._wind = config.wind
        self._failures: dict[FailureKind, dict[str, Any]] = {}
        self._link_loss_until_s: float | None = None
        self._seen_warning = vh.BatteryWarning.NONE
        self._seen_impact: vh.Impact | None = None
        self.on_message: Callable[[Any], None] | None = None  # test hook: every received message

    # ------------------------------------------------------------------ lifecycle
    @property
    def local_port(self) -> int:
        """UDP port the vehicle sends from (and receives on)."""
        return int(self._link.sock.getsockname()[1])

    @property
    def peer(self) -> tuple[str, int]:
        """Where the vehicle currently sends (configured target, then the last sender)."""
        return self._link.peer

    def state(self) -> vh.VehicleState:
        """Current vehicle state (thread-safe snapshot)."""
        with self._state_lock:
            return self._state

    def start(self) -> None:
        """Run the vehicle in a background thread."""
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self.run, args=(self._stop,), name="uav-sim", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the background thread (joined) and close the socket."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        self._link.close()

    def run(self, stop: threading.Event) -> None:
        """Serve until ``stop`` is set (receive, integrate, stream)."""
        period = 1.0 / self.config.physics_rate_hz
        while not stop.is_set():
            now = self._clock()
            self._step_to(now)
            self._send_streams(now)
            self._service_upload(now)
            wait = max(0.0, min(period, self._next_deadline() - self._clock()))
            try:
                readable, _, _ = select.select([self._link.sock], [], [], wait)
            except (OSError, ValueError):
                break
            if readable:
                self._receive_all()

    # ------------------------------------------------------------------ time & streams
    def _step_to(self, now: float) -> None:
        dt_wall = now - self._last_step_wall
        if dt_wall <= 0:
            return
        self._last_step_wall = now
        with self._state_lock:
            self._state = vh.step(self._state, self.params, dt_wall * self.config.speedup, self._wind)
            s = self._state
        self._announce(s)
        if s.mission_reached_seq != self._last_reached and s.mission_reached_seq >= 0:
            self._last_reached = s.mission_reached_seq
            self.mav.mission_item_reached_send(s.mission_reached_seq)
        if s.mission_current != self._last_current and s.mission:
            self._last_current = s.mission_current
            self._send_message(M.MAVLINK_MSG_ID_MISSION_CURRENT)

    def _announce(self, s: vh.VehicleState) -> None:
        """STATUSTEXT for what the model did on its own: battery warnings / failsafes, an impact."""
        if s.battery_warning != self._seen_warning:
            rising = s.battery_warning > self._seen_warning
            self._seen_warning = s.battery_warning
            if rising and s.battery_warning == vh.BatteryWarning.LOW:
                self.statustext("Low battery level! Return advised", M.MAV_SEVERITY_WARNING)
            elif rising and s.battery_warning == vh.BatteryWarning.CRITICAL:
                action = {vh.LowBatteryAction.RTL: "Executing RTL", vh.LowBatteryAction.LAND: "Landing",
                          vh.LowBatteryAction.WARN: "Land now!"}[self.params.low_battery_action]
                self.statustext(f"Critical battery level! {action}", M.MAV_SEVERITY_CRITICAL)
        if s.impact is not None and s.impact is not self._seen_impact:
            self._seen_impact = s.impact
            self.statustext(f"Ground impact at {s.impact.speed_mps:.1f} m/s", M.MAV_SEVERITY_EMERGENCY)
        if self._link_loss_until_s is not None and s.time_s >= self._link_loss_until_s:
            self.clear_failure(FailureKind.LINK_LOSS)

    # ------------------------------------------------------------------ environment & failures
    @property
    def wind(self) -> Wind:
        """The wind now acting on the vehicle."""
        return self._wind

    def set_wind(self, speed_mps: float, from_deg: float, gust_mps: float = 0.0, *,
                 gust_period_s: float = 8.0, rng: np.random.Generator | None = None) -> Wind:
        """Change the wind while running: ``speed_mps`` blowing FROM ``from_deg`` (meteorological,
        degrees clockwise from north), gusts of ``gust_mps`` (a sinusoid of ``gust_period_s``, or
        random ones drawn from ``rng``, see :class:`sim.uav.wind.Wind`). Returns the new wind."""
        if rng is None:
            wind = Wind(float(speed_mps), float(from_deg), float(gust_mps), float(gust_period_s))
        else:
            wind = Wind.gusty(float(speed_mps), float(from_deg), float(gust_mps), rng,
                              gust_period_s=gust_period_s)
        self._wind = wind
        return wind

    @property
    def active_failures(self) -> dict[FailureKind, dict[str, Any]]:
        """The injected failures still active, with their parameters."""
        return dict(self._failures)

    @property
    def last_impact(self) -> vh.Impact | None:
        """Where the last uncontrolled descent hit the ground (``lat_deg``, ``lon_deg``, ``speed_mps``,
        ``time_s`` (simulated), plus the failure point), or None."""
        return self.state().impact

    def inject_failure(self, kind: FailureKind | str, **params: Any) -> None:
        """Inject a failure (not gated by SYS_FAILURE_EN: the caller is the test harness).

        * ``link_loss``, ``duration_s=None``: the vehicle stops sending and drops what it receives
          for ``duration_s`` simulated seconds (None: until :meth:`clear_failure`); it goes on
          flying; after COM_DL_LOSS_T the NAV_DLL_ACT failsafe (``params.dll_action``) runs.
        * ``low_battery``, ``fraction=critical - 0.01``: the battery is set to ``fraction``; the
          warnings and the COM_LOW_BAT_ACT failsafe follow.
        * ``motor_failure``, ``descent="ballistic"`` (or ``"glide"``, ``"parachute"``),
          ``descent_rate_mps=None``: an uncontrolled descent; at the ground the vehicle is landed and
          disarmed and :attr:`last_impact` says where; commands are refused until cleared.
        """
        kind = FailureKind(kind)
        allowed = {FailureKind.LINK_LOSS: {"duration_s"}, FailureKind.LOW_BATTERY: {"fraction"},
                   FailureKind.MOTOR_FAILURE: {"descent", "descent_rate_mps"}}[kind]
        if unknown := set(params) - allowed:
            raise TypeError(f"{kind.value}: unknown parameters {sorted(unknown)}, allowed {sorted(allowed)}")
        if kind == FailureKind.LINK_LOSS:
            duration = params.get("duration_s")
            if duration is not None and not float(duration) > 0:
                raise ValueError(f"duration_s must be > 0, got {duration}")
            with self._state_lock:
                self._state = vh.set_link_lost(self._state, True)
                now_s = self._state.time_s
            self._link_loss_until_s = None if duration is None else now_s + float(duration)
            self._link.muted = True
        elif kind == FailureKind.LOW_BATTERY:
            fraction = float(params.get("fraction", max(0.0, self.params.critical_battery_frac - 0.01)))
            with self._state_lock:
                self._state = vh.set_battery_fraction(self._state, fraction)
        else:
            descent = vh.DescentKind(params.get("descent", vh.DescentKind.BALLISTIC))
            with self._state_lock:
                self._state = vh.inject_motor_failure(self._state, self.params, descent,
                                                      params.get("descent_rate_mps"))
            self.statustext(f"Motor failure! Uncontrolled {descent.value} descent", M.MAV_SEVERITY_EMERGENCY)
        self._failures[kind] = dict(params)

    def clear_failure(self, kind: FailureKind | str) -> None:
        """End an injected failure (the link comes back, the motor works again; a battery set low
        stays as it is, only the failure is no longer listed). Clearing an inactive one is a no-op."""
        kind = FailureKind(kind)
        if kind == FailureKind.LINK_LOSS:
            self._link_loss_until_s = None
            self._link.muted = False
            with self._state_lock:
                self._state = vh.set_link_lost(self._state, False)
        elif kind == FailureKind.MOTOR_FAILURE:
            with self._state_lock:
                self._state = vh.clear_motor_failure(self._state)
        self._failures.pop(kind, None)

    def _next_deadline(self) -> float:
        return min(self._next_send.values(), default=self._clock())

    def _send_streams(self, now: float) -> None:
        for msg_id, interval in self._intervals_s.items():
            if interval <= 0:
                continue
            due = self._next_send.get(msg_id, now)
            if now >= due:
                self._send_message(msg_id)
                # keep the phase, but never burst to catch up
                self._next_send[msg_id] = max(due + interval, now + 0.5 * interval)

    def _boot_ms(self) -> int:
        return int((self._clock() - self._t0) * 1000) & 0xFFFFFFFF

    def _send_message(self, msg_id: int) -> bool:
        """Send one message by id; False when this vehicle does not produce it."""
        s = self.state()
        p = self.params
        lat, lon, alt = s.geodetic()
        lat_i, lon_i = round(lat * 1e7), round(lon * 1e7)
        home = s.frame
        mav = self.mav
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
            if s.mode in (vh.FlightMode.MANUAL, vh.FlightMode.POSCTL):
                base |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
            else:
                base |= M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
            if s.armed:
                base |= M.MAV_MODE_FLAG_SAFETY_ARMED
            status = M.MAV_STATE_ACTIVE if s.armed else M.MAV_STATE_STANDBY
            if s.motor_failure is not None and not s.on_ground:
                status = M.MAV_STATE_EMERGENCY
            elif s.armed and s.battery_warning == vh.BatteryWarning.CRITICAL:
                status = M.MAV_STATE_CRITICAL
            mav.heartbeat_send(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base, px4_custom_mode_of(s.mode),
                               status)
        elif msg_id == M.MAVLINK_MSG_ID_SYS_STATUS:
            volt_mv = int(vh.battery_voltage_v(s, p) * 1000)
            current_ca = _current_ca(s, p)
            mav.sys_status_send(_SENSORS, _SENSORS, _SENSORS, 250, volt_mv, current_ca,
                                round(s.battery_frac * 100), 0, 0, 0, 0, 0, 0)
        elif msg_id == M.MAVLINK_MSG_ID_BATTERY_STATUS:
            cell_mv = int(vh.battery_voltage_v(s, p) / p.battery_cells * 1000)
            cells = [cell_mv] * min(p.battery_cells, 10) + [65535] * (10 - min(p.battery_cells, 10))
            charge = (M.MAV_BATTERY_CHARGE_STATE_CRITICAL if s.battery_frac < p.critical_battery_frac
                      else M.MAV_BATTERY_CHARGE_STATE_LOW if s.battery_frac < p.low_battery_frac
                      else M.MAV_BATTERY_CHARGE_STATE_OK)
            drain = vh.battery_drain_per_s(s, p) if s.armed and not s.on_ground else 1.0 / p.hover_endurance_s
            remaining_s = int(s.battery_frac / drain)  # at the present rate (hovering when not flying)
            consumed_mah = int((1.0 - s.battery_frac) * 5000)
            mav.battery_status_send(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 2500, cells,
                                    _current_ca(s, p), consumed_mah, -1,
                                    round(s.battery_frac * 100), remaining_s, charge)
        elif msg_id == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            hdg = round(math.degrees(s.heading_rad) * 100) % 36000
            mav.global_position_int_send(self._boot_ms(), lat_i, lon_i, round(alt * 1000),
                                         round(s.up_m * 1000), _cm(s.vn_mps), _cm(s.ve_mps),
                                         _cm(-s.vu_mps), hdg)
        elif msg_id == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            mav.local_position_ned_send(self._boot_ms(), s.north_m, s.east_m, -s.up_m, s.vn_mps, s.ve_mps,
                                        -s.vu_mps)
        elif msg_id == M.MAVLINK_MSG_ID_ATTITUDE:
            roll, pitch, yaw = vh.attitude_rad(s)
            yaw_wrapped = (yaw + math.pi) % (2 * math.pi) - math.pi
            mav.attitude_send(self._boot_ms(), roll, pitch, yaw_wrapped, 0.0, 0.0, 0.0)
        elif msg_id == M.MAVLINK_MSG_ID_GPS_RAW_INT:
            speed = math.hypot(s.ve_mps, s.vn_mps)
            cog_cdeg = round(math.degrees(math.atan2(s.ve_mps, s.vn_mps)) * 100) % 36000
            cog = cog_cdeg if speed > 0.2 else 65535
            mav.gps_raw_int_send(int(self._boot_ms() * 1000), M.GPS_FIX_TYPE_3D_FIX, lat_i, lon_i,
                                 round(alt * 1000), 70, 110, int(speed * 100), cog, 14,
                                 round(alt * 1000) + 48000, 500, 800, 100, 0, 0)
        elif msg_id == M.MAVLINK_MSG_ID_VFR_HUD:
            speed = math.hypot(s.ve_mps, s.vn_mps)
            throttle = 0 if not s.armed else (15 if s.on_ground else 45)
            heading_deg = round(math.degrees(s.heading_rad)) % 360
            mav.vfr_hud_send(speed, speed, heading_deg, throttle, alt, s.vu_mps)
        elif msg_id == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            mav.extended_sys_state_send(M.MAV_VTOL_STATE_UNDEFINED, int(s.landed_state))
        elif msg_id == M.MAVLINK_MSG_ID_HOME_POSITION:
            mav.home_position_send(round(home.lat0_deg * 1e7), round(home.lon0_deg * 1e7),
                                   round(home.alt0_m * 1000), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                   0.0, 0.0, 0.0, int(self._boot_ms() * 1000))
        elif msg_id == M.MAVLINK_MSG_ID_MISSION_CURRENT:
            total = len(s.mission)
            seq = min(s.mission_current, max(total - 1, 0)) if total else 0
            if total == 0:
                mstate = M.MISSION_STATE_NO_MISSION
            elif s.mission_finished:
                mstate = M.MISSION_STATE_COMPLETE
            elif s.mode == vh.FlightMode.MISSION:
                mstate = M.MISSION_STATE_ACTIVE
            else:
                mstate = M.MISSION_STATE_PAUSED if s.mission_current > 0 else M.MISSION_STATE_NOT_STARTED
            mav.mission_current_send(seq, total, mstate, 1 if s.mode == vh.FlightMode.MISSION else 2)
        elif msg_id == M.MAVLINK_MSG_ID_WIND_COV:
            we, wn = self._wind.velocity_enu_mps(s.time_s)  # the air's velocity, reported NED
            mav.wind_cov_send(int(self._boot_ms() * 1000), wn, we, 0.0, self._wind.gust_variance_m2ps2, 0.0,
                              alt, 0.0, 0.0)
        elif msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            sysid = self.config.system_id
            mav.autopilot_version_send(_CAPABILITIES, (1 << 24) | (15 << 16) | (0 << 8) | 255, 0, 0, 0,
                                       [0] * 8, [0] * 8, [0] * 8, 0x26AC, 0x0011, 0xC10D0000 + sysid)
        else:
            return False
        return True

    # ------------------------------------------------------------------ receive
    def _receive_all(self) -> None:
        while True:
            try:
                data, addr = self._link.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if self._link.muted:
                continue  # link loss: what arrives is lost
            self._link.peer = addr  # answer whoever talks to us
            try:
                msgs = self.mav.parse_buffer(data) or []
            except Exception as exc:  # corrupt datagram: drop it, keep serving
                _log.debug("bad datagram from %s: %s", addr, exc)
                continue
            for msg in msgs:
                try:
                    self._dispatch(msg)
                except Exception:
                    _log.exception("error handling %s", msg.get_type())

    def _for_us(self, msg: Any) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.config.system_id) and tc in (0, self.config.component_id)

    def _dispatch(self, msg: Any) -> None:
        if self.on_message is not None:
            self.on_message(msg)
        mtype = msg.get_type()
        if mtype == "BAD_DATA" or msg.get_srcSystem() == self.config.system_id:
            return
        if mtype in ("COMMAND_LONG", "COMMAND_INT"):
            if self._for_us(msg):
                self._on_command(msg)
        elif mtype == "SET_MODE":
            if msg.target_system == self.config.system_id:
                self._apply_px4_mode(msg.custom_mode >> 16 & 0xFF, msg.custom_mode >> 24 & 0xFF)
        elif mtype in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            if self._for_us(msg):
                self._on_param(msg)
        elif mtype.startswith("MISSION_"):
            if self._for_us(msg):
                self._on_mission(msg)
        elif mtype == "TIMESYNC" and msg.tc1 == 0:
            self.mav.timesync_send(time.monotonic_ns(), msg.ts1)

    # ------------------------------------------------------------------ commands
    def _on_command(self, msg: Any) -> None:
        is_int = msg.get_type() == "COMMAND_INT"
        cmd = int(msg.command)
        key = (msg.get_srcSystem(), msg.get_srcComponent(), cmd)
        now = self._clock()
        confirmation = 0 if is_int else int(msg.confirmation)
        recent = self._recent_acks.get(key)
        if confirmation > 0 and recent is not None and now - recent[0] < 2.0:
            result = recent[1]  # a retransmission of a command already executed: same answer
        else:
            p = [msg.param1, msg.param2, msg.param3, msg.param4]
            if is_int:
                x = msg.x * 1e-7 if msg.x != 0 else math.nan
                y = msg.y * 1e-7 if msg.y != 0 else math.nan
                p += [x, y, msg.z]
            else:
                p += [msg.param5, msg.param6, msg.param7]
            try:
                result, after = self._execute(cmd, p)
            except Exception:  # a malformed command must still be answered
                _log.exception("command %d failed", cmd)
                result, after = int(vh.CommandResult.FAILED), None
            self._recent_acks[key] = (now, result)
            self._send_ack(msg, cmd, result)
            if after is not None:
                after()
            return
        self._send_ack(msg, cmd, result)

    def _send_ack(self, msg: Any, cmd: int, result: int) -> None:
        self.mav.command_ack_send(cmd, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())

    def _apply(self, fn: Callable[[vh.VehicleState], tuple[vh.VehicleState, vh.CommandReply]]) -> int:
        with self._state_lock:
            new, reply = fn(self._state)
            self._state = new
        if reply.result != vh.CommandResult.ACCEPTED and reply.text:
            self.statustext(reply.text, M.MAV_SEVERITY_CRITICAL)
        return int(reply.result)

    def statustext(self, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None:
        """Send a STATUSTEXT (truncated to 50 characters)."""
        self.mav.statustext_send(severity, text.encode("ascii", "replace")[:50])

    def _apply_px4_mode(self, main: int, sub: int) -> int:
        mode = _PX4_TO_MODE.get((main, sub if main == _PX4_MAIN_AUTO else 0))
        if mode is None:
            self.statustext(f"Mode {main}.{sub} not supported", M.MAV_SEVERITY_WARNING)
            return int(vh.CommandResult.UNSUPPORTED)
        return self._apply(lambda s: vh.set_mode(s, self.params, mode))

    def _execute(self, cmd: int, p: list[float]) -> tuple[int, Callable[[], object] | None]:
        """Run one command on the vehicle; returns (MAV_RESULT, optional action after the ack)."""
        params = self.params
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            force = _int(p[1]) == 21196
            if p[0] >= 0.5:
                return self._apply(lambda s: vh.arm(s, params, force=force)), None
            return self._apply(lambda s: vh.disarm(s, params, force=force)), None
        if cmd == M.MAV_CMD_NAV_TAKEOFF:
            alt_amsl = p[6]
            alt_rel = alt_amsl - self.config.home_alt_m if math.isfinite(alt_amsl) else None
            return self._apply(lambda s: vh.takeoff(s, params, alt_rel)), None
        if cmd == M.MAV_CMD_NAV_LAND:
            e, n = self._enu_or_none(p[4], p[5])
            return self._apply(lambda s: vh.land(s, params, e, n)), None
        if cmd == M.MAV_CMD_NAV_LOITER_UNLIM:
            return self._apply(lambda s: vh.hold(s, params)), None
        if cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._apply(lambda s: vh.return_to_launch(s, params)), None
        if cmd == M.MAV_CMD_DO_SET_MODE:
            if not _int(p[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return int(vh.CommandResult.UNSUPPORTED), None
            return self._apply_px4_mode(_int(p[1]), _int(p[2])), None
        if cmd == M.MAV_CMD_DO_REPOSITION:
            return self._reposition(p), None
        if cmd == M.MAV_CMD_MISSION_START:
            first = max(_int(p[0]), 0)
            return self._apply(lambda s: vh.start_mission(s, params, first)), None
        if cmd == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            return self._apply(lambda s: vh.set_current_mission_item(s, _int(p[0], -1))), None
        if cmd == M.MAV_CMD_REQUEST_MESSAGE:
            msg_id = _int(p[0], -1)
            if msg_id not in _DEFAULT_INTERVALS_S and msg_id != M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
                return int(vh.CommandResult.DENIED), None
            return int(vh.CommandResult.ACCEPTED), lambda: self._send_message(msg_id)
        if cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            version_id = M.MAVLINK_MSG_ID_AUTOPILOT_VERSION
            return int(vh.CommandResult.ACCEPTED), lambda: self._send_message(version_id)
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(_int(p[0], -1), p[1] if math.isfinite(p[1]) else 0.0), None
        if cmd == M.MAV_CMD_INJECT_FAILURE:
            return self._inject_from_mavlink(_int(p[0], -1), _int(p[1], -1), p[3])
        return int(vh.CommandResult.UNSUPPORTED), None

    def _inject_from_mavlink(self, unit: int, ftype: int, duration_s: float
                             ) -> tuple[int, Callable[[], object] | None]:
        """MAV_CMD_INJECT_FAILURE as PX4's failure injector: gated by SYS_FAILURE_EN, acked before it acts."""
        if self._int_params.get("SYS_FAILURE_EN", 0) != 1:
            self.statustext("Failure injection disabled (SYS_FAILURE_EN=0)", M.MAV_SEVERITY_WARNING)
            return int(vh.CommandResult.DENIED), None
        kinds = {M.FAILURE_UNIT_SYSTEM_MOTOR: (FailureKind.MOTOR_FAILURE, M.FAILURE_TYPE_OFF),
                 M.FAILURE_UNIT_SYSTEM_BATTERY: (FailureKind.LOW_BATTERY, M.FAILURE_TYPE_WRONG),
                 M.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL: (FailureKind.LINK_LOSS, M.FAILURE_TYPE_OFF)}
        if unit not in kinds or ftype not in (M.FAILURE_TYPE_OK, kinds[unit][1]):
            return int(vh.CommandResult.UNSUPPORTED), None
        kind = kinds[unit][0]
        if ftype == M.FAILURE_TYPE_OK:
            return int(vh.CommandResult.ACCEPTED), lambda: self.clear_failure(kind)
        params: dict[str, Any] = {}
        if kind == FailureKind.LINK_LOSS:
            params["duration_s"] = duration_s if math.isfinite(duration_s) and duration_s > 0 else (
                self.config.link_loss_duration_s)
        elif kind == FailureKind.MOTOR_FAILURE:
            params["descent"] = self.config.motor_failure_descent
        return int(vh.CommandResult.ACCEPTED), lambda: self.inject_failure(kind, **params)

    def _enu_or_none(self, lat: float, lon: float) -> tuple[float | None, float | None]:
        if not (math.isfinite(lat) and math.isfinite(lon)) or (lat == 0.0 and lon == 0.0):
            return None, None
        e, n, _ = self._state.frame.to_enu(lat, lon, self.config.home_alt_m)
        return e, n

    def _reposition(self, p: list[float]) -> int:
        s = self.state()
        if s.motor_failure is not None:
            self.statustext("Command failed: motor failure", M.MAV_SEVERITY_CRITICAL)
            return int(vh.CommandResult.FAILED)
        if not s.armed or s.on_ground:
            return int(vh.CommandResult.TEMPORARILY_REJECTED)
        e, n = self._enu_or_none(p[4], p[5])
        up = p[6] - self.config.home_alt_m if math.isfinite(p[6]) else None

        def go(st: vh.VehicleState) -> tuple[vh.VehicleState, vh.CommandReply]:
            tgt = (st.east_m if e is None else e, st.north_m if n is None else n,
                   st.up_m if up is None else up)
            return dataclasses.replace(st, mode=vh.FlightMode.HOLD, target_enu_m=tgt), vh.CommandReply(
                vh.CommandResult.ACCEPTED)

        return self._apply(go)

    def _set_interval(self, msg_id: int, interval_us: float) -> int:
        if msg_id not in _DEFAULT_INTERVALS_S and msg_id != M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return int(vh.CommandResult.DENIED)
        if interval_us < 0:
            self._intervals_s[msg_id] = 0.0
        elif interval_us == 0:
            self._intervals_s[msg_id] = _DEFAULT_INTERVALS_S.get(msg_id, 0.0)
        else:
            self._intervals_s[msg_id] = max(interval_us * 1e-6, 0.005)
        self._next_send[msg_id] = self._clock()
        return int(vh.CommandResult.ACCEPTED)

    # ------------------------------------------------------------------ parameters
    def _param_table(self) -> list[tuple[str, float, int]]:
        """(name, value as sent, MAV_PARAM_TYPE) of every parameter, in index order."""
        rows: list[tuple[str, float, int]] = []
        for name, attr in _FLOAT_PARAMS.items():
            rows.append((name, float(getattr(self.params, attr)), M.MAV_PARAM_TYPE_REAL32))
        for name, value in self._int_params.items():
            encoded = struct.unpack("<f", struct.pack("<i", int(value)))[0]  # PX4 bytewise encoding
            rows.append((name, encoded, M.MAV_PARAM_TYPE_INT32))
        return rows

    def _send_param(self, index: int) -> None:
        rows = self._param_table()
        name, value, ptype = rows[index]
        self.mav.param_value_send(name.encode("ascii"), value, ptype, len(rows), index)

    def _on_param(self, msg: Any) -> None:
        rows = self._param_table()
        names = [r[0] for r in rows]
        mtype = msg.get_type()
        if mtype == "PARAM_REQUEST_LIST":
            for i in range(len(rows)):
                self._send_param(i)
            return
        name = _param_name(msg.param_id)
        if mtype == "PARAM_REQUEST_READ":
            if msg.param_index >= 0:
                if msg.param_index < len(rows):
                    self._send_param(msg.param_index)
            elif name in names:
                self._send_param(names.index(name))
            return
        # PARAM_SET: unknown names are ignored, as PX4 does (the sender times out)
        if name in _FLOAT_PARAMS:
            value = float(msg.param_value)
            if not math.isfinite(value):
                return
            try:
                changes: dict[str, Any] = {_FLOAT_PARAMS[name]: value}
                self.params = dataclasses.replace(self.params, **changes)
            except ValueError as exc:
                self.statustext(f"{name}: {exc}"[:50], M.MAV_SEVERITY_WARNING)
        elif name in self._int_params:
            if msg.param_type in (M.MAV_PARAM_TYPE_REAL32, M.MAV_PARAM_TYPE_REAL64):
                ivalue = round(msg.param_value)
            else:
                ivalue = struct.unpack("<i", struct.pack("<f", msg.param_value))[0]
            if name == "BAT1_N_CELLS" and ivalue < 1:
                return
            if name in _INT_MODEL_PARAMS:
                try:
                    self.params = dataclasses.replace(self.params, **{_INT_MODEL_PARAMS[name]: ivalue})
                except ValueError as exc:
                    self.statustext(f"{name}: {exc}"[:50], M.MAV_SEVERITY_WARNING)
                    return
            self._int_params[name] = ivalue
        else:
            return
        self._send_param(names.index(name))

    # ------------------------------------------------------------------ mission protocol
    def _on_mission(self, msg: Any) -> None:
        mtype = msg.get_type()
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        mission_type = int(getattr(msg, "mission_type", 0))
        if mtype == "MISSION_COUNT":
            if mission_type not in self._missions:
                self._mission_ack(peer, M.MAV_MISSION_UNSUPPORTED, mission_type)
                return
            cap = self.config.max_mission_items
            if cap is not None and msg.count > cap:
                self.statustext(f"Mission rejected: {msg.count} items, storage holds {cap}",
                                M.MAV_SEVERITY_CRITICAL)
                self._mission_ack(peer, M.MAV_MISSION_NO_SPACE, mission_type)
                return
            if msg.count == 0:
                self._store_mission(mission_type, ())
                self._mission_ack(peer, M.MAV_MISSION_ACCEPTED, mission_type)
                return
            now = self._clock()
            self._upload = _Upload(peer, mission_type, int(msg.count), last_progress_wall=now)
            self._request_next(now)
        elif mtype in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._on_mission_item(msg, peer, mtype == "MISSION_ITEM_INT")
        elif mtype == "MISSION_REQUEST_LIST":
            if mission_type not in self._missions:
                self._mission_ack(peer, M.MAV_MISSION_UNSUPPORTED, mission_type)
                return
            self.mav.mission_count_send(peer[0], peer[1], len(self._missions[mission_type]), mission_type)
        elif mtype in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            items = self._missions.get(mission_type, ())
            if not 0 <= msg.seq < len(items):
                self._mission_ack(peer, M.MAV_MISSION_INVALID_SEQUENCE, mission_type)
                return
            self._send_item(peer, items[msg.seq], as_int=mtype == "MISSION_REQUEST_INT")
        elif mtype == "MISSION_CLEAR_ALL":
            types = list(self._missions) if mission_type == M.MAV_MISSION_TYPE_ALL else [mission_type]
            if any(t not in self._missions for t in types):
                self._mission_ack(peer, M.MAV_MISSION_UNSUPPORTED, mission_type)
                return
            for t in types:
                self._store_mission(t, ())
            self._mission_ack(peer, M.MAV_MISSION_ACCEPTED, mission_type)
        elif mtype == "MISSION_SET_CURRENT" and self._apply(
                lambda s: vh.set_current_mission_item(s, int(msg.seq))) == 0:
            self._send_message(M.MAVLINK_MSG_ID_MISSION_CURRENT)
        # MISSION_ACK from a ground station ends a download: nothing to do

    def _on_mission_item(self, msg: Any, peer: tuple[int, int], is_int: bool) -> None:
        up = self._upload
        if up is None or peer != up.peer or int(getattr(msg, "mission_type", 0)) != up.mission_type:
            return
        if msg.seq != len(up.items):
            return  # duplicate or out of order: the pending request is retransmitted
        if is_int:
            lat, lon = msg.x * 1e-7, msg.y * 1e-7
        else:
            lat, lon = float(msg.x), float(msg.y)
        up.use_int = is_int
        up.items.append(vh.MissionItem(
            seq=int(msg.seq), command=int(msg.command), frame=int(msg.frame), param1=float(msg.param1),
            param2=float(msg.param2), param3=float(msg.param3), param4=float(msg.param4), lat_deg=lat,
            lon_deg=lon, alt_m=float(msg.z), autocontinue=bool(msg.autocontinue),
            mission_type=up.mission_type))
        now = self._clock()
        up.last_progress_wall = now
        if len(up.items) == up.count:
            self._upload = None
            self._store_mission(up.mission_type, tuple(up.items))
            self._mission_ack(peer, M.MAV_MISSION_ACCEPTED, up.mission_type)
        else:
            self._request_next(now)

    def _request_next(self, now: float) -> None:
        up = self._upload
        if up is None:
            return
        up.last_request_wall = now
        self.mav.mission_request_int_send(up.peer[0], up.peer[1], len(up.items), up.mission_type)

    def _service_upload(self, now: float) -> None:
        up = self._upload
        if up is None:
            return
        if now - up.last_progress_wall > _MISSION_TIMEOUT_S:
            self._upload = None
            self._mission_ack(up.peer, M.MAV_MISSION_OPERATION_CANCELLED, up.mission_type)
            self.statustext("Mission upload timed out", M.MAV_SEVERITY_WARNING)
        elif now - up.last_request_wall > _MISSION_RETRY_S:
            self._request_next(now)

    def _store_mission(self, mission_type: int, items: tuple[vh.MissionItem, ...]) -> None:
        self._missions[mission_type] = items
        if mission_type == M.MAV_MISSION_TYPE_MISSION:
            with self._state_lock:
                self._state = vh.set_mission(self._state, items)
            self._last_reached = -1
            self._last_current = -1

    def mission(self, mission_type: int = 0) -> tuple[vh.MissionItem, ...]:
        """The stored items of one mission type (0 mission, 1 fence, 2 rally)."""
        return self._missions.get(mission_type, ())

    def _send_item(self, peer: tuple[int, int], item: vh.MissionItem, *, as_int: bool) -> None:
        current = 1 if item.seq == self.state().mission_current else 0
        if as_int:
            self.mav.mission_item_int_send(
                peer[0], peer[1], item.seq, item.frame, item.command, current, int(item.autocontinue),
                item.param1, item.param2, item.param3, item.param4, round(item.lat_deg * 1e7),
                round(item.lon_deg * 1e7), item.alt_m, item.mission_type)
        else:
            self.mav.mission_item_send(
                peer[0], peer[1], item.seq, item.frame, item.command, current, int(item.autocontinue),
                item.param1, item.param2, item.param3, item.param4, item.lat_deg, item.lon_deg, item.alt_m,
                item.mission_type)

    def _mission_ack(self, peer: tuple[int, int], result: int, mission_type: int) -> None:
        self.mav.mission_ack_send(peer[0], peer[1], result, mission_type)


def _current_ca(s: vh.VehicleState, p: vh.MulticopterParams) -> int:
    """Battery current (cA): 15 A hovering, scaled with the drain rate; 2 A armed on the ground."""
    if s.armed and not s.on_ground:
        return round(1500 * vh.battery_drain_per_s(s, p) * p.hover_endurance_s)
    return 200 if s.armed else 50


def _int(x: float, default: int = 0) -> int:
    """Integer value of a float command parameter; NaN / inf ("unset") give ``default``."""
    return round(x) if math.isfinite(x) else default


def _cm(v_mps: float) -> int:
    return max(-32768, min(32767, round(v_mps * 100)))


def _param_name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]
