"""Coverage (app.riskmap.layers.coverage): the antenna model against the hand formula, blending reports.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.riskmap.exceptions import LayerShapeError
from app.riskmap.layers import (
    AntennaSite,
    CoverageModel,
    coverage_from_antennas,
    update_coverage,
)
from tests.app.riskmap.layers.conftest import G


def test_coverage_model_against_hand_formula() -> None:
    lat, lon = G.cell_to_wgs84(0, 0)
    site = AntennaSite(float(lat), float(lon), height_m=30.0, eirp_dbm=30.0)
    C = coverage_from_antennas(G, [site], 30.0)
    e, n = G.cell_centres_enu()
    e0, n0 = G.cell_to_enu(0, 0)
    d = np.maximum(np.hypot(e - e0, n - n0), 1.0)
    pl = 20 * math.log10(4 * math.pi * 1.8e9 / 299_792_458.0) + 27.0 * np.log10(d)
    expected = np.clip(10 * (30.0 - pl + 120.0) / 40.0, 0, 10)
    np.testing.assert_allclose(C, expected, atol=1e-6)
    far = CoverageModel(path_loss_exponent=4.0)
    assert (coverage_from_antennas(G, [site], 30.0, far) <= C + 1e-12).all()


def test_update_coverage_blends_reports() -> None:
    C = np.full((3, 3), 8.0)
    C2 = update_coverage(C, [1, 1, 2], [1, 1, 0], [2.0, 4.0, 0.0], weight=0.5)
    assert C2[1, 1] == pytest.approx(0.5 * 8 + 0.5 * 3) and C2[2, 0] == 4.0 and C2[0, 0] == 8.0
    assert C[1, 1] == 8.0  # input untouched
    with pytest.raises(LayerShapeError, match="rows"):
        update_coverage(C, [3], [0], [1.0])
