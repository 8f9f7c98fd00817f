"""Pure multicopter model of the simulated vehicle: kinematics, wind, flight modes, battery, failures.

No I/O, no clock, no globals: every function takes a frozen :class:`VehicleState` (and the
:class:`MulticopterParams`) and returns a new state. ``sim.uav.mavlink_server`` wraps it in
MAVLink; tests drive it directly.

Frames and units
----------------
Positions are ENU metres in a local tangent frame whose origin is *home* (``LocalFrame``), ``up_m``
is height above home and the ground is the plane ``up_m == 0`` (flat ground at the home altitude).
Velocities are ENU m/s; ``heading_rad`` is the yaw from north, clockwise (NED convention, as
MAVLink reports it). WGS84 conversion is the small-area flat-earth approximation with the
ellipsoid's radii of curvature at home (meridional ``R_M``, prime vertical ``R_N``)::

    lat = lat0 + north / (R_M + h0)        lon = lon0 + east / ((R_N + h0) cos lat0)

whose distance error is below 2e-4 of the distance (20 cm per km) within 5 km of home.

Wind and the position controller
--------------------------------
The controller commands the *air-relative* horizontal velocity; the ground velocity is the air
velocity plus the wind (:class:`sim.uav.wind.Wind`, passed to :func:`step`)::

    v_ground = v_air + w(t)
    v_air_cmd = sat_{max_horizontal_speed_mps}(v_ground_des - w_est)      |dv_air/dt| <= horizontal_accel_mps2
    dw_est/dt = (w(t) - w_est) / wind_estimate_tau_s

``v_ground_des`` is the position controller's velocity towards the target (capped at the cruise
speed, as without wind), ``w_est`` the controller's wind estimate (PX4: the velocity loop's
integrator / EKF wind states), which lags the true wind by ``wind_estimate_tau_s``. Its authority is
finite: the air velocity can neither exceed ``max_horizontal_speed_mps`` (the tilt limit) nor
change faster than ``horizontal_accel_mps2``. So a moderate steady wind is compensated (a small
cross-track error while the estimate settles), a gust pushes the vehicle off its track until the
estimate and the acceleration limit catch up, and a wind stronger than ``max_horizontal_speed_mps``
cannot be compensated at all: the vehicle drifts downwind. (When ``v_air_cmd`` saturates it is
scaled down as a vector, keeping its direction.) The airframe's own drag time constant (well below
a second for a small multicopter) is neglected: a change of the wind shows in the ground velocity at
once. On the ground the wind does nothing. ``ae_mps2``/``an_mps2`` are the air-relative
(commanded) accelerations, from which :func:`attitude_rad` derives the tilt.

Battery
-------
Flying drains the battery at ``(1 + airspeed_drain_factor * (|v_air| / max_horizontal_speed_mps)²)
/ hover_endurance_s`` per second (hovering in calm air empties it in ``hover_endurance_s``; the
quadratic term stands for the parasitic drag power at speed, so holding position in a strong wind
costs as much as flying that fast in calm air); armed on the ground, ``idle_drain_per_s``. Below
``low_battery_frac`` the vehicle warns, below ``critical_battery_frac`` it runs the
``low_battery_action`` failsafe once (PX4 COM_LOW_BAT_ACT: warn only, RTL or LAND), and refuses to
arm, take off or start a mission.

Failures
--------
:func:`inject_motor_failure` starts an uncontrolled descent (:class:`DescentKind`): ``BALLISTIC``
integrates ``m dv/dt = m g - c |v - w| (v - w)`` (quadratic drag relative to the air, ``c = 0.5 rho
Cd A``, the risk map's (3.3)) from the velocity at the failure, by RK4; ``GLIDE`` descends at a
constant rate keeping its air velocity at the failure; ``PARACHUTE`` descends at a constant rate
drifting with the wind. At the ground the vehicle is ON_GROUND and disarmed, and the state keeps
the :class:`Impact`. :func:`set_link_lost` marks the data link as lost: after ``dll_timeout_s`` the
``dll_action`` failsafe runs once (PX4 NAV_DLL_ACT; the default, CONTINUE, keeps flying).

Modes follow PX4's behaviour: TAKEOFF climbs to the target and switches to HOLD; LAND descends
(fast above ``land_slow_alt_m``, then ``land_speed_mps``), touches down and disarms after
``disarm_after_land_s``; RTL climbs to ``rtl_return_alt_m`` (if lower), flies home, lands; MISSION
flies the uploaded items; HOLD (AUTO.LOITER), POSCTL and MANUAL hold position (there is no RC
input in the simulator, so stick-centred POSCTL/MANUAL hold too).

Example
-------
>>> s = initial_state(MulticopterParams())
>>> s, r = arm(s, MulticopterParams()); r.result.name
'ACCEPTED'
>>> s, r = takeoff(s, MulticopterParams(), altitude_rel_m=10.0)
>>> for _ in range(200):
...     s = step(s, MulticopterParams(), 0.1)
>>> round(s.up_m), s.mode.name, s.landed_state.name
(10, 'HOLD', 'IN_AIR')
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import Enum, IntEnum
from typing import NamedTuple

from sim.uav.wind import CALM, Wind

__all__ = [
    "BatteryWarning",
    "CommandReply",
    "CommandResult",
    "DataLinkLossAction",
    "DescentKind",
    "FlightMode",
    "Impact",
    "LandedState",
    "LocalFrame",
    "LowBatteryAction",
    "MissionItem",
    "MulticopterParams",
    "RtlPhase",
    "VehicleState",
    "arm",
    "attitude_rad",
    "battery_drain_per_s",
    "battery_voltage_v",
    "clear_motor_failure",
    "disarm",
    "drag_constant_kgpm",
    "hold",
    "initial_state",
    "inject_motor_failure",
    "land",
    "return_to_launch",
    "set_battery_fraction",
    "set_current_mission_item",
    "set_link_lost",
    "set_mission",
    "set_mode",
    "start_mission",
    "step",
    "takeoff",
]

WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
GRAVITY_MPS2 = 9.80665


# ---------------------------------------------------------------------------------------- geodesy
@dataclass(frozen=True)
class LocalFrame:
    """Local ENU tangent frame at home, flat-earth approximation (see module docstring).

    >>> f = LocalFrame(45.0, 7.6, 240.0)
    >>> f.to_geodetic(0.0, 0.0, 0.0)
    (45.0, 7.6, 240.0)
    >>> e, n, u = f.to_enu(*f.to_geodetic(100.0, -50.0, 20.0))
    >>> round(e, 6), round(n, 6), round(u, 6)
    (100.0, -50.0, 20.0)
    """

    lat0_deg: float
    lon0_deg: float
    alt0_m: float

    def _radii_m(self) -> tuple[float, float]:
        s = math.sin(math.radians(self.lat0_deg))
        w = 1.0 - WGS84_E2 * s * s
        r_n = WGS84_A_M / math.sqrt(w)                       # prime vertical radius of curvature
        r_m = WGS84_A_M * (1.0 - WGS84_E2) / (w * math.sqrt(w))  # meridional radius of curvature
        return r_m + self.alt0_m, (r_n + self.alt0_m) * math.cos(math.radians(self.lat0_deg))

    def to_geodetic(self, east_m: float, north_m: float, up_m: float) -> tuple[float, float, float]:
        """ENU metres -> (latitude deg, longitude deg, altitude AMSL m)."""
        r_lat, r_lon = self._radii_m()
        return (self.lat0_deg + math.degrees(north_m / r_lat),
                self.lon0_deg + math.degrees(east_m / r_lon),
                self.alt0_m + up_m)

    def to_enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """(latitude deg, longitude deg, altitude AMSL m) -> ENU metres."""
        r_lat, r_lon = self._radii_m()
        return (math.radians(lon_deg - self.lon0_deg) * r_lon,
                math.radians(lat_deg - self.lat0_deg) * r_lat,
                alt_m - self.alt0_m)


# ---------------------------------------------------------------------------------------- enums
class FlightMode(Enum):
    """Flight modes, named after PX4's (AUTO.LOITER is HOLD)."""

    MANUAL = "MANUAL"
    POSCTL = "POSCTL"
    HOLD = "HOLD"
    TAKEOFF = "TAKEOFF"
    LAND = "LAND"
    RTL = "RTL"
    MISSION = "MISSION"


class LandedState(IntEnum):
    """Values of MAV_LANDED_STATE."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class RtlPhase(Enum):
    """Phases of a return to launch."""

    CLIMB = "CLIMB"
    RETURN = "RETURN"
    DESCEND = "DESCEND"


class CommandResult(IntEnum):
    """Outcome of a command; values are MAV_RESULT's."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


class LowBatteryAction(IntEnum):
    """Failsafe below the critical battery level; values are PX4's COM_LOW_BAT_ACT."""

    WARN = 0
    RTL = 1
    LAND = 2


class DataLinkLossAction(IntEnum):
    """Failsafe after the data link has been lost for ``dll_timeout_s``; values are PX4's NAV_DLL_ACT."""

    CONTINUE = 0  # PX4 "disabled": the vehicle goes on with what it was doing (a mission continues)
    HOLD = 1
    RTL = 2
    LAND = 3


class BatteryWarning(IntEnum):
    """Battery warning level the vehicle has announced."""

    NONE = 0
    LOW = 1
    CRITICAL = 2


class DescentKind(Enum):
    """Uncontrolled descent after a motor failure (see the module docstring)."""

    BALLISTIC = "ballistic"
    GLIDE = "glide"
    PARACHUTE = "parachute"


# allowed mode transitions (explicit state machine): armed-in-air may go anywhere; on the ground,
# every mode may be selected, TAKEOFF/MISSION only start climbing when armed.
_ALLOWED: dict[FlightMode, frozenset[FlightMode]] = {m: frozenset(FlightMode) for m in FlightMode}
_HOLDING_MODES = frozenset({FlightMode.HOLD, FlightMode.POSCTL, FlightMode.MANUAL})


# ---------------------------------------------------------------------------------------- data
@dataclass(frozen=True)
class MulticopterParams:
    """Performance and behaviour of the simulated multicopter (PX4 parameter in brackets).

    Speeds m/s, accelerations m/s², altitudes m above home, times s.
    """

    cruise_speed_mps: float = 5.0          # MPC_XY_CRUISE
    max_horizontal_speed_mps: float = 12.0  # MPC_XY_VEL_MAX
    horizontal_accel_mps2: float = 3.0      # MPC_ACC_HOR
    climb_speed_mps: float = 3.0            # MPC_Z_VEL_MAX_UP
    descent_speed_mps: float = 1.5          # MPC_Z_VEL_MAX_DN
    vertical_accel_mps2: float = 4.0        # MPC_ACC_UP_MAX
    land_speed_mps: float = 0.7             # MPC_LAND_SPEED
    land_slow_alt_m: float = 5.0            # below this, LAND descends at land_speed_mps
    yaw_rate_max_radps: float = math.radians(60.0)  # MPC_YAWRAUTO_MAX
    takeoff_alt_m: float = 2.5              # MIS_TAKEOFF_ALT (takeoff with no altitude)
    rtl_return_alt_m: float = 30.0          # RTL_RETURN_ALT
    acceptance_radius_m: float = 2.0        # NAV_ACC_RAD
    altitude_acceptance_m: float = 0.8      # NAV_MC_ALT_RAD
    disarm_after_land_s: float = 2.0        # COM_DISARM_LAND
    disarm_preflight_s: float = 10.0        # COM_DISARM_PRFLT
    battery_cells: int = 4                  # BAT1_N_CELLS
    cell_full_v: float = 4.2                # BAT1_V_CHARGED
    cell_empty_v: float = 3.5               # BAT1_V_EMPTY
    hover_endurance_s: float = 1200.0       # full to empty while flying
    idle_drain_per_s: float = 1.0 / 36000.0  # fraction per second armed on the ground
    load_sag_v: float = 0.4                 # voltage drop under flight load
    critical_battery_frac: float = 0.07     # BAT_CRIT_THR: failsafe action; arming denied below
    low_battery_frac: float = 0.15          # BAT_LOW_THR: warning
    low_battery_action: LowBatteryAction = LowBatteryAction.RTL  # COM_LOW_BAT_ACT
    airspeed_drain_factor: float = 0.5      # extra drain at max_horizontal_speed_mps airspeed (x hover)
    wind_estimate_tau_s: float = 1.0        # lag of the controller's wind estimate
    dll_action: DataLinkLossAction = DataLinkLossAction.CONTINUE  # NAV_DLL_ACT
    dll_timeout_s: float = 10.0             # COM_DL_LOSS_T
    mass_kg: float = 1.5                    # take-off mass (ballistic descent)
    frontal_area_m2: float = 0.04           # area facing the airflow in a fall
    drag_coefficient: float = 0.7           # Cd of the falling airframe
    air_density_kgpm3: float = 1.225        # ISA sea level
    failure_descent_rate_mps: float = 5.0   # GLIDE / PARACHUTE descent rate after a motor failure
    max_step_s: float = 0.05                # integration sub-step

    def __post_init__(self) -> None:
        for name in ("cruise_speed_mps", "horizontal_accel_mps2", "climb_speed_mps", "descent_speed_mps",
                     "vertical_accel_mps2", "land_speed_mps", "hover_endurance_s", "max_step_s",
                     "max_horizontal_speed_mps", "wind_estimate_tau_s", "dll_timeout_s", "mass_kg",
                     "failure_descent_rate_mps"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("frontal_area_m2", "drag_coefficient", "air_density_kgpm3", "airspeed_drain_factor"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 <= self.critical_battery_frac <= self.low_battery_frac <= 1.0:
            raise ValueError("need 0 <= critical_battery_frac <= low_battery_frac <= 1, got "
                             f"{self.critical_battery_frac}, {self.low_battery_frac}")
        object.__setattr__(self, "low_battery_action", LowBatteryAction(self.low_battery_action))
        object.__setattr__(self, "dll_action", DataLinkLossAction(self.dll_action))


@dataclass(frozen=True)
class MissionItem:
    """One mission item as MISSION_ITEM_INT carries it, with the position in degrees / metres.

    ``frame`` is the MAV_FRAME value (3/6 = relative altitude, 0/5 = AMSL, 2 = mission/no position).
    """

    seq: int
    command: int
    frame: int = 6
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = math.nan
    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_m: float = 0.0
    autocontinue: bool = True
    mission_type: int = 0


# MAV_CMD ids the mission executor understands
CMD_NAV_WAYPOINT = 16
CMD_NAV_LOITER_UNLIM = 17
CMD_NAV_RETURN_TO_LAUNCH = 20
CMD_NAV_LAND = 21
CMD_NAV_TAKEOFF = 22
CMD_DO_CHANGE_SPEED = 178
_AMSL_FRAMES = frozenset({0, 5})
_RELATIVE_FRAMES = frozenset({3, 6})


@dataclass(frozen=True)
class Impact:
    """Where and how an uncontrolled descent hit the ground.

    ``time_s`` is the simulated time of the impact (``VehicleState.time_s`` clock),
    ``failure_time_s`` / ``failure_enu_m`` when and where (ENU at home) the descent started;
    ``speed_mps`` is the ground-relative impact speed, split into horizontal and vertical (down > 0).
    """

    lat_deg: float
    lon_deg: float
    speed_mps: float
    time_s: float
    east_m: float
    north_m: float
    horizontal_speed_mps: float
    vertical_speed_mps: float
    descent: DescentKind
    failure_time_s: float
    failure_enu_m: tuple[float, float, float]

    @property
    def fall_time_s(self) -> float:
        """Time from the failure to the impact."""
        return self.time_s - self.failure_time_s

    @property
    def distance_m(self) -> float:
        """Horizontal distance from the failure point to the impact."""
        return math.hypot(self.east_m - self.failure_enu_m[0], self.north_m - self.failure_enu_m[1])


@dataclass(frozen=True)
class VehicleState:
    """Complete simulated vehicle state at ``time_s`` (ENU at home, see module docstring)."""

    frame: LocalFrame
    time_s: float = 0.0
    east_m: float = 0.0
    north_m: float = 0.0
    up_m: float = 0.0
    ve_mps: float = 0.0
    vn_mps: float = 0.0
    vu_mps: float = 0.0
    ae_mps2: float = 0.0
    an_mps2: float = 0.0
    heading_rad: float = 0.0
    armed: bool = False
    mode: FlightMode = FlightMode.HOLD
    landed_state: LandedState = LandedState.ON_GROUND
    battery_frac: float = 1.0
    target_enu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rtl_phase: RtlPhase = RtlPhase.CLIMB
    on_ground_armed_s: float = 0.0
    flight_time_s: float = 0.0
    speed_override_mps: float | None = None
    mission: tuple[MissionItem, ...] = field(default_factory=tuple)
    mission_current: int = 0
    mission_reached_seq: int = -1
    mission_hold_until_s: float | None = None
    mission_finished: bool = False
    air_ve_mps: float = 0.0                 # air-relative velocity the controller holds (ENU)
    air_vn_mps: float = 0.0
    wind_est_e_mps: float = 0.0             # the controller's wind estimate (ENU)
    wind_est_n_mps: float = 0.0
    battery_warning: BatteryWarning = BatteryWarning.NONE
    motor_failure: DescentKind | None = None
    failure_descent_rate_mps: float = 0.0
    failure_start: tuple[float, float, float, float] | None = None  # (time_s, east, north, up)
    impact: Impact | None = None
    link_lost_since_s: float | None = None
    dll_failsafe_done: bool = False

    @property
    def on_ground(self) -> bool:
        """True when the vehicle rests on the ground."""
        return self.landed_state == LandedState.ON_GROUND

    def geodetic(self) -> tuple[float, float, float]:
        """(lat deg, lon deg, alt AMSL m) of the vehicle."""
        return self.frame.to_geodetic(self.east_m, self.north_m, self.up_m)


class CommandReply(NamedTuple):
    """Result of a command on the vehicle, with the reason shown to the operator (STATUSTEXT)."""

    result: CommandResult
    text: str = ""


_OK = CommandReply(CommandResult.ACCEPTED)
_Reply = tuple[VehicleState, CommandReply]


def initial_state(params: MulticopterParams, frame: LocalFrame | None = None) -> VehicleState:
    """Disarmed on the ground at home in HOLD with a full battery.

    >>> initial_state(MulticopterParams()).landed_state.name
    'ON_GROUND'
    """
    del params
    return VehicleState(frame=frame if frame is not None else LocalFrame(0.0, 0.0, 0.0))


# ---------------------------------------------------------------------------------------- derived
def battery_voltage_v(state: VehicleState, params: MulticopterParams) -> float:
    """Pack voltage: linear between empty and full cell voltage, minus a sag in flight.

    >>> battery_voltage_v(initial_state(MulticopterParams()), MulticopterParams())
    16.8
    """
    cell = params.cell_empty_v + (params.cell_full_v - params.cell_empty_v) * state.battery_frac
    sag = params.load_sag_v if not state.on_ground and state.armed else 0.0
    return round(params.battery_cells * cell - sag, 6)


def drag_constant_kgpm(params: MulticopterParams) -> float:
    """The constant ``c = 0.5 rho Cd A`` (kg/m) of the quadratic drag of a falling airframe (3.3).

    >>> round(drag_constant_kgpm(MulticopterParams()), 6)
    0.01715
    """
    return 0.5 * params.air_density_kgpm3 * params.drag_coefficient * params.frontal_area_m2


def battery_drain_per_s(state: VehicleState, params: MulticopterParams) -> float:
    """Fraction of the battery used per second in the current state (see the module docstring).

    >>> p = MulticopterParams()
    >>> battery_drain_per_s(initial_state(p), p)                # disarmed
    0.0
    """
    if not state.armed:
        return 0.0
    if state.on_ground:
        return params.idle_drain_per_s
    airspeed = math.hypot(state.air_ve_mps, state.air_vn_mps) / params.max_horizontal_speed_mps
    return (1.0 + params.airspeed_drain_factor * airspeed * airspeed) / params.hover_endurance_s


def attitude_rad(state: VehicleState) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in radians implied by the horizontal acceleration (coordinated multicopter).

    Tilting forward (nose down, negative pitch) accelerates forward.

    >>> attitude_rad(initial_state(MulticopterParams()))
    (0.0, 0.0, 0.0)
    """
    c, s = math.cos(state.heading_rad), math.sin(state.heading_rad)
    a_fwd = state.an_mps2 * c + state.ae_mps2 * s
    a_right = -state.an_mps2 * s + state.ae_mps2 * c
    pitch = -math.atan2(a_fwd, GRAVITY_MPS2)
    roll = math.atan2(a_right, GRAVITY_MPS2)
    return roll + 0.0, pitch + 0.0, state.heading_rad


# ---------------------------------------------------------------------------------------- commands
def _motor_failed(state: VehicleState) -> CommandReply | None:
    if state.motor_failure is None:
        return None
    return CommandReply(CommandResult.FAILED, "Command failed: motor failure")


def _battery_critical(state: VehicleState, params: MulticopterParams, what: str) -> CommandReply | None:
    if state.battery_frac >= params.critical_battery_frac:
        return None
    return CommandReply(CommandResult.DENIED, f"{what} denied: battery critically low")


def arm(state: VehicleState, params: MulticopterParams, *, force: bool = False) -> _Reply:
    """Arm the motors (on the ground, not in LAND/RTL, battery above critical unless forced).

    Always refused while a motor has failed.
    """
    if (failed := _motor_failed(state)) is not None:
        return state, failed
    if state.armed:
        return state, _OK
    if not force:
        if state.mode in (FlightMode.LAND, FlightMode.RTL):
            return state, CommandReply(CommandResult.TEMPORARILY_REJECTED,
                                       f"Arming denied: not in {state.mode.value}")
        if state.battery_frac < params.critical_battery_frac:
            return state, CommandReply(CommandResult.DENIED, "Arming denied: battery critically low")
    return replace(state, armed=True, on_ground_armed_s=0.0), _OK


def disarm(state: VehicleState, params: MulticopterParams, *, force: bool = False) -> _Reply:
    """Disarm; refused in the air unless forced (then the vehicle falls: it is a simulator)."""
    del params
    if not state.armed:
        return state, _OK
    if not state.on_ground and not force:
        return state, CommandReply(CommandResult.TEMPORARILY_REJECTED, "Disarming denied: not landed")
    return _disarmed(state), _OK


def takeoff(state: VehicleState, params: MulticopterParams, altitude_rel_m: float | None = None
            ) -> tuple[VehicleState, CommandReply]:
    """Climb to ``altitude_rel_m`` above home (``params.takeoff_alt_m`` when None/NaN), then HOLD."""
    if (failed := _motor_failed(state)) is not None:
        return state, failed
    if (low := _battery_critical(state, params, "Takeoff")) is not None:
        return state, low
    if not state.armed:
        return state, CommandReply(CommandResult.DENIED, "Takeoff denied: disarmed")
    no_alt = altitude_rel_m is None or not math.isfinite(altitude_rel_m)
    alt = params.takeoff_alt_m if no_alt or altitude_rel_m is None else altitude_rel_m
    if alt <= 0.5:
        return state, CommandReply(CommandResult.DENIED, f"Takeoff denied: altitude {alt:.1f} m too low")
    landed = LandedState.TAKEOFF if state.on_ground else state.landed_state
    return replace(state, mode=FlightMode.TAKEOFF, landed_state=landed,
                   target_enu_m=(state.east_m, state.north_m, float(alt))), _OK


def land(state: VehicleState, params: MulticopterParams, east_m: float | None = None,
         north_m: float | None = None) -> tuple[VehicleState, CommandReply]:
    """Land at the given ENU point (current position when None)."""
    del params
    if (failed := _motor_failed(state)) is not None:
        return state, failed
    e = state.east_m if east_m is None or not math.isfinite(east_m) else east_m
    n = state.north_m if north_m is None or not math.isfinite(north_m) else north_m
    return replace(state, mode=FlightMode.LAND, target_enu_m=(e, n, 0.0)), _OK


def hold(state: VehicleState, params: MulticopterParams) -> tuple[VehicleState, CommandReply]:
    """Hold the current position (PX4 AUTO.LOITER)."""
    return set_mode(state, params, FlightMode.HOLD)


def return_to_launch(state: VehicleState, params: MulticopterParams) -> tuple[VehicleState, CommandReply]:
    """Climb to the return altitude if lower, fly home, land."""
    del params
    if (failed := _motor_failed(state)) is not None:
        return state, failed
    return replace(state, mode=FlightMode.RTL, rtl_phase=RtlPhase.CLIMB,
                   target_enu_m=(state.east_m, state.north_m, state.up_m)), _OK


def set_mode(state: VehicleState, params: MulticopterParams, mode: FlightMode) -> _Reply:
    """Switch flight mode as a ground station would (DO_SET_MODE / SET_MODE)."""
    if (failed := _motor_failed(state)) is not None:
        return state, failed
    if mode in (FlightMode.TAKEOFF, FlightMode.MISSION) and mode != state.mode and (
            low := _battery_critical(state, params, f"{mode.value}")) is not None:
        return state, low
    if mode not in _ALLOWED[state.mode]:
        return state, CommandReply(CommandResult.DENIED, f"Mode change to {mode.value} denied")
    if mode == state.mode:
        return state, _OK
    if mode == FlightMode.TAKEOFF:
        return takeoff(state, params, None)
    if mode == FlightMode.LAND:
        return land(state, params)
    if mode == FlightMode.RTL:
        return return_to_launch(state, params)
    if mode == FlightMode.MISSION:
        return start_mission(state, params, state.mission_current)
    return replace(state, mode=mode, target_enu_m=(state.east_m, state.north_m, state.up_m)), _OK


def set_mission(state: VehicleState, items: tuple[MissionItem, ...]) -> VehicleState:
    """Replace the stored mission (after an upload); the current item goes back to 0.

    A vehicle flying the old mission holds where it is, as PX4 does on a new upload.
    """
    new = replace(state, mission=tuple(items), mission_current=0, mission_reached_seq=-1,
                  mission_hold_until_s=None, mission_finished=False)
    if state.mode == FlightMode.MISSION:
        new = replace(new, mode=FlightMode.HOLD, target_enu_m=(state.east_m, state.north_m, state.up_m))
    return new


def set_current_mission_item(state: VehicleState, seq: int) -> tuple[VehicleState, CommandReply]:
    """Jump to mission item ``seq`` (MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT)."""
    if not 0 <= seq < len(state.mission):
        return state, CommandReply(CommandResult.DENIED, f"Mission item {seq} does not exist")
    return replace(state, mission_current=seq, mission_hold_until_s=None, mission_finished=False), _OK


def start_mission(state: VehicleState, params: MulticopterParams, first_seq: int = 0
                  ) -> tuple[VehicleState, CommandReply]:
    """Fly the stored mission from item ``first_seq`` (MAV_CMD_MISSION_START or AUTO.MISSION).

    A TAKEOFF item started while airborne at or above its altitude counts as reached at once (no
    descent to it), so a mission replaced in flight can be resumed at any item.
    """
    if (failed := _motor_failed(state)) is not None:
        return state, failed
    if (low := _battery_critical(state, params, "Mission start")) is not None:
        return state, low
    if not state.mission:
        return state, CommandReply(CommandResult.DENIED, "Mission start denied: no mission")
    if not 0 <= first_seq < len(state.mission):
        return state, CommandReply(CommandResult.DENIED, f"Mission item {first_seq} does not exist")
    return replace(state, mode=FlightMode.MISSION, mission_current=first_seq, mission_hold_until_s=None,
                   mission_finished=False, target_enu_m=(state.east_m, state.north_m, state.up_m)), _OK


# ---------------------------------------------------------------------------------------- failures
def inject_motor_failure(state: VehicleState, params: MulticopterParams,
                         descent: DescentKind | str = DescentKind.BALLISTIC,
                         descent_rate_mps: float | None = None) -> VehicleState:
    """A motor fails: from now on the vehicle descends uncontrolled until it hits the ground.

    ``descent_rate_mps`` (GLIDE / PARACHUTE; default ``params.failure_descent_rate_mps``) is the
    constant sink rate. On the ground the vehicle is simply disarmed (it cannot arm until
    :func:`clear_motor_failure`).

    >>> p = MulticopterParams()
    >>> s = inject_motor_failure(initial_state(p), p)
    >>> s.motor_failure.name, s.armed, arm(s, p)[1].result.name
    ('BALLISTIC', False, 'FAILED')
    """
    kind = DescentKind(descent)
    rate = params.failure_descent_rate_mps if descent_rate_mps is None else float(descent_rate_mps)
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"descent_rate_mps must be > 0, got {descent_rate_mps}")
    s = replace(state, motor_failure=kind, failure_descent_rate_mps=rate, impact=None,
                failure_start=(state.time_s, state.east_m, state.north_m, state.up_m))
    if s.on_ground:
        return _disarmed(s) if s.armed else s
    if kind == DescentKind.PARACHUTE:
        s = replace(s, air_ve_mps=0.0, air_vn_mps=0.0)
    return s


def clear_motor_failure(state: VehicleState) -> VehicleState:
    """The motor works again: on the ground the vehicle may arm; in the air it recovers in HOLD.

    >>> p = MulticopterParams()
    >>> clear_motor_failure(inject_motor_failure(initial_state(p), p)).motor_failure is None
    True
    """
    s = replace(state, motor_failure=None, failure_start=None)
    if state.motor_failure is not None and not s.on_ground:
        s = replace(s, armed=True, mode=FlightMode.HOLD, target_enu_m=(s.east_m, s.north_m, s.up_m))
    return s


def set_battery_fraction(state: VehicleState, fraction: float) -> VehicleState:
    """Set the remaining battery (0..1), e.g. a failure injection; failsafes follow at the next step.

    >>> set_battery_fraction(initial_state(MulticopterParams()), 0.3).battery_frac
    0.3
    """
    if not (math.isfinite(fraction) and 0.0 <= fraction <= 1.0):
        raise ValueError(f"fraction must be in [0, 1], got {fraction}")
    return replace(state, battery_frac=float(fraction))


def set_link_lost(state: VehicleState, lost: bool) -> VehicleState:
    """Mark the data link lost (from now) or back; the ``dll_action`` failsafe runs after the timeout.

    >>> s = set_link_lost(initial_state(MulticopterParams()), True)
    >>> s.link_lost_since_s, set_link_lost(s, False).link_lost_since_s is None
    (0.0, True)
    """
    if not lost:
        return replace(state, link_lost_since_s=None, dll_failsafe_done=False)
    if state.link_lost_since_s is not None:
        return state
    return replace(state, link_lost_since_s=state.time_s, dll_failsafe_done=False)


def _disarmed(state: VehicleState) -> VehicleState:
    ending = (FlightMode.LAND, FlightMode.RTL, FlightMode.TAKEOFF)
    mode = FlightMode.HOLD if state.mode in ending else state.mode
    return replace(state, armed=False, mode=mode, on_ground_armed_s=0.0, ve_mps=0.0, vn_mps=0.0,
                   air_ve_mps=0.0, air_vn_mps=0.0,
                   vu_mps=min(state.vu_mps, 0.0) if not state.on_ground else 0.0,
                   target_enu_m=(state.east_m, state.north_m, 0.0 if state.on_ground else state.up_m))


# ---------------------------------------------------------------------------------------- dynamics
def _approach_speed(distance_m: float, v_max_mps: float, accel_mps2: float) -> float:
    """Speed that reaches ``distance_m`` without overshoot: min(v_max, sqrt(2 a d), gain·d)."""
    return min(v_max_mps, math.sqrt(2.0 * accel_mps2 * distance_m), 1.0 * distance_m)


def _limit(value: float, bound: float) -> float:
    return max(-bound, min(bound, value))


def _item_target_enu(state: VehicleState, item: MissionItem) -> tuple[float, float, float]:
    e, n, _ = state.frame.to_enu(item.lat_deg, item.lon_deg, state.frame.alt0_m)
    up = item.alt_m - state.frame.alt0_m if item.frame in _AMSL_FRAMES else item.alt_m
    no_position = item.lat_deg == 0.0 and item.lon_deg == 0.0
    if no_position or not (math.isfinite(item.lat_deg) and math.isfinite(item.lon_deg)):
        e, n = state.east_m, state.north_m  # no position: here
    return e, n, up


def _mission_guidance(state: VehicleState, params: MulticopterParams) -> VehicleState:
    """Advance the mission executor and set the target for the current item."""
    s = state
    for _ in range(len(s.mission) + 1):  # skip through non-navigation items in one step
        if s.mission_finished or not 0 <= s.mission_current < len(s.mission):
            if not s.on_ground:
                return replace(s, mode=FlightMode.HOLD, mission_finished=True,
                               target_enu_m=(s.east_m, s.north_m, s.up_m))
            return replace(s, mission_finished=True)
        item = s.mission[s.mission_current]
        if item.command == CMD_DO_CHANGE_SPEED:
            speed = item.param2 if item.param2 > 0 else None
            s = _reached(replace(s, speed_override_mps=speed), item)
            continue
        if item.command not in (CMD_NAV_WAYPOINT, CMD_NAV_TAKEOFF, CMD_NAV_LAND, CMD_NAV_RETURN_TO_LAUNCH,
                                CMD_NAV_LOITER_UNLIM):
            s = _reached(s, item)  # unsupported DO_/condition items are skipped
            continue
        if not s.armed:
            return s
        if item.command == CMD_NAV_RETURN_TO_LAUNCH:
            s2, _ = return_to_launch(s, params)
            return _reached(s2, item)
        e, n, up = _item_target_enu(s, item)
        if item.command == CMD_NAV_TAKEOFF:
            # climb vertically from where the vehicle left the ground
            e, n = (s.east_m, s.north_m) if s.on_ground else (s.target_enu_m[0], s.target_enu_m[1])
            up = up if up > 0.5 else params.takeoff_alt_m
            if not s.on_ground and s.up_m >= up - params.altitude_acceptance_m:
                # airborne at or above the takeoff altitude (e.g. a mission replaced in flight and
                # resumed at its TAKEOFF item): reached at once, never descend to it
                s = _reached(replace(s, landed_state=LandedState.IN_AIR), item)
                continue
            if s.on_ground:
                s = replace(s, landed_state=LandedState.TAKEOFF)
            s = replace(s, target_enu_m=(e, n, up))
            if abs(s.up_m - up) < params.altitude_acceptance_m:
                s = _reached(replace(s, landed_state=LandedState.IN_AIR), item)
                continue
            return s
        if item.command == CMD_NAV_LAND:
            s = replace(s, target_enu_m=(e, n, 0.0))
            if s.on_ground and s.landed_state == LandedState.ON_GROUND and s.flight_time_s > 0:
                return _reached(replace(s, mission_finished=True), item)
            return s
        s = replace(s, target_enu_m=(e, n, up))
        if item.command == CMD_NAV_LOITER_UNLIM:
            return s
        horizontal = math.hypot(e - s.east_m, n - s.north_m)
        radius = item.param2 if item.param2 > 0 else params.acceptance_radius_m
        if horizontal <= radius and abs(up - s.up_m) <= params.altitude_acceptance_m:
            until = s.mission_hold_until_s
            if until is None:
                until = s.time_s + max(item.param1, 0.0)
                s = replace(s, mission_hold_until_s=until)
            if s.time_s >= until:
                s = _reached(s, item)
                if not item.autocontinue:
                    return replace(s, mode=FlightMode.HOLD, target_enu_m=(e, n, up))
                continue
        return s
    return s


def _reached(state: VehicleState, item: MissionItem) -> VehicleState:
    nxt = state.mission_current + 1
    return replace(state, mission_reached_seq=item.seq, mission_current=nxt, mission_hold_until_s=None,
                   mission_finished=nxt >= len(state.mission))


def _guidance(state: VehicleState, params: MulticopterParams) -> VehicleState:
    """Mode logic: choose the position target, switch phases/modes when targets are reached."""
    s = state
    if s.mode == FlightMode.TAKEOFF:
        if abs(s.up_m - s.target_enu_m[2]) < params.altitude_acceptance_m * 0.5:
            s = replace(s, mode=FlightMode.HOLD, landed_state=LandedState.IN_AIR)
    elif s.mode == FlightMode.RTL:
        e, n, _ = s.target_enu_m
        if s.rtl_phase == RtlPhase.CLIMB:
            up = max(s.target_enu_m[2], params.rtl_return_alt_m)
            if s.on_ground:
                return s  # RTL selected on the ground: nothing to do
            s = replace(s, target_enu_m=(e, n, up))
            if abs(s.up_m - up) < params.altitude_acceptance_m:
                s = replace(s, rtl_phase=RtlPhase.RETURN, target_enu_m=(0.0, 0.0, up))
        elif s.rtl_phase == RtlPhase.RETURN:
            s = replace(s, target_enu_m=(0.0, 0.0, s.target_enu_m[2]))
            if math.hypot(s.east_m, s.north_m) < 0.5 and math.hypot(s.ve_mps, s.vn_mps) < 0.5:
                s = replace(s, rtl_phase=RtlPhase.DESCEND, target_enu_m=(0.0, 0.0, 0.0))
    elif s.mode == FlightMode.MISSION:
        s = _mission_guidance(s, params)
    return s


def _descending_to_ground(state: VehicleState) -> bool:
    if state.mode == FlightMode.LAND:
        return True
    if state.mode == FlightMode.RTL and state.rtl_phase == RtlPhase.DESCEND:
        return True
    if state.mode == FlightMode.MISSION and 0 <= state.mission_current < len(state.mission):
        return state.mission[state.mission_current].command == CMD_NAV_LAND
    return False


def _resting(state: VehicleState, dt_s: float, **changes: object) -> VehicleState:
    return replace(state, ve_mps=0.0, vn_mps=0.0, vu_mps=0.0, ae_mps2=0.0, an_mps2=0.0, air_ve_mps=0.0,
                   air_vn_mps=0.0, wind_est_e_mps=0.0, wind_est_n_mps=0.0, time_s=state.time_s + dt_s,
                   **changes)  # type: ignore[arg-type]


def _integrate(state: VehicleState, params: MulticopterParams, dt_s: float, wind: Wind) -> VehicleState:
    s = state
    if s.motor_failure is not None and not s.on_ground:
        return _uncontrolled_descent(s, params, dt_s, wind)
    climbing = s.mode in (FlightMode.TAKEOFF, FlightMode.MISSION) and s.target_enu_m[2] > 0.3
    flying = not s.on_ground or climbing
    if not s.armed and s.on_ground:
        return _resting(s, dt_s)
    if not s.armed:  # forced disarm in the air: free fall
        vu = s.vu_mps - GRAVITY_MPS2 * dt_s
        up = s.up_m + vu * dt_s
        if up <= 0.0:
            return _resting(s, dt_s, up_m=0.0, landed_state=LandedState.ON_GROUND)
        return replace(s, up_m=up, vu_mps=vu, time_s=s.time_s + dt_s)
    if not flying:
        return _resting(s, dt_s)

    # wind: the air moves the vehicle once it has left the ground (module docstring)
    w0e, w0n = wind.velocity_enu_mps(s.time_s)
    w1e, w1n = wind.velocity_enu_mps(s.time_s + dt_s)
    gain = min(1.0, dt_s / params.wind_estimate_tau_s)
    west_e = s.wind_est_e_mps + (w0e - s.wind_est_e_mps) * gain
    west_n = s.wind_est_n_mps + (w0n - s.wind_est_n_mps) * gain

    te, tn, tu = s.target_enu_m
    # horizontal: saturated approach velocity over the ground ...
    de, dn = te - s.east_m, tn - s.north_m
    dist = math.hypot(de, dn)
    v_cap = min(s.speed_override_mps or params.cruise_speed_mps, params.max_horizontal_speed_mps)
    if dist > 1e-6:
        v_mag = _approach_speed(dist, v_cap, params.horizontal_accel_mps2)
        ve_des, vn_des = v_mag * de / dist, v_mag * dn / dist
    else:
        ve_des = vn_des = 0.0
    # ... flown as an air velocity compensating the estimated wind, within the tilt limit ...
    ae_cmd, an_cmd = ve_des - west_e, vn_des - west_n
    cmd = math.hypot(ae_cmd, an_cmd)
    if cmd > params.max_horizontal_speed_mps:
        ae_cmd, an_cmd = (ae_cmd * params.max_horizontal_speed_mps / cmd,
                          an_cmd * params.max_horizontal_speed_mps / cmd)
    # ... and reached within the acceleration limit
    dve, dvn = ae_cmd - s.air_ve_mps, an_cmd - s.air_vn_mps
    dv = math.hypot(dve, dvn)
    dv_max = params.horizontal_accel_mps2 * dt_s
    if dv > dv_max:
        dve, dvn = dve * dv_max / dv, dvn * dv_max / dv
    air_ve, air_vn = s.air_ve_mps + dve, s.air_vn_mps + dvn
    ve, vn = air_ve + w1e, air_vn + w1n

    # vertical
    if _descending_to_ground(s):
        vu_des = -(params.descent_speed_mps if s.up_m > params.land_slow_alt_m else params.land_speed_mps)
    else:
        du = tu - s.up_m
        bound = params.climb_speed_mps if du > 0 else params.descent_speed_mps
        vu_des = math.copysign(_approach_speed(abs(du), bound, params.vertical_accel_mps2), du)
    vu = s.vu_mps + _limit(vu_des - s.vu_mps, params.vertical_accel_mps2 * dt_s)

    east = s.east_m + 0.5 * (s.ve_mps + ve) * dt_s
    north = s.north_m + 0.5 * (s.vn_mps + vn) * dt_s
    up = s.up_m + 0.5 * (s.vu_mps + vu) * dt_s
    landed = s.landed_state
    if up > 0.05 and landed == LandedState.ON_GROUND:
        climb_modes = (FlightMode.TAKEOFF, FlightMode.MISSION)
        landed = LandedState.TAKEOFF if s.mode in climb_modes else LandedState.IN_AIR
    if up <= 0.0:
        up, vu = 0.0, max(vu, 0.0)
        if _descending_to_ground(s) or landed == LandedState.LANDING:
            landed, ve, vn, air_ve, air_vn = LandedState.ON_GROUND, 0.0, 0.0, 0.0, 0.0
        else:  # still on the ground, not climbing yet: the wind does not slide it
            ve, vn, air_ve, air_vn = 0.0, 0.0, 0.0, 0.0
            east, north = s.east_m, s.north_m

    elif _descending_to_ground(s) and landed != LandedState.ON_GROUND:
        landed = LandedState.LANDING
    elif landed == LandedState.LANDING:
        landed = LandedState.IN_AIR

    # heading follows the horizontal velocity, rate-limited
    heading = s.heading_rad
    if math.hypot(ve, vn) > 1.0:
        want = math.atan2(ve, vn)
        err = (want - heading + math.pi) % (2.0 * math.pi) - math.pi
        heading = (heading + _limit(err, params.yaw_rate_max_radps * dt_s)) % (2.0 * math.pi)

    return replace(s, east_m=east, north_m=north, up_m=up, ve_mps=ve, vn_mps=vn, vu_mps=vu,
                   air_ve_mps=air_ve, air_vn_mps=air_vn, wind_est_e_mps=west_e, wind_est_n_mps=west_n,
                   ae_mps2=dve / dt_s, an_mps2=dvn / dt_s, heading_rad=heading,
                   landed_state=landed, time_s=s.time_s + dt_s)


_Vec6 = tuple[float, float, float, float, float, float]


def _ballistic_rhs(y: _Vec6, wind_en: tuple[float, float], k_per_m: float) -> _Vec6:
    """d/dt (e, n, u, ve, vn, vu) of m dv/dt = m g - c |v - w| (v - w), with k = c / m (3.3)."""
    _, _, _, ve, vn, vu = y
    re, rn = ve - wind_en[0], vn - wind_en[1]
    speed = math.sqrt(re * re + rn * rn + vu * vu)
    return ve, vn, vu, -k_per_m * speed * re, -k_per_m * speed * rn, -GRAVITY_MPS2 - k_per_m * speed * vu


def _rk4(y: _Vec6, h: float, winds: tuple[tuple[float, float], ...], k: float) -> _Vec6:
    def add(a: _Vec6, b: _Vec6, f: float) -> _Vec6:
        return tuple(x + f * d for x, d in zip(a, b, strict=True))  # type: ignore[return-value]

    k1 = _ballistic_rhs(y, winds[0], k)
    k2 = _ballistic_rhs(add(y, k1, h / 2), winds[1], k)
    k3 = _ballistic_rhs(add(y, k2, h / 2), winds[1], k)
    k4 = _ballistic_rhs(add(y, k3, h), winds[2], k)
    return tuple(y[i] + h / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])  # type: ignore[return-value]
                 for i in range(6))


def _uncontrolled_descent(s: VehicleState, params: MulticopterParams, h: float, wind: Wind) -> VehicleState:
    """One sub-step of the descent after a motor failure, ending at the ground with an :class:`Impact`."""
    w0 = wind.velocity_enu_mps(s.time_s)
    w1 = wind.velocity_enu_mps(s.time_s + h)
    y0: _Vec6 = (s.east_m, s.north_m, s.up_m, s.ve_mps, s.vn_mps, s.vu_mps)
    if s.motor_failure == DescentKind.BALLISTIC:
        wm = wind.velocity_enu_mps(s.time_s + h / 2)
        y1 = _rk4(y0, h, (w0, wm, w1), drag_constant_kgpm(params) / params.mass_kg)
        air_ve, air_vn = y1[3] - w1[0], y1[4] - w1[1]
    else:  # GLIDE keeps its air velocity, PARACHUTE has none (zeroed at the failure): drift with the wind
        air_ve, air_vn = s.air_ve_mps, s.air_vn_mps
        ve, vn, vu = air_ve + w1[0], air_vn + w1[1], -s.failure_descent_rate_mps
        y1 = (s.east_m + 0.5 * (s.ve_mps + ve) * h, s.north_m + 0.5 * (s.vn_mps + vn) * h,
              s.up_m + 0.5 * (s.vu_mps + vu) * h, ve, vn, vu)
    if y1[2] > 0.0:
        return replace(s, east_m=y1[0], north_m=y1[1], up_m=y1[2], ve_mps=y1[3], vn_mps=y1[4], vu_mps=y1[5],
                       air_ve_mps=air_ve, air_vn_mps=air_vn, ae_mps2=(y1[3] - s.ve_mps) / h,
                       an_mps2=(y1[4] - s.vn_mps) / h, landed_state=LandedState.IN_AIR, time_s=s.time_s + h)
    # ground contact inside the sub-step: interpolate to up == 0
    f = s.up_m / (s.up_m - y1[2]) if s.up_m > y1[2] else 1.0
    e, n, ve, vn, vu = (y0[i] + f * (y1[i] - y0[i]) for i in (0, 1, 3, 4, 5))
    lat, lon, _ = s.frame.to_geodetic(e, n, 0.0)
    start = s.failure_start if s.failure_start is not None else (s.time_s, s.east_m, s.north_m, s.up_m)
    impact = Impact(lat_deg=lat, lon_deg=lon, speed_mps=math.sqrt(ve * ve + vn * vn + vu * vu),
                    time_s=s.time_s + f * h, east_m=e, north_m=n, horizontal_speed_mps=math.hypot(ve, vn),
                    vertical_speed_mps=-vu, descent=s.motor_failure or DescentKind.BALLISTIC,
                    failure_time_s=start[0], failure_enu_m=(start[1], start[2], start[3]))
    landed = replace(s, east_m=e, north_m=n, up_m=0.0, landed_state=LandedState.ON_GROUND, impact=impact)
    return _resting(replace(_disarmed(landed), mode=FlightMode.HOLD), h)


def _battery_warning(frac: float, params: MulticopterParams) -> BatteryWarning:
    if frac < params.critical_battery_frac:
        return BatteryWarning.CRITICAL
    if frac < params.low_battery_frac:
        return BatteryWarning.LOW
    return BatteryWarning.NONE


def _failsafes(state: VehicleState, params: MulticopterParams) -> VehicleState:
    """Battery (COM_LOW_BAT_ACT) and data-link-loss (NAV_DLL_ACT) failsafes, each run once."""
    s = state
    in_flight = s.armed and not s.on_ground and s.motor_failure is None
    level = _battery_warning(s.battery_frac, params)
    if level != s.battery_warning:
        rising = level > s.battery_warning
        s = replace(s, battery_warning=level)
        if rising and level == BatteryWarning.CRITICAL and in_flight:
            if params.low_battery_action == LowBatteryAction.RTL and s.mode not in (FlightMode.RTL,
                                                                                    FlightMode.LAND):
                s, _ = return_to_launch(s, params)
            elif params.low_battery_action == LowBatteryAction.LAND and s.mode != FlightMode.LAND:
                s, _ = land(s, params)
    lost = s.link_lost_since_s
    if lost is not None and not s.dll_failsafe_done and s.time_s - lost >= params.dll_timeout_s:
        s = replace(s, dll_failsafe_done=True)
        if in_flight and params.dll_action == DataLinkLossAction.HOLD:
            s, _ = hold(s, params)
        elif in_flight and params.dll_action == DataLinkLossAction.RTL and s.mode != FlightMode.RTL:
            s, _ = return_to_launch(s, params)
        elif in_flight and params.dll_action == DataLinkLossAction.LAND and s.mode != FlightMode.LAND:
            s, _ = land(s, params)
    return s


def _housekeeping(state: VehicleState, params: MulticopterParams, dt_s: float) -> VehicleState:
    """Battery drain and failsafes, flight time, auto-disarm after landing and before takeoff."""
    s = state
    if s.armed:
        s = replace(s, battery_frac=max(0.0, s.battery_frac - battery_drain_per_s(s, params) * dt_s))
    s = _failsafes(s, params)
    if s.armed and not s.on_ground:
        s = replace(s, flight_time_s=s.flight_time_s + dt_s, on_ground_armed_s=0.0)
    elif s.armed and s.on_ground:
        s = replace(s, on_ground_armed_s=s.on_ground_armed_s + dt_s)
        waiting_to_climb = s.mode == FlightMode.TAKEOFF or (
            s.mode == FlightMode.MISSION and not s.mission_finished)
        limit = params.disarm_after_land_s if s.flight_time_s > 0 else params.disarm_preflight_s
        if not waiting_to_climb and s.on_ground_armed_s >= limit:
            s = _disarmed(s)
            if s.mode == FlightMode.MISSION:
                s = replace(s, mode=FlightMode.HOLD)
            s = replace(s, flight_time_s=0.0)
    return s


def step(state: VehicleState, params: MulticopterParams, dt_s: float, wind: Wind = CALM) -> VehicleState:
    """Advance the vehicle by ``dt_s`` seconds (sub-stepped at ``params.max_step_s``) in ``wind``.

    >>> s = step(initial_state(MulticopterParams()), MulticopterParams(), 1.0)
    >>> s.time_s, s.up_m
    (1.0, 0.0)
    """
    if dt_s < 0:
        raise ValueError(f"dt_s must be >= 0, got {dt_s}")
    n = max(1, math.ceil(dt_s / params.max_step_s - 1e-9))
    h = dt_s / n
    s = state
    for _ in range(n):
        s = _guidance(s, params)
        s = _integrate(s, params, h, wind)
        s = _housekeeping(s, params, h)
    return replace(s, time_s=state.time_s + dt_s)
