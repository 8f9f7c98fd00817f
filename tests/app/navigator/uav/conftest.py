"""Small risk maps in a local repository for the plan-service unit tests."""

from __future__ import annotations

import numpy as np
import pytest

from app.navigator.maps.repository import RiskMapRepository, StoredRiskMap
from app.riskmap.geometry import MapGeometry

GEOMETRY = MapGeometry(rows=60, cols=80, cell_size_m=10.0, anchor_lat_deg=60.1699, anchor_lon_deg=24.9384)


def base_risk() -> np.ndarray:
    rng = np.random.default_rng(7)
    risk = rng.uniform(1e-8, 4e-7, GEOMETRY.shape)
    risk[5:50, 40] = -1.0  # a no-fly wall, open in the south
    return risk


@pytest.fixture
def repo(tmp_path):
    r = RiskMapRepository(tmp_path / "riskmaps")
    v1 = base_risk()
    r.save(StoredRiskMap("v1", GEOMETRY, v1, {}, {"elos_per_h": 1e-6}))
    v2 = v1.copy()
    v2[25:60, 60] = -1.0  # a new no-fly zone across the path from the southern passage to the goal
    r.save(StoredRiskMap("v2", GEOMETRY, v2, {}, {"elos_per_h": 1e-6}))
    other = MapGeometry(rows=20, cols=20, cell_size_m=10.0, anchor_lat_deg=60.1699, anchor_lon_deg=24.9384)
    r.save(StoredRiskMap("small", other, np.zeros((20, 20)), {}, {}))
    return r


def ll(row: float, col: float) -> dict[str, float]:
    lat, lon = GEOMETRY.cell_to_wgs84(row, col)
    return {"lat_deg": float(lat), "lon_deg": float(lon)}
