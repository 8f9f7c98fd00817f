"""Descent models (§3.3.1-3.3.3) against casex 1.2.3, the exact ODE and closed-form limits."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

from app.riskmap.aircraft import Normal, get_aircraft
from app.riskmap.descent import (
    SamplingSettings,
    ballistic_descent,
    ballistic_descent_ode,
    ballistic_state_at,
    drag_constant_kgpm,
    glide_descent,
    parachute_terminal_velocity_mps,
    sample_glide,
    sample_parachute,
    terminal_velocity_mps,
)

G = 9.81


def _rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


def test_matches_casex_reference_file(datasets):
    """Every case of the stored casex run (closed form), within 1e-9 relative."""
    ref = json.loads((datasets / "casex" / "casex_reference.json").read_text())
    assert ref["constants"] == {"g": 9.81, "rho_air": 1.225}
    worst = 0.0
    for case in ref["cases"]:
        c = drag_constant_kgpm(case["frontal_area_m2"], case["drag_coefficient"])
        imp = ballistic_descent(
            case["mass_kg"], c, case["altitude_m"], case["vx0_mps"], case["vy0_mps_down_positive"]
        )
        assert float(terminal_velocity_mps(case["mass_kg"], c)) == pytest.approx(
            case["terminal_velocity_mps"]
        )
        for ours, theirs in (
            (float(imp.distance_m), case["impact_distance_m"]),
            (float(imp.velocity_mps), case["impact_velocity_mps"]),
            (math.degrees(float(imp.angle_rad)), case["impact_angle_deg"]),
            (float(imp.time_s), case["impact_time_s"]),
        ):
            worst = max(worst, _rel(ours, theirs))
    assert len(ref["cases"]) > 50
    assert worst < 1e-9


def test_matches_published_casex_example(datasets):
    """The 90 kg fixed-wing example printed in casex's docs (115.7 m, 45.7 m/s, 61.9 deg, 4.66 s)."""
    ref = json.loads((datasets / "casex" / "casex_reference.json").read_text())
    pub = {c["quantity"]: float(c["published"]) for c in ref["validation_against_published"][0]["comparison"]}
    imp = ballistic_descent(90.0, drag_constant_kgpm(0.36, 0.8), 100.0, 28.0, 0.0)
    assert float(imp.distance_m) == pytest.approx(pub["impact_distance_m"], abs=0.05)
    assert float(imp.velocity_mps) == pytest.approx(pub["impact_velocity_mps"], abs=0.05)
    assert math.degrees(float(imp.angle_rad)) == pytest.approx(pub["impact_angle_deg"], abs=0.05)
    assert float(imp.time_s) == pytest.approx(pub["impact_time_s"], abs=0.005)


def test_matches_live_casex_over_catalogue_grid():
    """casex computed here, over the catalogue aircraft x altitudes x speeds x drag: within 1 %."""
    casex = pytest.importorskip("casex")
    ours_all, theirs_all = [], []
    for aid in ("talon", "phantom4", "inspire", "disco", "mavic", "bebop", "evo"):
        a = get_aircraft(aid)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # casex warns below 1 kg; the drag model is the same
            ac = casex.AircraftSpecs(casex.enums.AircraftType.MULTI_ROTOR, 2 * a.radius_m, a.mass_kg)
        ac.set_ballistic_frontal_area(a.frontal_area_m2)
        for cd in (0.5, 0.7, 0.9, 1.1):
            ac.set_ballistic_drag_coefficient(cd)
            model = casex.BallisticDescent2ndOrderDragApproximation()
            model.set_aircraft(ac)
            h = np.array([10.0, 30.0, 50.0, 80.0, 120.0])
            for vx in (1.0, 5.0, 10.0, 18.0, 25.0):
                for vy in (-2.0, 0.0, 0.5):
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        d, v, ang, t = model.compute_ballistic_distance(h, vx, vy)
                    imp = ballistic_descent(a.mass_kg, drag_constant_kgpm(a.frontal_area_m2, cd), h, vx, vy)
                    ours_all.append(np.stack([imp.distance_m, imp.velocity_mps, imp.angle_rad, imp.time_s]))
                    theirs_all.append(np.stack([d, v, ang, t]))  # casex's angle is in radians
    ours, theirs = np.concatenate(ours_all, axis=1), np.concatenate(theirs_all, axis=1)
    rel = np.abs(ours - theirs) / np.abs(theirs)
    assert ours.shape[1] == 7 * 4 * 5 * 5 * 3
    assert float(rel.max()) < 0.01


def test_drop_time_stays_finite_where_casex_does_and_beyond():
    """0.25 kg, A 0.3 m^2, Cd 1.3 from 500 m: casex's 156.27 s (exp(2 z) overflowed to inf here)."""
    c = drag_constant_kgpm(0.3, 1.3)
    imp = ballistic_descent(0.25, c, 500.0, 0.0)
    assert float(imp.time_s) == pytest.approx(156.2717548596592, rel=1e-12)
    # no overflow anywhere, far above where casex itself gives inf
    with np.errstate(over="raise", invalid="raise", divide="raise"):
        far = ballistic_descent(0.25, c, np.array([500.0, 2000.0, 1e5]), 20.0, 0.5)
    for q in (far.time_s, far.distance_m, far.velocity_x_mps, far.velocity_y_mps):
        assert np.all(np.isfinite(q))
    vt = float(terminal_velocity_mps(0.25, c))
    assert float(far.velocity_y_mps[-1]) == pytest.approx(vt)
    assert float(far.velocity_x_mps[-1]) == pytest.approx(0.0, abs=1e-9)


def test_matches_live_casex_over_a_grid_up_to_several_km():
    """casex as the oracle (the same closed form): masses x areas x Cd x altitudes to 5 km x speeds.

    Compared wherever casex is finite (its exp overflows above z = c h / m ~ 709); we are finite
    everywhere.
    """
    casex = pytest.importorskip("casex")
    h = np.array([10.0, 50.0, 120.0, 300.0, 500.0, 1000.0, 2000.0, 3000.0, 5000.0])
    worst, compared, casex_inf = 0.0, 0, 0
    for mass in (0.25, 0.9, 1.38, 3.75, 15.0, 90.0):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # casex warns below 1 kg; the drag model is the same
            ac = casex.AircraftSpecs(casex.enums.AircraftType.MULTI_ROTOR, 0.5, mass)
        for area in (0.02, 0.1, 0.3, 0.6):
            ac.set_ballistic_frontal_area(area)
            for cd in (0.5, 0.9, 1.3):
                ac.set_ballistic_drag_coefficient(cd)
                model = casex.BallisticDescent2ndOrderDragApproximation()
                model.set_aircraft(ac)
                for vx in (1.0, 5.0, 18.0, 28.0):
                    for vy in (-2.0, 0.0, 0.5):
                        with warnings.catch_warnings():
                            warnings.simplefilter("ignore")  # casex's own overflow
                            theirs = np.stack(model.compute_ballistic_distance(h, vx, vy))
                        with np.errstate(over="raise", invalid="raise", divide="raise"):
                            imp = ballistic_descent(mass, drag_constant_kgpm(area, cd), h, vx, vy)
                        ours = np.stack([imp.distance_m, imp.velocity_mps, imp.angle_rad, imp.time_s])
                        assert np.all(np.isfinite(ours))
                        ok = np.all(np.isfinite(theirs), axis=0)
                        casex_inf += int((~ok).sum())
                        rel = np.abs(ours[:, ok] - theirs[:, ok]) / np.maximum(np.abs(theirs[:, ok]), 1e-12)
                        if rel.size:
                            worst = max(worst, float(rel.max()))
                            compared += int(ok.sum())
    assert compared > 7000 and casex_inf > 0  # the grid reaches past casex's own overflow
    assert worst < 1e-9  # same closed form: rounding only (max seen 9.5e-13)


def test_closed_form_vs_exact_ode_within_approximation_error(datasets):
    """Our RK45 of the exact ODE matches the stored ODE column; the closed form is within 10 % of it."""
    ref = json.loads((datasets / "casex" / "casex_reference.json").read_text())
    for case in ref["cases"][::7]:
        c = float(drag_constant_kgpm(case["frontal_area_m2"], case["drag_coefficient"]))
        ode = ballistic_descent_ode(case["mass_kg"], c, case["altitude_m"], case["vx0_mps"], 0.0)
        col = case["ode_crosscheck_not_casex"]
        assert float(ode.distance_m) == pytest.approx(col["impact_distance_m"], rel=1e-4)
        assert float(ode.velocity_mps) == pytest.approx(col["impact_velocity_mps"], rel=1e-4)
        imp = ballistic_descent(case["mass_kg"], c, case["altitude_m"], case["vx0_mps"], 0.0)
        assert _rel(float(imp.distance_m), float(ode.distance_m)) < 0.10
        assert _rel(float(imp.velocity_mps), float(ode.velocity_mps)) < 0.10


@pytest.mark.parametrize("aid", ["talon", "phantom4", "evo"])
def test_terminal_velocity_reached_from_high_altitude(aid):
    a = get_aircraft(aid)
    c = drag_constant_kgpm(a.frontal_area_m2, 0.7)
    v_t = math.sqrt(a.mass_kg * G / float(c))
    imp = ballistic_descent(a.mass_kg, c, 3000.0, 10.0, 0.0)
    assert float(imp.velocity_y_mps) == pytest.approx(v_t, rel=1e-6)
    assert float(imp.velocity_x_mps) < 1e-3 * v_t
    # and the exact ODE agrees on the terminal velocity
    ode = ballistic_descent_ode(a.mass_kg, float(c), 3000.0, 10.0, 0.0)
    assert float(ode.velocity_y_mps) == pytest.approx(v_t, rel=1e-6)


@pytest.mark.parametrize(("h", "vx", "vy"), [(50.0, 10.0, 0.0), (20.0, 3.0, 1.0), (80.0, 15.0, -2.0)])
def test_vanishing_drag_gives_the_parabola(h, vx, vy):
    t = (-vy + math.sqrt(vy * vy + 2 * G * h)) / G  # h = vy t + g t^2 / 2
    imp = ballistic_descent(2.0, 1e-10, h, vx, vy)
    assert float(imp.time_s) == pytest.approx(t, rel=1e-6)
    assert float(imp.distance_m) == pytest.approx(vx * t, rel=1e-6)
    assert float(imp.velocity_x_mps) == pytest.approx(vx, rel=1e-6)
    assert float(imp.velocity_y_mps) == pytest.approx(vy + G * t, rel=1e-6)
    ode = ballistic_descent_ode(2.0, 0.0, h, vx, vy)  # exactly no drag
    assert float(ode.distance_m) == pytest.approx(vx * t, rel=1e-8)


def test_state_at_impact_time_is_the_impact():
    rng = np.random.default_rng(3)
    n = 500
    m = rng.uniform(0.3, 5.0, n)
    c = drag_constant_kgpm(rng.uniform(0.01, 0.1, n), rng.uniform(0.4, 1.2, n))
    h = rng.uniform(5, 150, n)
    vx = rng.uniform(0, 25, n)
    vy = rng.normal(0, 1.5, n)
    imp = ballistic_descent(m, c, h, vx, vy)
    st = ballistic_state_at(imp.time_s, m, c, vx, vy)
    np.testing.assert_allclose(st.drop_m, h, rtol=1e-9)
    np.testing.assert_allclose(st.distance_m, imp.distance_m, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(st.velocity_x_mps, imp.velocity_x_mps, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(st.velocity_y_mps, imp.velocity_y_mps, rtol=1e-9)
    # once descending (vy0 >= 0) the drop grows monotonically with time
    ts = np.linspace(0.0, 1.0, 11)[:, None] * imp.time_s
    drops = ballistic_state_at(ts, m, c, vx, vy).drop_m
    assert np.all(np.diff(drops[:, vy >= 0], axis=0) > 0)
    # climbing first (vy0 < 0): the aircraft rises, then falls
    up = vy < -0.5
    early = ballistic_state_at(0.5 * np.abs(vy) / G, m, c, vx, vy).drop_m  # before the top point
    assert np.all(early[up] < 0)


def test_slow_horizontal_speed_extension_is_continuous_and_near_the_ode():
    """casex rejects vx < vy; our extension (crossing at t = 0) is continuous and close to the ODE."""
    m, c, h, vy = 1.4, float(drag_constant_kgpm(0.02, 0.7)), 50.0, 1.0
    vx = np.linspace(0.0, 3.0, 301)
    d = ballistic_descent(m, c, h, vx, vy).distance_m
    assert float(np.max(np.abs(np.diff(d)))) < 0.1  # no jump at vx = vy
    for v in (0.0, 0.5, 0.9):
        ode = ballistic_descent_ode(m, c, h, v, vy)
        imp = ballistic_descent(m, c, h, v, vy)
        assert float(imp.distance_m) == pytest.approx(
            float(ode.distance_m), abs=0.1 + 0.1 * float(ode.distance_m)
        )


def test_parachute_terminal_velocity_is_the_ode_terminal_velocity():
    """sqrt(2 m g / (rho Cd A)) is the terminal velocity of the quadratic drag of the canopy."""
    for m, cd, area in ((3.75, 1.3, 1.0), (1.4, 0.9, 0.5), (0.5, 0.3, 0.5)):
        c = 0.5 * 1.225 * cd * area
        ode = ballistic_descent_ode(m, c, 400.0, 0.0, 0.0)
        assert float(parachute_terminal_velocity_mps(m, cd, area)) == pytest.approx(
            float(ode.velocity_y_mps), rel=1e-6
        )


def test_parachute_sampler_limits():
    a = get_aircraft("talon")
    par = a.parachute
    assert par is not None
    rng = np.random.default_rng(0)
    s = SamplingSettings()
    # deployment at once, no initial speed: straight down at the canopy's terminal velocity
    instant = a.with_changes(
        parachute=type(par)(Normal(1.3, 0.0), par.area_m2, 0.0),
        horizontal_speed_mps=Normal(1e-9, 0.0),
        vertical_speed_mps=Normal(0.0, 0.0),
    )
    smp = sample_parachute(instant, Normal(60.0, 0.0), 200, rng, s)
    v = float(parachute_terminal_velocity_mps(a.mass_kg, 1.3, par.area_m2))
    np.testing.assert_allclose(smp.v_down_mps, v)
    np.testing.assert_allclose(smp.drop_time_s, 60.0 / v)
    np.testing.assert_allclose(np.hypot(smp.north_m, smp.east_m), 0.0, atol=1e-6)
    # a parachute that opens too late leaves the ballistic impact
    late = a.with_changes(parachute=type(par)(par.drag_coefficient, par.area_m2, 1e3))
    smp = sample_parachute(late, Normal(50.0, 0.0), 300, np.random.default_rng(1), s)
    assert float(smp.v_down_mps.min()) > 2.0 * v
    # the canopy cuts the impact speed (air frame) well below the ballistic one
    normal = sample_parachute(a, Normal(50.0, 0.0), 300, np.random.default_rng(1), s)
    assert float(np.max(normal.speed_mps())) < 0.5 * float(np.min(smp.speed_mps()))


def test_glide_distance_angle_and_sampler():
    g = glide_descent(np.array([50.0, 100.0]), np.array([12.0, 2.7]), 16.0)
    np.testing.assert_allclose(g.distance_m, [600.0, 270.0])
    np.testing.assert_allclose(np.tan(g.angle_rad), [1 / 12.0, 1 / 2.7])
    np.testing.assert_allclose(g.time_s * 16.0, np.hypot(g.distance_m, [50.0, 100.0]))
    a = get_aircraft("phantom4")
    smp = sample_glide(a, Normal(40.0, 0.0), 2000, np.random.default_rng(5), SamplingSettings())
    dist = np.hypot(smp.north_m, smp.east_m)
    gamma = 1.0 / np.tan(smp.angle_rad())
    np.testing.assert_allclose(dist, gamma * 40.0, rtol=1e-9)  # (3.6) sample by sample
    np.testing.assert_allclose(smp.speed_mps(), a.glide_speed_mps, rtol=1e-12)
    assert float(np.mean(gamma)) == pytest.approx(2.7, abs=0.06)
