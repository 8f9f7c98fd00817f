"""Where the plan service finds risk maps: ``settings.data_dir / "riskmaps"``.

The risk-map job service owns that folder (``app.navigator.maps.repository.RiskMapRepository``). This module
codes against its interface only (``load(version_id) -> StoredRiskMap``, ``exists``, ``save``); while that
package is absent it falls back to :class:`LocalMapRepository`, a minimal repository with the same
interface (``<root>/<version_id>/total.npy`` + ``geometry.json`` + ``meta.json``), which is also what the
CLI reads from local files.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from app.riskmap.geometry import MapGeometry

__all__ = [
    "LocalMapRepository",
    "MapRepository",
    "StoredRiskMap",
    "elos_of",
    "open_map_repository",
    "read_local_map",
]

_VERSION_RE = re.compile(r"[0-9A-Za-z_.-]{1,80}")


@dataclass(frozen=True)
class StoredRiskMap:
    """One risk-map version (same fields as ``app.navigator.maps.repository.StoredRiskMap``)."""

    version_id: str
    geometry: MapGeometry
    total_per_h: NDArray[np.float64]  # -1 = forbidden
    bands: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)


class MapRepository(Protocol):
    """What the plan service needs of a risk-map repository."""

    def load(self, version_id: str) -> Any:
        """The stored map (fields of :class:`StoredRiskMap`); KeyError if absent."""
        ...

    def exists(self, version_id: str) -> bool:
        """True if ``version_id`` is stored."""
        ...


class LocalMapRepository:
    """Fallback repository: ``<root>/<version_id>/{total.npy, geometry.json, meta.json}``."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)

    def _dir(self, version_id: str) -> Path:
        if not _VERSION_RE.fullmatch(version_id) or version_id in (".", ".."):
            raise KeyError(version_id)
        return self.root / version_id

    def exists(self, version_id: str) -> bool:
        try:
            return (self._dir(version_id) / "total.npy").is_file()
        except KeyError:
            return False

    def save(self, stored: Any, files_from: Path | None = None) -> None:
        d = self._dir(stored.version_id)
        d.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{stored.version_id}-", dir=d.parent))
        np.save(tmp / "total.npy", np.asarray(stored.total_per_h, dtype=np.float64))
        (tmp / "geometry.json").write_text(json.dumps(stored.geometry.to_dict()))
        (tmp / "meta.json").write_text(json.dumps(dict(stored.meta)))
        if d.exists():  # same version = same content: keep the first copy
            for p in tmp.iterdir():
                p.unlink()
            tmp.rmdir()
            return
        os.replace(tmp, d)

    def load(self, version_id: str) -> StoredRiskMap:
        d = self._dir(version_id)
        if not (d / "total.npy").is_file():
            raise KeyError(version_id)
        return read_local_map(d / "total.npy", d / "geometry.json", version_id=version_id)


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
    """The risk-map repository under ``data_dir / "riskmaps"`` (the job service's, else the fallback)."""
    root = Path(data_dir) / "riskmaps"
    try:
        from app.navigator.maps.repository import RiskMapRepository
    except ModuleNotFoundError as e:
        if e.name not in ("app.navigator.maps", "app.navigator.maps.repository"):
            raise
        return LocalMapRepository(root)
    repo: MapRepository = RiskMapRepository(root)
    return repo


def stored_map_class() -> type:
    """The ``StoredRiskMap`` class the repository of :func:`open_map_repository` saves."""
    try:
        from app.navigator.maps.repository import StoredRiskMap as Theirs
    except ModuleNotFoundError:
        return StoredRiskMap
    return Theirs
