"""Risk-cost normalisation (app.navigation.contract.normalisation): range, order, validated parameters.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.navigation.contract import (
    RiskNormalisation,
)
from app.navigation.exceptions import InvalidParameter


@pytest.mark.parametrize("method", ["linear", "log"])
def test_normalisation_range_and_order(method: str) -> None:
    rng = np.random.default_rng(1)
    R = np.concatenate([rng.uniform(0, 1e-6, 1000), [0.0, 1e-6, 2e-6, -1.0, np.nan, 9.999999e-7]])
    norm = RiskNormalisation(method=method, r_min=0.05)  # type: ignore[arg-type]
    rc = norm.apply(R, 1e-6)
    fly = (R >= 0) & (R < 1e-6)
    assert np.all(rc[fly] >= 0.05) and np.all(rc[fly] < 1.0)  # never 0, flyable never 1
    assert np.all(rc[~fly] == 1.0)  # -1, NaN and >= ELOS are not flyable
    order = np.argsort(R[fly])
    assert np.all(np.diff(rc[fly][order]) >= 0)  # monotone in the risk
    if method == "linear":  # the documented formula, independently
        assert np.allclose(rc[fly], 0.05 + 0.95 * R[fly] / 1e-6)


def test_normalisation_parameters_are_validated() -> None:
    with pytest.raises(InvalidParameter) as e:
        RiskNormalisation(r_min=0.0)
    assert e.value.name == "normalisation.r_min"
    with pytest.raises(InvalidParameter):
        RiskNormalisation(method="cubic")  # type: ignore[arg-type]
