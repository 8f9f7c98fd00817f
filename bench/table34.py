"""Reproduction in kind of the thesis' Table 3.4 on the real Milan population (ISTAT 2021 census).

Run: ``.venv/bin/python bench/table34.py [--cell-size 10] [--samples 200000] [--seed 0]``.

The map: central Milan, 4.05 x 3.52 km on the Duomo (the size of the thesis' Turin map, §3.4.1),
population from the ISTAT 500 m grid, no building data (obstacles 0, sheltering 2.5), no no-fly
zone and full coverage so every cell is assessed (Table 3.4 reports the event maps, before merging).
Mission of §3.4: altitude N(50, 5) m, wind N(5, 1) m/s towards -0.52 rad. For each vehicle of
Table 3.2 and each event: min / max / mean of P_casualty over the cells [1/h], printed as Markdown;
then the checks in kind of §3.4, and for the Phantom 4's parachute the energy numbers.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from app.navigator.maps.formats.demo import milan_layers
from app.riskmap import (
    AIRCRAFT_CATALOGUE,
    ELOS_PER_H,
    EVENTS,
    MissionProfile,
    RiskParams,
    assess_risk,
    parachute_terminal_velocity_mps,
)
from app.riskmap.descent import AIR_DENSITY_KGPM3, GRAVITY_MPS2

ORDER = ("talon", "phantom4", "inspire", "disco", "mavic", "bebop", "evo")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cell-size", type=float, default=10.0)
    ap.add_argument("--samples", type=int, default=200_000)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()

    t0 = time.perf_counter()
    lay = milan_layers(cell_size_m=a.cell_size)
    rl = lay.as_risk_layers()
    rl = type(rl)(
        population_per_m2=rl.population_per_m2,
        obstacle_height_m=rl.obstacle_height_m,
        sheltering=rl.sheltering,
        no_fly=np.zeros_like(rl.no_fly),
        coverage=np.full_like(rl.coverage, 10.0),
        cell_size_m=rl.cell_size_m,
    )
    D = rl.population_per_m2
    print(
        f"Milan {lay.geometry.rows} x {lay.geometry.cols} cells of {a.cell_size:g} m; population "
        f"{D.min() * 1e6:.0f}-{D.max() * 1e6:.0f} people/km2 (mean {D.mean() * 1e6:.0f}); "
        f"layers in {time.perf_counter() - t0:.1f} s\n"
    )
    mission = MissionProfile()
    params = RiskParams(n_samples=a.samples)
    results = {}
    for ac_id in ORDER:
        t = time.perf_counter()
        results[ac_id] = assess_risk(
            rl, AIRCRAFT_CATALOGUE[ac_id], mission, params, np.random.default_rng(a.seed)
        )
        print(f"  {ac_id:9s} assessed in {time.perf_counter() - t:.2f} s")

    def cell(ac_id: str, e: str) -> str:
        r = results[ac_id].events.get(e)
        if r is None:
            return "— (rate 0)"
        s = r.stats
        if s.max_per_h == 0:
            return "0"
        return f"{s.min_per_h:.1e} / {s.max_per_h:.1e} / {s.mean_per_h:.1e}"

    print("\n| vehicle | " + " | ".join(EVENTS) + " | total mean |")
    print("|---|" + "---|" * (len(EVENTS) + 1))
    for ac_id in ORDER:
        tot = results[ac_id].stats
        name = AIRCRAFT_CATALOGUE[ac_id].name
        print(f"| {name} | " + " | ".join(cell(ac_id, e) for e in EVENTS) + f" | {tot.mean_per_h:.2e} |")
    print("\n(min / max / mean P_casualty [1/h] over the cells; 0 = energy below beta = 34 J everywhere)\n")

    # ---------------------------------------------------------------- checks in kind (§3.4)
    ok = True

    def check(cond: bool, text: str) -> None:
        nonlocal ok
        ok &= bool(cond)
        print(f"[{'ok' if cond else 'FAIL'}] {text}")

    populated = D > 0
    talon = results["talon"].total_per_h
    check(
        bool(np.all(talon[populated] > ELOS_PER_H)),
        f"Talon above the ELOS on every populated cell (min {talon[populated].min():.2e} /h)",
    )
    for ac_id in ("mavic", "bebop"):
        r = results[ac_id]
        others = {e: r.events[e].stats.max_per_h for e in ("glide", "parachute", "flyaway") if e in r.events}
        energies = {e: round(r.events[e].stats.expected_energy_j, 1) for e in others}
        check(
            r.events["ballistic"].stats.max_per_h > 0 and all(v == 0 for v in others.values()),
            f"{ac_id}: ballistic risk only (E[E] of the others {energies} J <= beta 34 J)",
        )
    mean = {k: v.stats.mean_per_h for k, v in results.items()}
    check(
        mean["talon"] > mean["inspire"] > mean["phantom4"],
        f"mean risk Talon {mean['talon']:.2e} > Inspire {mean['inspire']:.2e}"
        f" > Phantom 4 {mean['phantom4']:.2e}",
    )
    check(mean["evo"] < mean["phantom4"], f"EVO {mean['evo']:.2e} below the Phantom 4 {mean['phantom4']:.2e}")
    p4 = results["phantom4"]
    share = float(
        np.mean(
            p4.events["ballistic"].p_casualty_per_h
            > sum(p4.events[e].p_casualty_per_h for e in EVENTS if e != "ballistic" and e in p4.events)
        )
    )
    check(share > 0.5, f"Phantom 4 dominated by the ballistic event on {100 * share:.0f}% of the cells")

    # ---------------------------------------------------------------- Phantom 4 parachute energy
    ac = AIRCRAFT_CATALOGUE["phantom4"]
    par = ac.parachute
    assert par is not None
    e_par = p4.events["parachute"].stats.expected_energy_j
    v_t = parachute_terminal_velocity_mps(ac.mass_kg, par.drag_coefficient.mean, par.area_m2)
    w = mission.wind_speed_mps
    e_vert = 0.5 * ac.mass_kg * v_t**2
    e_wind = 0.5 * ac.mass_kg * (v_t**2 + w.mean**2 + w.std**2)
    v_beta = math.sqrt(2 * 34.0 / ac.mass_kg)
    cd_beta = 2 * ac.mass_kg * GRAVITY_MPS2 / (AIR_DENSITY_KGPM3 * par.area_m2 * v_beta**2)
    rng = np.random.default_rng(a.seed)
    cd = np.maximum(par.drag_coefficient.sample(rng, 200_000), params.min_drag_coefficient)
    e_vert_mc = float(np.mean(ac.mass_kg**2 * GRAVITY_MPS2 / (AIR_DENSITY_KGPM3 * cd * par.area_m2)))
    ps = p4.events["parachute"].stats
    rho_beta = 2 * ac.mass_kg * GRAVITY_MPS2 / (par.drag_coefficient.mean * par.area_m2 * v_beta**2)
    print(
        f"\nPhantom 4 parachute (why it is not nil here): m = {ac.mass_kg} kg, A = {par.area_m2} m2, "
        f"Cd ~ N({par.drag_coefficient.mean}, {par.drag_coefficient.std}).\n"
        f"  terminal velocity sqrt(2mg/(rho Cd A)) at the mean Cd = {v_t:.2f} m/s -> vertical energy "
        f"{e_vert:.1f} J, just above beta = 34 J (below it if v_t < {v_beta:.2f} m/s: Cd > {cd_beta:.2f}, "
        f"or air density > {rho_beta:.3f} kg/m3 instead of {AIR_DENSITY_KGPM3}).\n"
        f"  averaging over the sampled Cd (E[1/Cd] > 1/E[Cd]) the vertical energy is {e_vert_mc:.1f} J;\n"
        f"  the impact also carries the wind's horizontal speed N({w.mean:g}, {w.std:g}) m/s (§3.3.3: the "
        f"canopy drifts with the wind): m/2 (v_t^2 + E[w^2]) = {e_wind:.1f} J; the assessment's "
        f"E[E] = {e_par:.1f} J.\n"
        f"  So P_fatality > 0 and the parachute risk is small but not nil (max {ps.max_per_h:.1e} /h, "
        f"mean {ps.mean_per_h:.1e} /h, {ps.mean_per_h / p4.stats.mean_per_h * 100:.0f}% of the total mean).\n"
        f"  The thesis' nil matches the vertical speed alone at the mean Cd with a slightly denser air or "
        f"a larger Cd, without the wind drift in the impact speed."
    )
    print(f"\ntotal {time.perf_counter() - t0:.1f} s; checks {'all passed' if ok else 'FAILED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
