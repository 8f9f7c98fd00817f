"""Aircraft catalogue against Table 3.2/3.3 as printed in the thesis, and field-by-field validation."""

from __future__ import annotations

import math
import re
from dataclasses import replace

import numpy as np
import pytest

from app.riskmap.aircraft import (
    AIRCRAFT_CATALOGUE,
    Aircraft,
    EventRates,
    Normal,
    Uniform,
    aircraft_from_dict,
    get_aircraft,
)
from app.riskmap.exceptions import InvalidAircraft, UnknownAircraft

ORDER = ("talon", "phantom4", "inspire", "disco", "mavic", "bebop", "evo")  # Table 3.2 column order


def _table_rows(datasets) -> dict[str, list[str]]:
    text = (datasets / "thesis" / "tables_3_2_3_3.txt").read_text()
    start = text.index("Table 3.2: Parameters of the aircraft used as example.")
    block = text[start : text.index("Table 3.3", start)]
    rows = {}
    for line in block.splitlines():
        parts = line.split("\t")
        if len(parts) == 8:
            rows[parts[0].strip()] = [p.strip() for p in parts[1:]]
    return rows


def _dist(cell: str) -> Normal | Uniform | None:
    if cell == "-":
        return None
    m = re.fullmatch(r"([NU])\(([-\d.]+),\s*([-\d.]+)\)", cell)
    assert m, cell
    a, b = float(m.group(2)), float(m.group(3))
    return Normal(a, b) if m.group(1) == "N" else Uniform(a, b)


def _seconds(cell: str) -> float:
    value, unit = cell.split()
    return float(value) * {"h": 3600.0, "min": 60.0}[unit]


def test_catalogue_transcribes_table_3_2(datasets):
    rows = _table_rows(datasets)
    assert tuple(AIRCRAFT_CATALOGUE) == ORDER
    for col, aid in enumerate(ORDER):
        a = get_aircraft(aid)
        assert a.kind.value == {"Fixed wing": "fixed_wing", "Quadrotor": "multirotor"}[rows["Type"][col]]
        assert a.mass_kg == float(rows["Mass (kg)"][col])
        assert a.frontal_area_m2 == float(rows["Front area (m ²)"][col])
        assert a.radius_m == float(rows["Radius (m)"][col])
        assert a.max_flight_time_s == pytest.approx(_seconds(rows["Maximum flight time"][col]))
        assert a.ballistic_drag_coefficient == _dist(rows["Drag coefficient at ballistic descent"][col])
        assert a.horizontal_speed_mps == _dist(rows["Initial horizontal speed (m/s)"][col])
        assert a.vertical_speed_mps == _dist(rows["Initial vertical speed (m/s)"][col])
        assert a.glide_speed_mps == float(rows["Glide speed (m/s)"][col])
        assert a.glide_ratio == _dist(rows["Glide ratio"][col])
        par_cd = _dist(rows["Drag coefficient at parachute descent"][col])
        if par_cd is None:
            assert a.parachute is None
            assert rows["Parachute area (m ²)"][col] == "-"
        else:
            assert a.parachute is not None
            assert a.parachute.drag_coefficient == par_cd
            assert a.parachute.area_m2 == float(rows["Parachute area (m ²)"][col])
            assert a.parachute.deployment_time_s == float(rows["Parachute deployment time (s)"][col])


def test_event_rates_follow_table_3_3_and_the_evo_exception(datasets):
    text = (datasets / "thesis" / "tables_3_2_3_3.txt").read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("Event probability (per flight hour)"))
    fracs = [a / b for a, b in (map(float, f.split("/")) for f in line.split("\t")[1:])]
    for aid in ORDER[:-1]:
        r = get_aircraft(aid).event_rates
        assert [r.ballistic_per_h, r.glide_per_h, r.parachute_per_h, r.flyaway_per_h] == pytest.approx(fracs)
    evo = get_aircraft("evo").event_rates  # §3.4.4: the parachute rate moves into the ballistic one
    assert evo.ballistic_per_h == pytest.approx(fracs[0] + fracs[2])
    assert evo.parachute_per_h == 0.0


def test_unknown_aircraft():
    with pytest.raises(UnknownAircraft) as err:
        get_aircraft("concorde")
    assert err.value.field == "id"
    assert "talon" in str(err.value)


BASE = get_aircraft("phantom4")


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"mass_kg": 0.0}, "mass_kg"),
        ({"mass_kg": -1.0}, "mass_kg"),
        ({"mass_kg": math.nan}, "mass_kg"),
        ({"frontal_area_m2": 0.0}, "frontal_area_m2"),
        ({"radius_m": -0.1}, "radius_m"),
        ({"max_flight_time_s": 0.0}, "max_flight_time_s"),
        ({"glide_speed_mps": math.inf}, "glide_speed_mps"),
        ({"ballistic_drag_coefficient": Normal(-0.7, 0.2)}, "ballistic_drag_coefficient.mean"),
        ({"ballistic_drag_coefficient": Normal(0.7, -0.2)}, "ballistic_drag_coefficient.std"),
        ({"horizontal_speed_mps": Uniform(-1.0, 15.0)}, "horizontal_speed_mps.low"),
        ({"horizontal_speed_mps": Uniform(15.0, 1.0)}, "horizontal_speed_mps.high"),
        ({"horizontal_speed_mps": Normal(0.0, 1.0)}, "horizontal_speed_mps.mean"),
        ({"glide_ratio": Normal(0.0, 1.0)}, "glide_ratio.mean"),
        ({"event_rates": EventRates(parachute_per_h=0.0, glide_per_h=0.1)}, None),
        ({"id": ""}, "id"),
    ],
)
def test_invalid_fields_are_named(change, field):
    if field is None:  # a valid change, as a control
        assert isinstance(BASE.with_changes(**change), Aircraft)
        return
    with pytest.raises(InvalidAircraft) as err:
        BASE.with_changes(**change)
    assert err.value.field == field
    assert field in str(err.value)


def test_parachute_rate_needs_a_parachute_and_rates_must_be_finite():
    with pytest.raises(InvalidAircraft) as err:
        BASE.with_changes(parachute=None)
    assert err.value.field == "event_rates.parachute_per_h"
    with pytest.raises(InvalidAircraft) as err:
        EventRates(ballistic_per_h=-1e-3)
    assert err.value.field == "event_rates.ballistic_per_h"
    assert BASE.parachute is not None
    with pytest.raises(InvalidAircraft) as err:
        BASE.with_changes(parachute=replace(BASE.parachute, area_m2=0.0))
    assert err.value.field == "parachute.area_m2"


def _as_dict(a: Aircraft) -> dict:
    def dist(d):
        return {"mean": d.mean, "std": d.std} if isinstance(d, Normal) else {"low": d.low, "high": d.high}

    out = {
        "id": a.id + "_copy",
        "name": a.name,
        "kind": a.kind.value,
        "mass_kg": a.mass_kg,
        "frontal_area_m2": a.frontal_area_m2,
        "radius_m": a.radius_m,
        "max_flight_time_s": a.max_flight_time_s,
        "ballistic_drag_coefficient": dist(a.ballistic_drag_coefficient),
        "horizontal_speed_mps": dist(a.horizontal_speed_mps),
        "vertical_speed_mps": dist(a.vertical_speed_mps),
        "glide_speed_mps": a.glide_speed_mps,
        "glide_ratio": dist(a.glide_ratio),
        "event_rates": {
            "ballistic_per_h": a.event_rates.ballistic_per_h,
            "glide_per_h": a.event_rates.glide_per_h,
            "parachute_per_h": a.event_rates.parachute_per_h,
            "flyaway_per_h": a.event_rates.flyaway_per_h,
        },
    }
    if a.parachute is not None:
        out["parachute"] = {
            "drag_coefficient": dist(a.parachute.drag_coefficient),
            "area_m2": a.parachute.area_m2,
            "deployment_time_s": a.parachute.deployment_time_s,
        }
    return out


@pytest.mark.parametrize("aid", ORDER)
def test_from_dict_round_trip(aid):
    a = get_aircraft(aid)
    b = aircraft_from_dict(_as_dict(a))
    assert replace(b, id=a.id) == a


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda d: d.pop("mass_kg"), "mass_kg"),
        (lambda d: d.update(kind="blimp"), "kind"),
        (lambda d: d.update(colour="red"), "colour"),
        (lambda d: d.update(mass_kg="heavy"), "mass_kg"),
        (lambda d: d.update(glide_ratio={"mean": 2.0}), "glide_ratio"),
        (lambda d: d.update(glide_ratio={"mean": "x", "std": 1}), "glide_ratio"),
        (lambda d: d["parachute"].pop("area_m2"), "parachute.area_m2"),
        (lambda d: d["event_rates"].update(meteor_per_h=1.0), "event_rates.meteor_per_h"),
        (lambda d: d.update(mass_kg=True), "mass_kg"),
    ],
)
def test_from_dict_errors_name_the_field(mutate, field):
    d = _as_dict(get_aircraft("talon"))
    mutate(d)
    with pytest.raises(InvalidAircraft) as err:
        aircraft_from_dict(d)
    assert err.value.field == field


def test_truncated_normal_sampling():
    rng = np.random.default_rng(0)
    x = Normal(0.3, 0.2).sample(rng, 50_000, low=0.05)
    assert x.min() >= 0.05 and x.max() <= 0.9
    # the truncated mean matches the analytic truncated-normal mean
    from scipy.stats import truncnorm

    a, b = (0.05 - 0.3) / 0.2, 3.0
    assert float(x.mean()) == pytest.approx(truncnorm.mean(a, b, loc=0.3, scale=0.2), abs=3e-3)
    same = Normal(0.3, 0.2).sample(np.random.default_rng(0), 50_000, low=0.05)
    np.testing.assert_array_equal(x, same)
