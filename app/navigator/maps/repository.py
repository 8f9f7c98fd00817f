"""Durable, versioned storage of risk maps on disk (one folder per map version).

Layout of ``root/<version_id>/``::

    raster.tif     GeoTIFF (local transverse-Mercator CRS): ``total`` then the four event bands
    layers.tif     GeoTIFF of the layer bands (population, obstacles, sheltering, no-fly, coverage)
    diff.tif       the differential map (4.10) against the previous version, when there is one
    preview.png    preview of ``total`` with a log colour bar and the ELOS marked
    stats.json     statistics (min/max/mean per event, share above the ELOS, forbidden share)
    bands.npz      every band as float64 (exact, for :meth:`RiskMapRepository.load`)
    meta.json      inputs, aircraft, altitude, statistics, previous version, created time, geometry

A version is written into a temporary folder under ``root`` and renamed into place in one
``os.rename``: a reader sees a complete version or none, whatever kills the writer. Versions are
content-addressed (the key is a hash of the inputs), so a second writer of the same version finds it
present and discards its copy.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from app.riskmap import ELOS_PER_H, EVENTS, MapGeometry

__all__ = ["LAYER_BANDS", "RISK_BANDS", "RiskMapRepository", "StoredRiskMap", "write_version_files"]

RISK_BANDS: tuple[str, ...] = ("total", *EVENTS)
"""Bands of ``raster.tif``, in order: the merged map (3.16) and the four event maps (3.2)."""

LAYER_BANDS: tuple[str, ...] = (
    "population_density_ppl_per_m2",
    "obstacle_height_m",
    "sheltering",
    "no_fly",
    "coverage",
)
"""Bands of ``layers.tif`` (the names of :meth:`app.riskmap.Layers.arrays`)."""

_VERSION_RE = re.compile(r"[0-9A-Za-z_-]{1,64}")
_TMP_PREFIX = ".tmp-"


@dataclass(frozen=True)
class StoredRiskMap:
    """One stored risk-map version.

    Attributes
    ----------
    version_id : str
        Deterministic key (1-64 characters of ``[0-9A-Za-z_-]``).
    geometry : MapGeometry
        Grid and WGS84 anchor.
    total_per_h : ndarray (rows, cols)
        Merged risk map R of (3.16) in casualties per flight hour, ``-1`` where forbidden.
    bands : dict of ndarray
        Per-event maps (``ballistic``, ``glide``, ``parachute``, ``flyaway``) and the layers (names
        of :data:`LAYER_BANDS`); ``differential`` (4.10) when the version has a previous one.
    meta : dict
        JSON-able: ``inputs``, ``aircraft``, ``altitude``, ``stats``, ``previous_version``,
        ``created_unix_s`` and whatever else the writer records.
    """

    version_id: str
    geometry: MapGeometry
    total_per_h: np.ndarray
    bands: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)


def _check_version_id(version_id: str) -> None:
    if not isinstance(version_id, str) or not _VERSION_RE.fullmatch(version_id):
        raise ValueError(f"version_id must be 1-64 characters of [0-9A-Za-z_-], got {version_id!r}")


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


class RiskMapRepository:
    """Risk-map versions under ``root`` (``settings.data_dir / "riskmaps"``).

    Examples
    --------
    >>> import tempfile
    >>> g = MapGeometry(rows=2, cols=2, cell_size_m=10.0, anchor_lat_deg=45.0, anchor_lon_deg=9.0)
    >>> repo = RiskMapRepository(Path(tempfile.mkdtemp()))
    >>> repo.save(StoredRiskMap("v1", g, np.zeros((2, 2)), {}, {"inputs": {}}))
    >>> repo.exists("v1"), repo.list_versions(), float(repo.load("v1").total_per_h.sum())
    (True, ['v1'], 0.0)
    >>> repo.exists("nothing")   # degenerate: an absent version
    False
    """

    def __init__(self, root: Path) -> None:
        self.root = Path(root)

    # ------------------------------------------------------------------ queries
    def path(self, version_id: str) -> Path:
        """Folder of a version (it may not exist yet)."""
        _check_version_id(version_id)
        return self.root / version_id

    def exists(self, version_id: str) -> bool:
        """True if the version is completely stored."""
        try:
            p = self.path(version_id)
        except ValueError:
            return False
        return (p / "meta.json").is_file() and (p / "bands.npz").is_file()

    def list_versions(self) -> list[str]:
        """Stored version ids, oldest first (by ``created_unix_s``, then id)."""
        if not self.root.is_dir():
            return []
        out: list[tuple[float, str]] = []
        for p in self.root.iterdir():
            if p.name.startswith(".") or not p.is_dir() or not self.exists(p.name):
                continue
            try:
                created = float(json.loads((p / "meta.json").read_text()).get("created_unix_s", 0.0))
            except (OSError, ValueError):
                created = 0.0
            out.append((created, p.name))
        return [v for _, v in sorted(out)]

    def load(self, version_id: str) -> StoredRiskMap:
        """The stored version; raises ``KeyError(version_id)`` if absent."""
        if not self.exists(version_id):
            raise KeyError(version_id)
        p = self.path(version_id)
        meta = json.loads((p / "meta.json").read_text(encoding="utf-8"))
        geometry = MapGeometry(**meta["geometry"])
        with np.load(p / "bands.npz", allow_pickle=False) as z:
            arrays = {k: np.asarray(z[k]) for k in z.files}
        total = arrays.pop("total")
        return StoredRiskMap(version_id, geometry, total, arrays, meta)

    # ------------------------------------------------------------------ writing
    def save(self, stored: StoredRiskMap, files_from: Path | None = None) -> None:
        """Store a version atomically (temporary folder, then one rename).

        ``files_from``: a folder whose regular files (e.g. a bundle already written by
        :func:`app.navigator.maps.formats.write_map_bundle`) are copied in as they are; the canonical files
        of the
        layout above are written for whatever is missing. Saving a version that already exists is a
        no-op (versions are content-addressed).
        """
        _check_version_id(stored.version_id)
        g = stored.geometry
        total = np.asarray(stored.total_per_h, dtype=np.float64)
        if total.shape != g.shape:
            raise ValueError(f"total_per_h has shape {total.shape}, the geometry {g.shape}")
        bands = {k: np.asarray(v, dtype=np.float64) for k, v in stored.bands.items()}
        for k, v in bands.items():
            if v.shape != g.shape:
                raise ValueError(f"band {k!r} has shape {v.shape}, the geometry {g.shape}")
        if "total" in bands:
            raise ValueError("'total' is total_per_h, not a band")
        if self.exists(stored.version_id):
            return
        self.root.mkdir(parents=True, exist_ok=True)
        tmp = self.root / f"{_TMP_PREFIX}{stored.version_id}-{uuid.uuid4().hex[:8]}"
        tmp.mkdir()
        try:
            if files_from is not None:
                for f in Path(files_from).iterdir():
                    if f.is_file():
                        shutil.copy2(f, tmp / f.name)
            write_version_files(tmp, stored)
            _fsync_dir(tmp)
            try:
                os.rename(tmp, self.root / stored.version_id)
            except OSError:
                if not self.exists(stored.version_id):
                    raise
                # another writer stored the same content-addressed version first
            _fsync_dir(self.root)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)


def write_version_files(directory: Path, stored: StoredRiskMap) -> dict[str, Any]:
    """Write the files of the layout above into ``directory`` (files already there are kept, except
    ``bands.npz`` and ``meta.json``, written last); returns the meta written.

    The repository writes through this into its temporary folder; the CLI writes a version straight
    into an output folder with it.
    """
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    g = stored.geometry
    total = np.asarray(stored.total_per_h, dtype=np.float64)
    bands = {k: np.asarray(v, dtype=np.float64) for k, v in stored.bands.items()}
    meta = dict(stored.meta)
    meta.setdefault("created_unix_s", time.time())
    meta["version_id"] = stored.version_id
    meta["geometry"] = g.to_dict()
    meta["bands"] = sorted(bands)
    _write_files(d, stored.version_id, g, total, bands, meta)
    arrays: dict[str, Any] = {"total": total, **bands}
    np.savez(d / "bands.npz", **arrays)
    # meta.json last: its presence marks a complete folder (exists() checks it)
    (d / "meta.json").write_text(json.dumps(meta, indent=2, sort_keys=True, default=str))
    return meta


def _write_files(
    d: Path,
    version_id: str,
    g: MapGeometry,
    total: np.ndarray,
    bands: dict[str, np.ndarray],
    meta: dict[str, Any],
) -> None:
    from app.navigator.maps.formats.outputs import (
        compute_statistics,
        write_geotiff,
        write_png_preview,
        write_statistics_json,
    )

    elos = float(meta.get("elos_per_h", ELOS_PER_H))
    risk = {"total": total, **{e: bands[e] for e in EVENTS if e in bands}}
    layers = {k: bands[k] for k in LAYER_BANDS if k in bands}
    units = "casualties per flight hour; -1 forbidden"
    tags = {"version_id": version_id, "elos_per_h": elos, "units": units}
    if not (d / "raster.tif").exists():
        write_geotiff(d / "raster.tif", g, risk, tags=tags)
    if layers and not (d / "layers.tif").exists():
        write_geotiff(d / "layers.tif", g, layers, tags={"version_id": version_id})
    if "differential" in bands and not (d / "diff.tif").exists():
        write_geotiff(
            d / "diff.tif",
            g,
            {"differential": bands["differential"]},
            dtype="uint8",
            tags={"version_id": version_id, "previous_version": str(meta.get("previous_version"))},
        )
    if not (d / "preview.png").exists():
        write_png_preview(d / "preview.png", total, elos=elos)
    if not (d / "stats.json").exists():
        stats = meta.get("stats") or compute_statistics(
            g,
            risk,
            layers=layers or None,
            elos_per_h=elos,
            version_id=version_id,
            layer_coverage=meta.get("layer_coverage"),
        )
        meta["stats"] = stats
        write_statistics_json(d / "stats.json", stats)
    elif "stats" not in meta:
        meta["stats"] = json.loads((d / "stats.json").read_text(encoding="utf-8"))
