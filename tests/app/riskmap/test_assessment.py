"""P_impact (3.10)-(3.11), P_fatality (3.12), correlation, merging (3.16)-(3.17), assess_risk."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import correlate2d

from app.riskmap.aircraft import Normal, get_aircraft
from app.riskmap.assessment import (
    ELOS_PER_H,
    EVENTS,
    MissionProfile,
    RiskLayers,
    RiskParams,
    assess_risk,
    forbidden_mask,
    lethal_area_m2,
    merge_event_maps,
    p_fatality,
)
from app.riskmap.correlate import FFTCorrelator, correlate_direct, correlate_fft
from app.riskmap.exceptions import InvalidMission, InvalidRiskParams, LayerShapeError


def _p_fatality_scalar(e: float, s: float, alpha: float, beta: float) -> float:
    """(3.12) written out in plain Python, as a second implementation."""
    if e <= beta:
        return 0.0
    if s == 0:
        return 1.0
    x = (beta / e) ** (3.0 / s)
    k = min(1.0, x)
    return (1 - k) / (1 - 2 * k + math.sqrt(alpha / beta) * x)


def test_p_fatality_properties():
    e = np.geomspace(1.0, 1e7, 200)
    s = np.array([0.0, 0.5, 2.5, 5.0, 6.0, 7.5, 10.0])
    p = p_fatality(e[None, :], s[:, None])
    ref = np.array([[_p_fatality_scalar(ei, si, 1e6, 34.0) for ei in e] for si in s])
    np.testing.assert_allclose(p, ref, rtol=1e-12, atol=1e-15)
    assert np.all((p >= 0) & (p <= 1))
    assert np.all(p[:, e <= 34.0] == 0.0)
    above = e > 34.0
    assert np.all(np.diff(p[:, above], axis=1) >= 0)  # increasing in E
    assert np.all(np.diff(p[:, above], axis=0) <= 0)  # decreasing in S
    assert np.all(np.diff(p[1:, above], axis=0)[:, e[above] < 1e6] < 0)
    np.testing.assert_allclose(p[0, above], 1.0)  # no shelter: any energy above beta kills
    for alpha in (1e4, 1e5, 1e6):
        assert float(p_fatality(alpha, 6.0, alpha_j=alpha)) == pytest.approx(0.5, rel=1e-12)
    assert float(p_fatality(34.0, 2.5)) == 0.0


def test_lethal_area_is_the_projected_cylinder():
    """(3.10) against the convex hull of the man-cylinder (radius r_p + r_uav, height h_p + r_uav)
    projected on the plane normal to the impact velocity (shapely)."""
    from shapely.geometry import MultiPoint

    rp, hp, ru = 0.25, 1.75, 0.4
    r, h = rp + ru, hp + ru
    phi = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
    circle = np.stack([r * np.cos(phi), r * np.sin(phi)], axis=1)
    for theta in np.linspace(0.0, np.pi / 2, 7):
        v = np.array([np.cos(theta), 0.0, -np.sin(theta)])  # moving along x, descending at theta
        e1 = np.array([0.0, 1.0, 0.0])
        e2 = np.cross(v, e1)
        pts = []
        for z in (0.0, h):
            p3 = np.column_stack([circle, np.full(len(phi), z)])
            pts.append(np.column_stack([p3 @ e1, p3 @ e2]))
        hull = MultiPoint(np.vstack(pts)).convex_hull.area
        assert float(lethal_area_m2(theta, ru, rp, hp)) == pytest.approx(hull, rel=1e-4)


def test_fft_correlation_equals_direct_summation():
    rng = np.random.default_rng(0)
    for n, m, kr, kc in [
        (7, 9, 3, 5),
        (20, 13, 19, 25),
        (5, 5, 9, 9),
        (1, 3, 1, 3),
        (31, 17, 61, 33),
        (3, 4, 11, 13),
    ]:
        layer = rng.random((n, m))
        kernel = rng.random((kr, kc))
        d = correlate_direct(kernel, layer)
        np.testing.assert_allclose(correlate_fft(kernel, layer), d, rtol=1e-10, atol=1e-12)
        if kr <= 2 * n - 1 and kc <= 2 * m - 1:
            np.testing.assert_allclose(correlate2d(layer, kernel, mode="same"), d, rtol=1e-12, atol=1e-12)
    # the cached correlator gives the same, for several kernels and layers
    layers = {"a": rng.random((30, 40)), "b": rng.random((30, 40))}
    corr = FFTCorrelator(layers)
    for k in (rng.random((5, 7)), rng.random((41, 3)), rng.random((59, 79))):
        got = corr.correlate(k, ["a", "b"])
        for name, g in zip(("a", "b"), got, strict=True):
            np.testing.assert_allclose(g, correlate_direct(k, layers[name]), rtol=1e-10, atol=1e-12)


def _layers(shape=(24, 30), seed=0, cell=10.0) -> RiskLayers:
    rng = np.random.default_rng(seed)
    return RiskLayers(
        population_per_m2=rng.uniform(0.0, 0.02, shape),
        obstacle_height_m=rng.choice([0.0, 10.0, 50.0, 80.0], shape, p=[0.7, 0.2, 0.05, 0.05]),
        sheltering=rng.choice([0.0, 2.5, 5.0, 7.5, 10.0], shape),
        no_fly=np.where(rng.random(shape) < 0.05, -1.0, 0.0),
        coverage=rng.choice([2.0, 4.0, 6.0, 10.0], shape),
        cell_size_m=cell,
    )


@pytest.mark.parametrize("aid", ["talon", "phantom4", "evo"])
def test_fft_assessment_equals_direct_assessment(aid):
    layers = _layers()
    params = RiskParams(n_samples=20_000)
    fft = assess_risk(layers, get_aircraft(aid), MissionProfile(), params, np.random.default_rng(1))
    direct = assess_risk(
        layers,
        get_aircraft(aid),
        MissionProfile(),
        RiskParams(n_samples=20_000, method="direct"),
        np.random.default_rng(1),
    )
    assert fft.events.keys() == direct.events.keys()
    for e, r in fft.events.items():
        scale = float(np.abs(direct.events[e].p_casualty_per_h).max())
        np.testing.assert_allclose(
            r.p_casualty_per_h, direct.events[e].p_casualty_per_h, rtol=1e-9, atol=1e-12 * scale
        )
        np.testing.assert_allclose(r.expected_sheltering, direct.events[e].expected_sheltering, atol=1e-9)
    np.testing.assert_allclose(fft.total_per_h, direct.total_per_h, rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("event", EVENTS)
def test_uniform_population_gives_rho_times_expected_lethal_area(event):
    rho = 0.01
    layers = RiskLayers.uniform((151, 151), 10.0, population_per_m2=rho)
    params = RiskParams(n_samples=50_000, events=(event,), max_kernel_radius_m=700.0)
    res = assess_risk(layers, get_aircraft("phantom4"), MissionProfile(), params, np.random.default_rng(2))
    ev = res.events[event]
    k = ev.kernel
    rr, rc = k.center
    interior = ev.p_impact[rr : 151 - rr, rc : 151 - rc]  # cells whose whole kernel lies on the map
    assert interior.size > 0
    # every impact on the kernel meets density rho: P_impact = rho (1 - lost) E[A_exp | on kernel]
    expect = rho * (1.0 - k.lost_mass) * k.expected_lethal_area_m2
    np.testing.assert_allclose(interior, expect, rtol=1e-9)
    assert float(ev.p_impact.max()) == pytest.approx(expect, rel=1e-9)  # edges see less


def test_uniform_population_glide_matches_the_analytic_lethal_area():
    rho, gamma = 0.005, 3.0
    a = get_aircraft("phantom4").with_changes(glide_ratio=Normal(gamma, 0.0))
    layers = RiskLayers.uniform((81, 81), 10.0, population_per_m2=rho, sheltering=0.0)
    params = RiskParams(n_samples=20_000, events=("glide",))
    ev = assess_risk(layers, a, MissionProfile(), params, np.random.default_rng(3)).events["glide"]
    centre = ev.p_impact[40, 40]
    assert centre == pytest.approx(rho * float(lethal_area_m2(math.atan(1 / gamma), a.radius_m)), rel=1e-9)
    # S = 0 everywhere and E > beta: P_fatality = 1, so P_casualty = rate x P_impact (3.2)
    assert ev.kernel.expected_energy_j > 34.0
    np.testing.assert_allclose(ev.p_fatality, 1.0)
    np.testing.assert_allclose(ev.p_casualty_per_h, a.event_rates.glide_per_h * ev.p_impact)


def test_merging_forbids_exactly_the_cells_of_3_16():
    layers = _layers((40, 50), seed=4)
    mission = MissionProfile(altitude_m=Normal(50.0, 5.0), required_coverage=4.0)
    # exact ties: O == h is forbidden, C == c* is allowed
    assert np.any(layers.obstacle_height_m == 50.0) and np.any(layers.coverage == 4.0)
    res = assess_risk(
        layers, get_aircraft("mavic"), mission, RiskParams(n_samples=5_000), np.random.default_rng(5)
    )
    expect = (layers.no_fly == -1) | (layers.obstacle_height_m >= 50.0) | (layers.coverage < 4.0)
    np.testing.assert_array_equal(res.forbidden, expect)
    np.testing.assert_array_equal(res.total_per_h == -1.0, expect)
    total = sum(r.p_casualty_per_h for r in res.events.values())
    np.testing.assert_allclose(res.total_per_h[~expect], total[~expect], rtol=1e-15)  # (3.17)
    assert res.stats.forbidden_cells == int(expect.sum())
    assert res.stats.min_per_h >= 0.0
    # the pure pieces agree
    np.testing.assert_array_equal(forbidden_mask(layers, mission), expect)
    m = merge_event_maps({"x": np.ones((2, 2))}, np.array([[True, False], [False, True]]))
    assert m.tolist() == [[-1.0, 1.0], [1.0, -1.0]]


def test_same_seed_same_map_and_progress():
    layers = _layers((30, 30), seed=6)
    a = get_aircraft("inspire")
    calls: list[tuple[float, str]] = []
    r1 = assess_risk(
        layers,
        a,
        MissionProfile(),
        RiskParams(n_samples=10_000),
        np.random.default_rng(7),
        progress=lambda f, p: calls.append((f, p)),
    )
    r2 = assess_risk(layers, a, MissionProfile(), RiskParams(n_samples=10_000), np.random.default_rng(7))
    r3 = assess_risk(layers, a, MissionProfile(), RiskParams(n_samples=10_000), np.random.default_rng(8))
    np.testing.assert_array_equal(r1.total_per_h, r2.total_per_h)
    assert not np.array_equal(r1.total_per_h, r3.total_per_h)
    allowed = ~r1.forbidden
    np.testing.assert_allclose(r1.total_per_h[allowed], r3.total_per_h[allowed], rtol=0.3)
    fracs = [f for f, _ in calls]
    assert fracs == sorted(fracs) and fracs[0] == 0.0 and calls[-1] == (1.0, "done")
    phases = {p for _, p in calls}
    assert {f"{e}: monte carlo" for e in EVENTS} <= phases and "merging" in phases


def test_evo_has_no_parachute_event():
    res = assess_risk(
        _layers((20, 20)),
        get_aircraft("evo"),
        MissionProfile(),
        RiskParams(n_samples=5_000),
        np.random.default_rng(0),
    )
    assert "parachute" not in res.events and "parachute" in res.skipped_events
    assert res.events["ballistic"].rate_per_h == pytest.approx(3 / 200)


def test_table_3_4_in_kind():
    """SPEC §2: risk grows with population; Talon above ELOS everywhere; Phantom dominated by the
    ballistic event; Mavic and Bebop ballistic only; ranking Talon > Inspire > Phantom >
    Disco/Mavic > Bebop/EVO in mean risk."""
    n = 80
    pop = np.tile(np.linspace(0.001, 0.02, n), (n, 1))  # 1000-20000 people/km2, west to east
    layers = RiskLayers(
        pop, np.zeros((n, n)), np.full((n, n), 2.5), np.zeros((n, n)), np.full((n, n), 10.0), 10.0
    )
    params = RiskParams(n_samples=40_000)
    mean = {}
    for aid in ("talon", "inspire", "phantom4", "disco", "mavic", "bebop", "evo"):
        res = assess_risk(layers, get_aircraft(aid), MissionProfile(), params, np.random.default_rng(9))
        mean[aid] = res.stats.mean_per_h
        ev = {e: r.stats.mean_per_h for e, r in res.events.items()}
        if aid == "talon":
            assert res.stats.min_per_h > ELOS_PER_H
        if aid == "phantom4":
            assert ev["ballistic"] == max(ev.values())
        if aid in ("mavic", "bebop"):
            assert ev["ballistic"] > 0
            assert ev["glide"] == ev["parachute"] == ev["flyaway"] == 0.0
        # risk grows with population: east half riskier than the west half, row by row
        mid = res.total_per_h[n // 4 : -n // 4, n // 4 : -n // 4]
        assert float(mid[:, -5:].mean()) > float(mid[:, :5].mean())
    assert mean["talon"] > mean["inspire"] > mean["phantom4"] > max(mean["disco"], mean["mavic"])
    assert min(mean["disco"], mean["mavic"]) > max(mean["bebop"], mean["evo"])


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"population_per_m2": -np.ones((2, 2))}, "population_per_m2"),
        ({"sheltering": np.full((2, 2), 11.0)}, "sheltering"),
        ({"coverage": np.full((2, 2), -1.0)}, "coverage"),
        ({"no_fly": np.full((2, 2), 1.0)}, "no_fly"),
        ({"obstacle_height_m": np.ones((2, 3))}, "obstacle_height_m"),
        ({"obstacle_height_m": np.full((2, 2), np.nan)}, "obstacle_height_m"),
        ({"cell_size_m": 0.0}, "cell_size_m"),
        ({"population_per_m2": np.ones(4)}, "population_per_m2"),
    ],
)
def test_invalid_layers(kwargs, field):
    base = dict(
        population_per_m2=np.zeros((2, 2)),
        obstacle_height_m=np.zeros((2, 2)),
        sheltering=np.zeros((2, 2)),
        no_fly=np.zeros((2, 2)),
        coverage=np.zeros((2, 2)),
        cell_size_m=10.0,
    )
    base.update(kwargs)
    with pytest.raises(LayerShapeError) as err:
        RiskLayers(**base)
    assert err.value.field == field


def test_invalid_mission_and_params():
    with pytest.raises(InvalidMission) as e1:
        MissionProfile(altitude_m=Normal(-5.0, 1.0))
    assert e1.value.field == "altitude_m.mean"
    with pytest.raises(InvalidMission, match="highest altitude the descent models support") as e6:
        MissionProfile(altitude_m=Normal(2500.0, 0.0))
    assert e6.value.field == "altitude_m.mean"
    with pytest.raises(InvalidMission) as e7:
        MissionProfile(altitude_m=Normal(1990.0, 10.0))  # mean + 3 std above the bound
    assert e7.value.field == "altitude_m.std"
    MissionProfile(altitude_m=Normal(1970.0, 10.0))
    with pytest.raises(InvalidMission) as e2:
        MissionProfile(required_coverage=11.0)
    assert e2.value.field == "required_coverage"
    with pytest.raises(InvalidRiskParams) as e3:
        RiskParams(n_samples=0)
    assert e3.value.field == "n_samples"
    with pytest.raises(InvalidRiskParams) as e4:
        RiskParams(alpha_j=10.0)
    assert e4.value.field == "alpha_j"
    with pytest.raises(InvalidRiskParams) as e5:
        RiskParams(events=("meteor",))
    assert e5.value.field == "events"
