"""Population density D [people/m2] (thesis §3.2.2): area-weighted resampling of a census polygon grid,
a dasymetric estimate from building footprints, and its variation by hour of the day.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry.base import BaseGeometry

from app.riskmap.exceptions import LayerShapeError, MapInputError
from app.riskmap.geometry import MapGeometry
from app.riskmap.layers.obstacles import _parse_number, building_height_from_tags
from app.riskmap.layers.rasterise import _as_polygon_array, polygon_cell_overlaps

__all__ = [
    "DEFAULT_DAY_PROFILE",
    "DasymetricParams",
    "DayProfile",
    "area_weighted_density",
    "building_use",
    "dasymetric_population",
    "population_at_hour",
]


FloatArray = NDArray[np.float64]


def area_weighted_density(
    geometry: MapGeometry, polygons_enu: Sequence[BaseGeometry], density_per_m2: ArrayLike
) -> FloatArray:
    """Area-weighted resampling of per-polygon densities onto the map (§3.2.2).

    ``D[cell] = sum_j area(cell ∩ P_j) * d_j / cell_area``: the number of people
    ``sum D * cell_area`` equals ``sum_j d_j * area(P_j ∩ map)`` (conservation). Polygons should not
    overlap (a census grid does not).

    Examples
    --------
    >>> g = MapGeometry(rows=1, cols=1, cell_size_m=10.0, anchor_lat_deg=0.0, anchor_lon_deg=0.0)
    >>> area_weighted_density(g, [shapely.box(-5, -5, 0, 5)], [0.02]).tolist()
    [[0.01]]
    """
    d = np.asarray(density_per_m2, dtype=np.float64).reshape(-1)
    polys = _as_polygon_array(polygons_enu, "polygons")
    if d.size != polys.size:
        raise LayerShapeError("density_per_m2", f"has {d.size} values for {polys.size} polygons")
    if d.size and not (np.all(np.isfinite(d)) and np.all(d >= 0)):
        raise LayerShapeError("density_per_m2", "must be finite and >= 0")
    out = np.zeros(geometry.shape, dtype=np.float64)
    if polys.size == 0:
        return out
    ov = polygon_cell_overlaps(geometry, polys)
    np.add.at(out.reshape(-1), ov.flat(geometry), ov.area_m2 * d[ov.poly_index])
    out /= geometry.cell_area_m2
    return out


_RESIDENTIAL = frozenset(
    {
        "apartments",
        "residential",
        "house",
        "detached",
        "semidetached_house",
        "terrace",
        "dormitory",
        "bungalow",
        "farm",
        "houseboat",
    }
)


_WORKPLACE = frozenset(
    {
        "office",
        "commercial",
        "retail",
        "industrial",
        "warehouse",
        "public",
        "civic",
        "government",
        "school",
        "university",
        "college",
        "kindergarten",
        "hospital",
        "hotel",
        "train_station",
        "transportation",
        "church",
        "cathedral",
        "chapel",
        "museum",
        "theatre",
        "sports_hall",
        "supermarket",
        "manufacture",
        "bank",
        "parliament",
        "townhall",
        "library",
    }
)


_NON_HABITABLE = frozenset(
    {
        "roof",
        "shed",
        "garage",
        "garages",
        "carport",
        "kiosk",
        "hut",
        "bunker",
        "ruins",
        "service",
        "transformer_tower",
        "construction",
        "toilets",
        "bridge",
        "container",
        "tent",
        "parking",
    }
)


def building_use(tags: Mapping[str, Any]) -> Literal["residential", "workplace", "mixed", "none"]:
    """Use class of an OSM building from its ``building`` tag (used by :func:`dasymetric_population`).

    ``apartments``/``residential``/``house``... -> residential; ``office``/``retail``/``public``/
    ``school``/``church``... -> workplace; ``roof``/``shed``/``garage``/``kiosk``... -> none; anything
    else (chiefly ``yes``, 70% of central Helsinki) -> mixed.

    Examples
    --------
    >>> building_use({"building": "apartments"}), building_use({"building": "yes"})
    ('residential', 'mixed')
    """
    kind = str(tags.get("building") or "yes").strip().lower()
    if kind in _RESIDENTIAL:
        return "residential"
    if kind in _WORKPLACE:
        return "workplace"
    if kind in _NON_HABITABLE:
        return "none"
    return "mixed"


@dataclass(frozen=True)
class DasymetricParams:
    """Parameters of the building-based population estimate.

    Attributes
    ----------
    floor_area_per_resident_m2 : float
        Gross residential floor area per resident: 40 m2 (Statistics Finland 2022, dwelling floor
        area per person ~40 m2; EU-SILC averages are 35-45 m2).
    floor_area_per_worker_m2 : float
        Gross floor area per person present in a workplace building at peak: 25 m2 (offices are
        planned at 10-20 m2/workstation net; retail, schools and public buildings vary widely).
    mixed_residential_share : float
        Share of a ``mixed`` (untyped) building's floor area that is residential (0.5: central
        mixed-use blocks; the rest counts as workplace).
    storey_height_m : float
        Converts a known height to storeys when ``building:levels`` is missing.
    default_levels : float
        Storeys assumed when neither height nor levels is tagged.
    """

    floor_area_per_resident_m2: float = 40.0
    floor_area_per_worker_m2: float = 25.0
    mixed_residential_share: float = 0.5
    storey_height_m: float = 3.0
    default_levels: float = 4.0

    def __post_init__(self) -> None:
        for name in (
            "floor_area_per_resident_m2",
            "floor_area_per_worker_m2",
            "storey_height_m",
            "default_levels",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise MapInputError(name, f"must be > 0, got {v!r}")
        if not 0.0 <= self.mixed_residential_share <= 1.0:
            raise MapInputError("mixed_residential_share", "must be in [0, 1]")


def _levels(tags: Mapping[str, Any], params: DasymetricParams) -> float:
    lv = _parse_number(tags.get("building:levels"))
    if lv is not None and lv[0] > 0 and lv[1] == "":
        return lv[0]
    h, src = building_height_from_tags(tags, storey_height_m=params.storey_height_m)
    if src == "height":
        return max(1.0, round(h / params.storey_height_m))
    return params.default_levels


def dasymetric_population(
    geometry: MapGeometry,
    polygons_enu: Sequence[BaseGeometry],
    tags: Sequence[Mapping[str, Any]],
    params: DasymetricParams | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Residents and workplace occupants [people/m2] estimated from building footprints (§3.2.2).

    For each building: floor area = footprint area x storeys; residents = residential floor area /
    ``floor_area_per_resident_m2``, workers = workplace floor area / ``floor_area_per_worker_m2``
    (split by :func:`building_use`); each building's people spread over its footprint cells in
    proportion to overlap area. Combine the two with :func:`population_at_hour`.

    Returns
    -------
    (resident_density, workplace_density) in people/m2.
    """
    p = params or DasymetricParams()
    polys = _as_polygon_array(polygons_enu, "polygons")
    if len(tags) != polys.size:
        raise LayerShapeError("tags", f"has {len(tags)} entries for {polys.size} polygons")
    res = np.zeros(geometry.shape, dtype=np.float64)
    work = np.zeros(geometry.shape, dtype=np.float64)
    if polys.size == 0:
        return res, work
    share = {"residential": 1.0, "workplace": 0.0, "mixed": p.mixed_residential_share, "none": 0.0}
    use = [building_use(t) for t in tags]
    floors = np.array([_levels(t, p) for t in tags], dtype=np.float64)
    res_share = np.array([share[u] for u in use])
    work_share = np.array([0.0 if u == "none" else 1.0 - share[u] for u in use])
    footprint = shapely.area(polys)
    # people per m2 of footprint
    res_per_m2 = floors * res_share / p.floor_area_per_resident_m2
    work_per_m2 = floors * work_share / p.floor_area_per_worker_m2
    ok = footprint > 0
    ov = polygon_cell_overlaps(geometry, polys[ok])
    kk = np.flatnonzero(ok)[ov.poly_index]
    flat = ov.flat(geometry)
    np.add.at(res.reshape(-1), flat, ov.area_m2 * res_per_m2[kk])
    np.add.at(work.reshape(-1), flat, ov.area_m2 * work_per_m2[kk])
    return res / geometry.cell_area_m2, work / geometry.cell_area_m2


@dataclass(frozen=True)
class DayProfile:
    """Hourly multipliers (index = hour 0..23 local time) of resident and workplace populations.

    ``D(h) = resident * resident_share[h] + workplace * workplace_share[h]``, linearly interpolated
    between whole hours (cyclic).
    """

    resident_share: tuple[float, ...]
    workplace_share: tuple[float, ...]

    def __post_init__(self) -> None:
        for name in ("resident_share", "workplace_share"):
            v = np.asarray(getattr(self, name), dtype=np.float64)
            if v.shape != (24,) or not (np.all(np.isfinite(v)) and np.all(v >= 0)):
                raise MapInputError(name, "must be 24 finite values >= 0")


#: Illustrative weekday profile (not calibrated to a city): residents are home at night (0.95),
#: ~40% at home 9-16 h; workplaces ~3% occupied at night, ~95% in office hours with a lunch dip.
#: Shapes follow typical time-use surveys (Eurostat HETUS): replace with local data when available.
DEFAULT_DAY_PROFILE = DayProfile(
    resident_share=(
        0.95,
        0.95,
        0.95,
        0.95,
        0.95,
        0.95,
        0.9,
        0.8,
        0.55,
        0.4,
        0.4,
        0.4,
        0.42,
        0.4,
        0.4,
        0.4,
        0.45,
        0.55,
        0.7,
        0.8,
        0.85,
        0.88,
        0.92,
        0.95,
    ),
    workplace_share=(
        0.03,
        0.03,
        0.03,
        0.03,
        0.03,
        0.03,
        0.08,
        0.2,
        0.6,
        0.9,
        0.95,
        0.95,
        0.8,
        0.9,
        0.95,
        0.95,
        0.85,
        0.6,
        0.3,
        0.15,
        0.08,
        0.05,
        0.04,
        0.03,
    ),
)


def population_at_hour(
    resident_density: ArrayLike,
    workplace_density: ArrayLike,
    hour: float,
    profile: DayProfile = DEFAULT_DAY_PROFILE,
) -> FloatArray:
    """Population density [people/m2] at local hour ``hour`` in [0, 24) (time-varying D, §3.2.2).

    Examples
    --------
    >>> population_at_hour([[1.0]], [[0.0]], 3.0).tolist()
    [[0.95]]
    >>> population_at_hour([[0.0]], [[1.0]], 10.5).tolist()
    [[0.95]]
    """
    if not (math.isfinite(hour) and 0.0 <= hour < 24.0):
        raise MapInputError("hour", f"must be in [0, 24), got {hour!r}")
    res = np.asarray(resident_density, dtype=np.float64)
    work = np.asarray(workplace_density, dtype=np.float64)
    if res.shape != work.shape:
        raise LayerShapeError("workplace_density", f"shape {work.shape} != resident shape {res.shape}")
    h0 = math.floor(hour)
    t = hour - h0
    h1 = (h0 + 1) % 24
    rs = (1 - t) * profile.resident_share[h0] + t * profile.resident_share[h1]
    ws = (1 - t) * profile.workplace_share[h0] + t * profile.workplace_share[h1]
    return np.asarray(res * rs + work * ws, dtype=np.float64)
