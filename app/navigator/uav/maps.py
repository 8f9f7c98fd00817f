"""Where the plan service finds risk maps: the Map Manager's repository under ``data_dir / "riskmaps"``.

The plan service codes against :class:`MapRepository` (``load(version_id) -> StoredRiskMap``, ``exists``):
:class:`app.navigator.maps.repository.RiskMapRepository` is the one implementation, and
:class:`~app.navigator.maps.repository.StoredRiskMap` the one type of a stored map version.
:func:`read_local_map` reads a ``.npy`` grid and its geometry JSON into that type (the CLI's local files).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from app.navigator.maps.repository import RiskMapRepository, StoredRiskMap
from app.riskmap.geometry import MapGeometry

__all__ = [
    "MapRepository",
    "StoredRiskMap",
    "elos_of",
    "open_map_repository",
    "read_local_map",
]


class MapRepository(Protocol):
    """What the plan service needs of a risk-map repository."""

    def load(self, version_id: str) -> StoredRiskMap:
        """The stored map; KeyError if absent."""
        ...

    def exists(self, version_id: str) -> bool:
        """True if ``version_id`` is stored."""
        ...


def read_local_map(npy_path: Path, geometry_json: Path, *, version_id: str | None = None) -> StoredRiskMap:
    """Read a ``.npy`` risk grid (casualties per hour, -1 forbidden) and its geometry JSON.

    The JSON holds :meth:`MapGeometry.to_dict` fields, optionally under ``"geometry"`` beside a ``"meta"``
    object; a ``meta.json`` next to the grid is read too. Raises ``ValueError`` naming the problem.
    """
    arr = np.load(npy_path, allow_pickle=False)
    doc = json.loads(Path(geometry_json).read_text())
    geo_d = doc.get("geometry", doc)
    try:
        geometry = MapGeometry(**{k: geo_d[k] for k in ("rows", "cols", "cell_size_m", "anchor_lat_deg",
                                                       "anchor_lon_deg")})
    except KeyError as e:
        raise ValueError(f"{geometry_json}: geometry lacks field {e.args[0]!r}") from None
    if arr.ndim != 2 or arr.shape != geometry.shape:
        raise ValueError(f"{npy_path}: grid shape {arr.shape} != geometry shape {geometry.shape}")
    meta: dict[str, Any] = dict(doc.get("meta", {}))
    meta_path = Path(npy_path).with_name("meta.json")
    if meta_path.is_file() and meta_path != Path(geometry_json):
        meta.update(json.loads(meta_path.read_text()))
    vid = version_id or str(meta.get("version_id") or Path(npy_path).stem)
    return StoredRiskMap(vid, geometry, np.asarray(arr, dtype=np.float64), {}, meta)


def elos_of(stored: Any, default: float = 1e-6) -> float:
    """The map's ELOS (casualties per flight hour) from its metadata, else ``default``."""
    meta = getattr(stored, "meta", None) or {}
    for key in ("elos_per_h", "elos"):
        v = meta.get(key)
        if isinstance(v, int | float) and v > 0:
            return float(v)
    return default


def open_map_repository(data_dir: Path) -> MapRepository:
    """The risk-map repository under ``data_dir / "riskmaps"``."""
    return RiskMapRepository(Path(data_dir) / "riskmaps")
