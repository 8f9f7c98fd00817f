"""app.navigator.maps: the risk map as a service — requests, jobs and their state machine, stored versions.

Adapter-side domain (file I/O allowed in :mod:`.repository`); the maths is in :mod:`app.riskmap`.
"""

from __future__ import annotations

from app.navigator.maps.exceptions import InvalidJobRequest, InvalidTransition, RiskJobError
from app.navigator.maps.repository import LAYER_BANDS, RISK_BANDS, RiskMapRepository, StoredRiskMap

__all__ = [
    "LAYER_BANDS",
    "RISK_BANDS",
    "InvalidJobRequest",
    "InvalidTransition",
    "RiskJobError",
    "RiskMapRepository",
    "StoredRiskMap",
]
