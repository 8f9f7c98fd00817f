"""The two demo areas: shapes, ranges, provenance, and population totals against the inputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.navigator.maps.formats.demo import helsinki_layers, milan_layers
from app.navigator.maps.formats.population import census_population_in, read_census_grid


def test_helsinki_layers(datasets: Path) -> None:
    L = helsinki_layers(20.0, 50.0, data_dir=datasets, hour=10.0)
    g = L.geometry
    assert g.cell_size_m == 20.0 and 800 < g.width_m < 1100 and 1600 < g.height_m < 1700
    assert L.obstacle_height_m.max() == 70.0
    assert (L.no_fly == -1).sum() > 0 and set(np.unique(L.no_fly)) == {0.0, -1.0}
    assert (L.coverage >= 0).all() and (L.coverage <= 10).all()
    night = helsinki_layers(20.0, 50.0, data_dir=datasets, hour=3.0)
    assert night.population_density_ppl_per_m2.sum() < L.population_density_ppl_per_m2.sum()
    above = helsinki_layers(20.0, 130.0, data_dir=datasets)
    assert (above.no_fly == 0).all()  # the fictitious zones end at 120 m AGL
    assert set(L.sources) == set(L.arrays())


def test_milan_layers_population_matches_census(datasets: Path) -> None:
    L = milan_layers(100.0, 50.0, data_dir=datasets)
    g = L.geometry
    census = read_census_grid(datasets / "population" / "milan_istat2021_500m.geojson")
    total = (L.population_density_ppl_per_m2 * g.cell_area_m2).sum()
    assert total == pytest.approx(census_population_in(g, census), rel=1e-6)
    # central Milan: a dense city centre (the thesis' Turin averages 6939 people/km2)
    assert 5_000 < L.population_density_ppl_per_m2.mean() * 1e6 < 30_000
    assert (L.sheltering == 2.5).all() and (L.obstacle_height_m == 0).all()
    assert (L.no_fly == -1).any()
