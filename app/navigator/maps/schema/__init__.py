"""Risk-map requests: the public schema, their validation (every error names its field) and the content
hash that makes a submission idempotent.

A request names an area (WGS84 bbox, or a GeoJSON polygon in any CRS PROJ knows), a cell size, an
aircraft (an id of Table 3.2 or a user-defined aircraft), the altitude distribution, the wind, the
required coverage c* of (3.16), the sources of the layers and the model parameters. The server reads
only named datasets of the carried data folder or documents sent inline; local file paths are accepted
only from the CLI (``allow_paths=True``).

Modules: :mod:`.models` (the public pydantic schema), :mod:`.validation` (the checks that need more than
types, and the content hash), :mod:`.datasets` (the named datasets a request may use).

:func:`validate_request` turns a JSON body into a :class:`RiskMapSpec` (the validated objects and the
canonical request) or raises :class:`~app.navigator.maps.exceptions.InvalidJobRequest`. The job id is
:func:`request_key` of the canonical request: the same inputs give the same id.
"""

from app.navigator.maps.schema.datasets import DATASETS
from app.navigator.maps.schema.models import (
    AreaIn,
    BuildingsIn,
    CoverageIn,
    NormalIn,
    ParamsIn,
    PopulationIn,
    RiskMapRequestIn,
    SourcesIn,
    WindIn,
    ZoneSourceIn,
)
from app.navigator.maps.schema.validation import (
    MODEL_VERSION,
    JobLimits,
    RiskMapSpec,
    request_key,
    validate_request,
    with_population,
)

__all__ = [
    "DATASETS",
    "MODEL_VERSION",
    "AreaIn",
    "BuildingsIn",
    "CoverageIn",
    "JobLimits",
    "NormalIn",
    "ParamsIn",
    "PopulationIn",
    "RiskMapRequestIn",
    "RiskMapSpec",
    "SourcesIn",
    "WindIn",
    "ZoneSourceIn",
    "request_key",
    "validate_request",
    "with_population",
]
