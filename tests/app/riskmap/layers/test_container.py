"""The five layers together (app.riskmap.layers.container): validation naming the field, the differential map
(4.10), content ids, the assessment's input.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.riskmap.exceptions import LayerShapeError
from app.riskmap.layers import (
    Layers,
    differential_map,
    map_version_id,
)
from tests.app.riskmap.layers.conftest import G


def test_layers_validation_names_field() -> None:
    z = np.zeros(G.shape)
    ok = Layers(G, z, z, z + 2.5, z, z + 5)
    assert set(ok.arrays()) == {
        "population_density_ppl_per_m2",
        "obstacle_height_m",
        "sheltering",
        "no_fly",
        "coverage",
    }
    for name, bad in [
        ("sheltering", z + 11),
        ("no_fly", z + 1),
        ("coverage", z - 1),
        ("population_density_ppl_per_m2", np.zeros((2, 2))),
        ("obstacle_height_m", z * np.nan),
    ]:
        kw = ok.arrays() | {name: bad}
        with pytest.raises(LayerShapeError) as ei:
            Layers(G, **kw)
        assert ei.value.field == name
    assert ok.with_population(z + 0.1, "x").population_density_ppl_per_m2[0, 0] == 0.1


def test_differential_map_4_10() -> None:
    rng = np.random.default_rng(5)
    prev = rng.uniform(0, 1e-6, (20, 20))
    cur = prev.copy()
    cur[2:5, 3:6] *= 2.0  # risk up
    cur[10, 10] = -1.0  # became forbidden
    cur[11, 11] *= 0.5  # risk down
    prev[0, 0] = cur[0, 0] = -1.0  # stays forbidden
    diff = differential_map(prev, cur)
    expected = np.zeros((20, 20), np.uint8)
    expected[2:5, 3:6] = 1
    expected[10, 10] = 1
    np.testing.assert_array_equal(diff, expected)


def test_map_version_id_changes_with_any_input() -> None:
    a = {"D": np.zeros((3, 3)), "S": np.full((3, 3), 2.5)}
    base = map_version_id(a, {"altitude_m": 50})
    assert base == map_version_id({"S": a["S"], "D": a["D"]}, {"altitude_m": 50})
    b = {"D": a["D"].copy(), "S": a["S"]}
    b["D"][1, 1] = 1e-9
    ids = {
        base,
        map_version_id(b, {"altitude_m": 50}),
        map_version_id(a, {"altitude_m": 51}),
        map_version_id({"D": a["D"].astype(np.float32), "S": a["S"]}, {"altitude_m": 50}),
    }
    assert len(ids) == 4


def test_layers_feed_the_assessment_input() -> None:
    rng = np.random.default_rng(8)
    z = np.zeros(G.shape)
    L = Layers(G, rng.uniform(0, 0.01, G.shape), z, z + 2.5, z, z + 5)
    R = L.as_risk_layers()
    assert R.cell_size_m == G.cell_size_m
    np.testing.assert_array_equal(R.population_per_m2, L.population_density_ppl_per_m2)


def test_layers_content_id() -> None:
    z = np.zeros(G.shape)
    a = Layers(G, z + 0.01, z, z + 2.5, z, z + 5)
    assert a.content_id({"aircraft": "bebop"}) == Layers(G, z + 0.01, z, z + 2.5, z, z + 5).content_id(
        {"aircraft": "bebop"}
    )
    others = {
        a.content_id({"aircraft": "bebop"}),
        a.content_id({"aircraft": "evo"}),
        a.with_population(z + 0.02).content_id({"aircraft": "bebop"}),
        Layers(G, z + 0.01, z, z + 2.5, z, z + 5, altitude_agl_m=60.0).content_id({"aircraft": "bebop"}),
    }
    assert len(others) == 4
