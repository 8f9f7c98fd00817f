"""No-fly zones (app.riskmap.layers.no_fly): vertical limits and restrictions.
"""

from __future__ import annotations

import numpy as np
import shapely

from app.riskmap.layers import (
    AirspaceZone,
    VerticalLimit,
    coverage_fraction,
    no_fly_layer,
)
from tests.app.riskmap.layers.conftest import G


def test_no_fly_vertical_limits_and_restrictions() -> None:
    lat, lon = G.cell_to_wgs84(5, 5)
    poly = shapely.Point(float(lon), float(lat)).buffer(1e-4)
    z = AirspaceZone("Z1", poly, lower=VerticalLimit(30.0), upper=VerticalLimit(400.0, "AGL", "FT"))
    assert z.is_active(50.0) and z.is_active(30.0) and z.is_active(121.9)
    assert not z.is_active(29.9) and not z.is_active(122.0)
    F = no_fly_layer(G, [z], 50.0)
    assert set(np.unique(F)) == {0.0, -1.0} and F[5, 5] == -1
    assert (no_fly_layer(G, [z], 150.0) == 0).all()
    assert (no_fly_layer(G, [z], 50.0, authorised_zone_ids=frozenset({"Z1"})) == 0).all()
    z_amsl = AirspaceZone("Z2", poly, lower=VerticalLimit(300.0, "AMSL"), upper=VerticalLimit(500.0, "AMSL"))
    assert z_amsl.is_active(50.0, ground_elevation_m=260.0) and not z_amsl.is_active(50.0)
    free = AirspaceZone("Z3", poly, restriction="NO_RESTRICTION")
    assert (no_fly_layer(G, [free], 50.0) == 0).all()
    # forbidden cells are exactly the cells the zone overlaps
    frac = coverage_fraction(G, [G.geometry_to_enu(poly)])
    np.testing.assert_array_equal(F == -1, frac > 0)
