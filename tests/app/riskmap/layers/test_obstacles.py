"""Obstacles (app.riskmap.layers.obstacles): heights from OSM tags, maximum over touching buildings.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.riskmap.layers import (
    building_height_from_tags,
    obstacle_layer,
    polygon_cell_overlaps_reference,
)
from tests.app.riskmap.layers.conftest import G, random_polygons


@pytest.mark.parametrize(
    ("tags", "expected"),
    [
        ({"height": "12.13 m"}, (12.13, "height")),
        ({"height": "39", "building:levels": "5"}, (39.0, "height")),
        ({"height": "12,5"}, (12.5, "height")),
        ({"height": "40 ft"}, (12.192, "height")),
        ({"height": "tall", "building:levels": "3.5"}, (10.5, "levels")),
        ({"building:levels": "4", "roof:levels": "1"}, (15.0, "levels")),
        ({"building:levels": "-1"}, (10.0, "default")),
        ({"height": None, "building:levels": None}, (10.0, "default")),
    ],
)
def test_building_height_from_tags(tags: dict[str, str | None], expected: tuple[float, str]) -> None:
    h, src = building_height_from_tags(tags)
    assert src == expected[1] and h == pytest.approx(expected[0])


def test_obstacle_layer_is_max_over_touching_buildings() -> None:
    polys = random_polygons(np.random.default_rng(4), 20)
    heights = np.arange(1.0, len(polys) + 1.0)
    O = obstacle_layer(G, polys, heights)
    ref = polygon_cell_overlaps_reference(G, polys)
    expected = np.zeros(G.shape)
    for (k, r, c), _ in ref.items():
        expected[r, c] = max(expected[r, c], heights[k])
    np.testing.assert_array_equal(O, expected)
