"""Impact kernels (§3.3.1-3.3.5): mass bookkeeping, symmetry, wind (3.7)."""

from __future__ import annotations

import numpy as np
import pytest

from app.riskmap.aircraft import Normal, get_aircraft
from app.riskmap.assessment import MissionProfile, RiskParams, event_kernel
from app.riskmap.descent import SamplingSettings, sample_ballistic, sample_glide, sample_parachute
from app.riskmap.kernels import apply_wind, build_kernel, pdf_by_wind_slices, sample_wind

CALM = MissionProfile(wind_speed_mps=Normal(0.0, 0.0))
S = SamplingSettings()


@pytest.mark.parametrize("event", ["ballistic", "glide", "parachute", "flyaway"])
@pytest.mark.parametrize("aid", ["talon", "phantom4"])
def test_pdf_integrates_to_one_minus_lost_mass(event, aid):
    params = RiskParams(n_samples=40_000)
    cell = {"ballistic": 2.0, "glide": 10.0, "parachute": 2.0, "flyaway": 500.0}[event]
    k_full = event_kernel(
        event, get_aircraft(aid), MissionProfile(), params, cell, (2000, 2000), np.random.default_rng(1)
    )
    assert float(k_full.pdf.sum()) + k_full.lost_mass == pytest.approx(1.0, abs=1e-12)
    assert k_full.lost_mass == 0.0  # an unbounded kernel holds every sample
    cap = (k_full.pdf.shape[0] // 4, k_full.pdf.shape[1] // 4)
    k_cap = event_kernel(
        event, get_aircraft(aid), MissionProfile(), params, cell, cap, np.random.default_rng(1)
    )
    assert k_cap.pdf.shape == (2 * cap[0] + 1, 2 * cap[1] + 1)
    assert float(k_cap.pdf.sum()) + k_cap.lost_mass == pytest.approx(1.0, abs=1e-12)
    # same samples (same seed): the lost mass is what the full kernel holds outside the cap
    r0, c0 = k_full.center
    inner = k_full.pdf[r0 - cap[0] : r0 + cap[0] + 1, c0 - cap[1] : c0 + cap[1] + 1]
    assert k_cap.lost_mass == pytest.approx(1.0 - float(inner.sum()), abs=1e-12)
    np.testing.assert_allclose(k_cap.pdf, inner, atol=1e-15)
    assert k_cap.lost_mass > 0.0


def test_lost_mass_counts_samples_beyond_the_kernel():
    a = get_aircraft("talon")
    rng = np.random.default_rng(2)
    air = sample_glide(a, Normal(50.0, 5.0), 50_000, rng, S)
    wn, we = sample_wind(Normal(5.0, 1.0), Normal(0.3, 0.1), air.n, rng)
    g = apply_wind(air, wn, we)
    cell, R = 10.0, 40
    k = build_kernel(g, cell, a.mass_kg, np.ones(g.n), (R, R))
    outside = (np.abs(g.north_m) > (R + 0.5) * cell) | (np.abs(g.east_m) > (R + 0.5) * cell)
    assert k.lost_mass == pytest.approx(float(outside.mean()), abs=1e-12)
    assert 0.2 < k.lost_mass < 0.9
    # with A_exp = 1 everywhere, the lethal kernel is the PDF itself
    np.testing.assert_allclose(k.lethal_pdf_m2, k.pdf)


def _square(pdf: np.ndarray) -> np.ndarray:
    """Zero-pad a kernel (odd sides, centred) to a square."""
    r = max(pdf.shape) // 2
    pr, pc = r - pdf.shape[0] // 2, r - pdf.shape[1] // 2
    return np.pad(pdf, ((pr, pr), (pc, pc)))


def _asymmetry(pdf: np.ndarray) -> float:
    return float(
        max(np.abs(pdf - np.rot90(pdf)).sum(), np.abs(pdf - pdf.T).sum(), np.abs(pdf - pdf[::-1]).sum())
    )


@pytest.mark.parametrize("event", ["ballistic", "glide", "parachute"])
def test_calm_uniform_heading_is_rotationally_symmetric(event):
    a = get_aircraft("phantom4")
    params = RiskParams(n_samples=200_000)
    cell = {"ballistic": 2.0, "glide": 5.0, "parachute": 1.0}[event]
    calm_k = event_kernel(event, a, CALM, params, cell, (500, 500), np.random.default_rng(3))
    windy_k = event_kernel(event, a, MissionProfile(), params, cell, (500, 500), np.random.default_rng(3))
    calm, windy = _square(calm_k.pdf), _square(windy_k.pdf)
    # Monte Carlo noise of the L1 distance between two histograms of n samples with cell masses p:
    # E|X - Y| = sqrt(2/pi) sqrt(2 p / n) per cell
    sym = (calm + np.rot90(calm) + calm.T + calm[::-1]) / 4
    noise = float(np.sqrt(2 / np.pi) * np.sqrt(2 * sym / params.n_samples).sum())
    assert _asymmetry(calm) < 1.3 * noise
    assert _asymmetry(windy) > 4 * noise  # the check can fail
    # the quadrant masses of the calm kernel are equal
    r0 = c0 = calm.shape[0] // 2
    rows, cols = np.indices(calm.shape)
    quadrant = (rows < r0).astype(int) * 2 + (cols < c0).astype(int)
    off_axes = (rows != r0) & (cols != c0)
    masses = [float(calm[off_axes & (quadrant == q)].sum()) for q in range(4)]
    assert max(masses) - min(masses) < 0.02


@pytest.mark.parametrize("event", ["ballistic", "glide", "parachute"])
@pytest.mark.parametrize("direction_rad", [-0.52, 2.0])
def test_wind_moves_the_centroid_by_mean_wind_times_mean_drop_time(event, direction_rad):
    a = get_aircraft("talon")
    params = RiskParams(n_samples=200_000)
    mission = MissionProfile(wind_speed_mps=Normal(6.0, 1.5), wind_direction_rad=Normal(direction_rad, 0.0))
    cell = 5.0 if event == "glide" else 1.0
    k = event_kernel(event, a, mission, params, cell, (2000, 2000), np.random.default_rng(4))
    north, east = k.centroid_m()
    shift = 6.0 * k.mean_drop_time_s
    expect = (shift * np.cos(direction_rad), shift * np.sin(direction_rad))
    assert north == pytest.approx(expect[0], abs=0.02 * shift + cell)
    assert east == pytest.approx(expect[1], abs=0.02 * shift + cell)
    calm = event_kernel(event, a, CALM, params, cell, (2000, 2000), np.random.default_rng(4))
    assert np.hypot(*calm.centroid_m()) < 0.02 * shift + cell


def test_flyaway_drifts_downwind():
    a = get_aircraft("phantom4")
    mission = MissionProfile(
        altitude_m=Normal(50.0, 0.0),
        wind_speed_mps=Normal(4.0, 0.0),
        wind_direction_rad=Normal(np.pi / 2, 0.0),
    )
    k = event_kernel(
        "flyaway", a, mission, RiskParams(n_samples=100_000), 50.0, (2000, 2000), np.random.default_rng(5)
    )
    north, east = k.centroid_m()
    # the straight-flight half (probability 1/2) drifts by wind x E[t] = 4 m/s x T/3, and every
    # sample drifts during its final glide by wind x h sqrt(1 + gamma^2) / v_glide
    from scipy.stats import truncnorm

    g = a.glide_ratio
    e_path = truncnorm.expect(lambda x: np.sqrt(1 + x * x), (-3, 3), loc=g.mean, scale=g.std)
    expect_east = 0.5 * 4.0 * a.max_flight_time_s / 3.0 + 4.0 * 50.0 * e_path / a.glide_speed_mps
    assert east == pytest.approx(expect_east, rel=0.02)
    assert abs(north) < 0.05 * expect_east


@pytest.mark.parametrize("sampler", [sample_ballistic, sample_glide, sample_parachute])
def test_slice_sum_3_7_matches_per_sample_wind(sampler):
    """(3.7) as written (drop-time slices shifted by wind x t_k) against the per-sample shift."""
    a = get_aircraft("talon")
    rng = np.random.default_rng(6)
    air = sampler(a, Normal(50.0, 5.0), 200_000, rng, S)
    wn, we = 7.0 * np.cos(-0.52), 7.0 * np.sin(-0.52)
    cell = 4.0 if sampler is not sample_glide else 10.0
    ground = apply_wind(air, np.full(air.n, wn), np.full(air.n, we))
    k = build_kernel(ground, cell, a.mass_kg, np.ones(air.n), (400, 400))
    pad = 4
    r = (k.center[0] + pad, k.center[1] + pad)
    ref = np.pad(k.pdf, pad)
    m = pdf_by_wind_slices(air, wn, we, cell, r, n_slices=64)
    assert m.shape == ref.shape
    assert float(m.sum()) == pytest.approx(1.0, abs=1e-9)

    def blocks(x: np.ndarray, b: int = 5) -> np.ndarray:
        x = np.pad(x, ((0, -x.shape[0] % b), (0, -x.shape[1] % b)))
        return x.reshape(x.shape[0] // b, b, x.shape[1] // b, b).sum(axis=(1, 3))

    l1 = float(np.abs(blocks(m) - blocks(ref)).sum())
    assert l1 < 0.05

    def centroid(x: np.ndarray) -> np.ndarray:
        rows, cols = np.indices(x.shape)
        return np.array([(rows * x).sum(), (cols * x).sum()]) / x.sum()

    np.testing.assert_allclose(centroid(m), centroid(ref), atol=0.1)
    # ignoring the wind, the slice sum is far from the per-sample result
    still = pdf_by_wind_slices(air, 0.0, 0.0, cell, r, n_slices=64)
    assert float(np.abs(blocks(still) - blocks(ref)).sum()) > 4 * l1


def test_per_cell_expectations():
    a = get_aircraft("mavic")
    k = event_kernel(
        "glide", a, MissionProfile(), RiskParams(n_samples=50_000), 5.0, (500, 500), np.random.default_rng(7)
    )
    hit = k.pdf > 0
    np.testing.assert_allclose(k.mean_energy_j[hit], 0.5 * a.mass_kg * a.glide_speed_mps**2)
    assert np.all(np.isnan(k.mean_energy_j[~hit]))
    b = event_kernel(
        "ballistic",
        a,
        MissionProfile(),
        RiskParams(n_samples=50_000),
        5.0,
        (500, 500),
        np.random.default_rng(7),
    )
    hit = b.pdf > 0
    # the PDF-weighted per-cell energies give back E[E_imp] (3.14)
    assert float((b.pdf[hit] * b.mean_energy_j[hit]).sum()) == pytest.approx(b.expected_energy_j, rel=1e-9)
    speed2 = b.mean_v_horizontal_mps[hit] ** 2 + b.mean_v_down_mps[hit] ** 2
    assert np.all(np.sqrt(speed2) <= b.mean_speed_mps[hit] * (1 + 1e-9))  # Jensen: |E v| <= E |v|
    assert np.all((b.mean_angle_rad[hit] > 0) & (b.mean_angle_rad[hit] <= np.pi / 2))
