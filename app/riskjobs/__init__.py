"""app.riskjobs: the risk map as a service — requests, jobs and their state machine, stored versions.

Adapter-side domain (file I/O allowed in :mod:`.repository`); the maths is in :mod:`app.riskmap`.
"""

from __future__ import annotations

from app.riskjobs.exceptions import InvalidJobRequest, InvalidTransition, RiskJobError
from app.riskjobs.repository import LAYER_BANDS, RISK_BANDS, RiskMapRepository, StoredRiskMap

__all__ = [
    "LAYER_BANDS",
    "RISK_BANDS",
    "InvalidJobRequest",
    "InvalidTransition",
    "RiskJobError",
    "RiskMapRepository",
    "StoredRiskMap",
]
