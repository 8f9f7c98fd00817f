"""Risk-cost normalisation (thesis §4.3.1): the risk per hour R becomes the risk cost r_c in (0, 1].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numba as nb
import numpy as np
from numpy.typing import NDArray

from app.navigation.exceptions import InvalidParameter

__all__ = ["RiskNormalisation"]


FloatArray = NDArray[np.float64]


@nb.njit(cache=True)
def _normalise_kernel(R: Any, out: Any, elos: float, r_min: float, log: bool, decades: float) -> None:
    """One pass over the grid: r_c in [r_min, 1), forbidden (NaN, < 0, >= ELOS) exactly 1."""
    top = np.nextafter(1.0, 0.0)  # a flyable cell never reaches 1 by rounding
    floor = elos * 10.0 ** (-decades)
    for i in range(R.size):
        r = R[i]
        if r >= 0.0 and r < elos:  # False for NaN
            frac = r / elos
            if log:
                frac = 0.0 if r <= floor else min(math.log10(r / floor) / decades, 1.0)
            out[i] = min(r_min + (1.0 - r_min) * frac, top)
        else:
            out[i] = 1.0


@dataclass(frozen=True)
class RiskNormalisation:
    """How the risk per hour R becomes the risk cost r_c in (0, 1] of §4.3.1.

    Flyable cells (``0 <= R < ELOS``) get

    * ``method="linear"`` (default): ``r_c = r_min + (1 - r_min) * R / ELOS``;
    * ``method="log"``: ``r_c = r_min + (1 - r_min) * clip(log10(R / R_floor) / decades, 0, 1)`` with
      ``R_floor = ELOS * 10**-decades`` (risk spans many decades in real maps; this spreads them).

    Forbidden cells (``R < 0``, NaN, ``R >= ELOS``) get ``r_c = 1``. ``r_min`` (default 0.1) is the cost
    of one metre over a risk-free cell relative to one metre at the ELOS: it sets the length/risk
    trade-off and keeps r_c > 0 ("we cannot say that no one will be involved in the crash").

    >>> RiskNormalisation().r_min
    0.1
    """

    method: Literal["linear", "log"] = "linear"
    r_min: float = 0.1
    decades: float = 4.0

    def __post_init__(self) -> None:
        if self.method not in ("linear", "log"):
            raise InvalidParameter("normalisation.method", f"must be 'linear' or 'log', got {self.method!r}")
        if not (0.0 < self.r_min < 1.0):
            raise InvalidParameter("normalisation.r_min", f"must be in (0, 1), got {self.r_min}")
        if not (self.decades > 0.0 and math.isfinite(self.decades)):
            raise InvalidParameter("normalisation.decades", f"must be > 0, got {self.decades}")

    def apply(self, risk_per_h: NDArray[Any], elos_per_h: float) -> FloatArray:
        """Return r_c (same shape as ``risk_per_h``), forbidden cells exactly 1.0.

        >>> RiskNormalisation().apply(np.array([0.0, 5e-7, 1e-6, -1.0]), 1e-6).tolist()
        [0.1, 0.55, 1.0, 1.0]
        """
        R = np.ascontiguousarray(risk_per_h, dtype=np.float64)
        out = np.empty_like(R)
        _normalise_kernel(
            R.reshape(-1), out.reshape(-1), float(elos_per_h), self.r_min, self.method == "log", self.decades
        )
        return out
