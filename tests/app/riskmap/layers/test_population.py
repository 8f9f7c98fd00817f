"""Population density (app.riskmap.layers.population): people conserved, dasymetric estimate, day profile.
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from shapely import affinity

from app.riskmap.exceptions import LayerShapeError, MapInputError
from app.riskmap.layers import (
    DasymetricParams,
    area_weighted_density,
    building_use,
    dasymetric_population,
    population_at_hour,
)
from tests.app.riskmap.layers.conftest import G


def test_area_weighted_density_conserves_people() -> None:
    # a 20 m census grid shifted and rotated against the 7 m map grid
    rng = np.random.default_rng(3)
    cells = [
        affinity.rotate(shapely.box(x, y, x + 20, y + 20), 17, origin=(0, 0))
        for x in range(-80, 80, 20)
        for y in range(-80, 80, 20)
    ]
    dens = rng.uniform(0, 0.05, len(cells))
    D = area_weighted_density(G, cells, dens)
    fp = G.footprint_enu()
    expected = sum(d * c.intersection(fp).area for d, c in zip(dens, cells, strict=True))
    assert (D * G.cell_area_m2).sum() == pytest.approx(expected, rel=1e-9)
    with pytest.raises(LayerShapeError, match="density_per_m2"):
        area_weighted_density(G, cells, dens[:-1])


def test_dasymetric_population_conserves_building_people() -> None:
    b1 = shapely.box(-30, -20, -10, 0)  # 400 m2
    b2 = affinity.rotate(shapely.box(0, 0, 20, 10), 30)  # 200 m2
    b3 = shapely.box(10, -30, 15, -25)  # roof: no people
    tags = [
        {"building": "apartments", "building:levels": "5"},
        {"building": "office", "height": "12"},
        {"building": "roof"},
    ]
    p = DasymetricParams()
    res, work = dasymetric_population(G, [b1, b2, b3], tags, p)
    assert (res * G.cell_area_m2).sum() == pytest.approx(400 * 5 / 40.0)
    assert (work * G.cell_area_m2).sum() == pytest.approx(200 * 4 / 25.0)
    assert building_use({"building": "yes"}) == "mixed" and building_use({"building": "shed"}) == "none"


def test_population_at_hour_interpolates_profile() -> None:
    res = np.full((2, 2), 0.01)
    work = np.full((2, 2), 0.02)
    night = population_at_hour(res, work, 3.0)
    noon = population_at_hour(res, work, 10.0)
    half = population_at_hour(res, work, 9.5)
    np.testing.assert_allclose(half, 0.5 * (population_at_hour(res, work, 9.0) + noon))
    assert noon.sum() > night.sum()  # workplaces dominate in the day
    with pytest.raises(MapInputError, match="hour"):
        population_at_hour(res, work, 24.0)
