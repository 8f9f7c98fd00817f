"""app/riskmap: the risk-based map of thesis Ch. 3 (pure numpy/scipy core).

Public surface: the physics (aircraft, descent events, kernels, assessment, merging) and the map
geometry and layers.
"""

# physics (A1)
from app.riskmap.aircraft import (
    AIRCRAFT_CATALOGUE,
    TABLE_3_3_EVENT_RATES,
    Aircraft,
    AircraftKind,
    EventRates,
    Normal,
    Parachute,
    Uniform,
    aircraft_from_dict,
    get_aircraft,
)
from app.riskmap.assessment import (
    ELOS_PER_H,
    EVENTS,
    EventRisk,
    EventStats,
    MissionProfile,
    RiskLayers,
    RiskParams,
    RiskResult,
    TotalStats,
    assess_risk,
    event_kernel,
    forbidden_mask,
    lethal_area_m2,
    merge_event_maps,
    p_fatality,
)
from app.riskmap.correlate import FFTCorrelator, correlate_direct, correlate_fft
from app.riskmap.descent import (
    ImpactSamples,
    ballistic_descent,
    ballistic_descent_ode,
    drag_constant_kgpm,
    glide_descent,
    parachute_terminal_velocity_mps,
    terminal_velocity_mps,
)
from app.riskmap.exceptions import (
    InvalidAircraft,
    InvalidMission,
    InvalidRiskParams,
    PhysicsInputError,
    RiskMapError,
    UnknownAircraft,
)
from app.riskmap.kernels import ImpactKernel, apply_wind, build_kernel, pdf_by_wind_slices

__all__ = [
    # physics (A1)
    "AIRCRAFT_CATALOGUE",
    "ELOS_PER_H",
    "EVENTS",
    "TABLE_3_3_EVENT_RATES",
    "Aircraft",
    "AircraftKind",
    "EventRates",
    "EventRisk",
    "EventStats",
    "FFTCorrelator",
    "ImpactKernel",
    "ImpactSamples",
    "InvalidAircraft",
    "InvalidMission",
    "InvalidRiskParams",
    "MissionProfile",
    "Normal",
    "Parachute",
    "PhysicsInputError",
    "RiskLayers",
    "RiskMapError",
    "RiskParams",
    "RiskResult",
    "TotalStats",
    "Uniform",
    "UnknownAircraft",
    "aircraft_from_dict",
    "apply_wind",
    "assess_risk",
    "ballistic_descent",
    "ballistic_descent_ode",
    "build_kernel",
    "correlate_direct",
    "correlate_fft",
    "drag_constant_kgpm",
    "event_kernel",
    "forbidden_mask",
    "get_aircraft",
    "glide_descent",
    "lethal_area_m2",
    "merge_event_maps",
    "p_fatality",
    "parachute_terminal_velocity_mps",
    "pdf_by_wind_slices",
    "terminal_velocity_mps",
]
# geometry and layers (A2): append below
