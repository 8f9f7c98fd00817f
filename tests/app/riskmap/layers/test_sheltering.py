"""Sheltering (app.riskmap.layers.sheltering): priority painting, the tag table, groups of polygons.
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from app.riskmap.exceptions import LayerShapeError
from app.riskmap.layers import (
    coverage_fraction,
    sheltering_layer,
    sheltering_value_for_tags,
)
from tests.app.riskmap.layers.conftest import G


def test_sheltering_priority_painting_and_tag_table() -> None:
    park = shapely.box(-52.5, -42, 0, 42)
    building = shapely.box(-21, -7, 0, 7)
    S = sheltering_layer(G, [park, building], [2.5, 7.5], default=0.0)
    frac_b = coverage_fraction(G, [building])
    frac_p = coverage_fraction(G, [park])
    np.testing.assert_array_equal(S == 7.5, frac_b >= 0.5)
    np.testing.assert_array_equal(S == 2.5, (frac_p >= 0.5) & (frac_b < 0.5))
    assert sheltering_value_for_tags({"natural": "tree"}) == 2.5
    assert sheltering_value_for_tags({"landuse": "grass"}) == 0.0
    with pytest.raises(LayerShapeError):
        sheltering_layer(G, [park], [11.0])


def test_sheltering_groups_claim_cells_together() -> None:
    # two buildings covering 40% + 30% of a cell: alone neither claims it, as a group they do
    cs = G.cell_size_m
    w, _, _, n = G.bounds_enu_m
    a = shapely.box(w, n - cs, w + 0.4 * cs, n)
    b = shapely.box(w + 0.4 * cs, n - cs, w + 0.7 * cs, n)
    alone = sheltering_layer(G, [a, b], [7.5, 5.0])
    grouped = sheltering_layer(G, [a, b], [7.5, 5.0], priorities=[1, 1])
    assert alone[0, 0] == 2.5 and grouped[0, 0] == 7.5  # value of the larger overlap
    assert (grouped[1:, :] == 2.5).all() and (grouped[0, 1:] == 2.5).all()
    with pytest.raises(LayerShapeError, match="priorities"):
        sheltering_layer(G, [a, b], [7.5, 5.0], priorities=[1])
