"""Coverage C in [0, 10] (thesis §3.2.6): a log-distance model of antenna sites and its update from
measured reports.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.riskmap.exceptions import LayerShapeError, MapInputError
from app.riskmap.geometry import MapGeometry

__all__ = ["AntennaSite", "CoverageModel", "coverage_from_antennas", "update_coverage"]


FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class AntennaSite:
    """A mobile-network antenna site (WGS84 position, height above ground, EIRP per resource element)."""

    lat_deg: float
    lon_deg: float
    height_m: float = 30.0
    eirp_dbm: float = 30.0


@dataclass(frozen=True)
class CoverageModel:
    """Log-distance path-loss model mapped to a 0..10 coverage level.

    ``PL(d) = 20 log10(4 pi f d0 / c) + 10 n log10(d / d0)`` (d0 = 1 m, free space to d0, exponent
    ``n`` beyond), ``RSRP = EIRP - PL`` with d the 3-D distance from the antenna to the aircraft.
    ``C = 10 (RSRP - rsrp_min) / (rsrp_max - rsrp_min)`` clipped to [0, 10] (-120 dBm: no service,
    -80 dBm: excellent, the usual LTE RSRP quality bands); the best server wins. n = 2.7 suits the
    mostly line-of-sight air-to-ground link at low altitude (ground users see 3-4).
    """

    frequency_hz: float = 1.8e9
    path_loss_exponent: float = 2.7
    rsrp_min_dbm: float = -120.0
    rsrp_max_dbm: float = -80.0

    def __post_init__(self) -> None:
        if not (self.frequency_hz > 0 and self.path_loss_exponent > 0):
            raise MapInputError("frequency_hz", "frequency and exponent must be > 0")
        if not self.rsrp_max_dbm > self.rsrp_min_dbm:
            raise MapInputError("rsrp_max_dbm", "must be > rsrp_min_dbm")

    def rsrp_dbm(self, distance_m: ArrayLike, eirp_dbm: float) -> FloatArray:
        """Received power [dBm] at 3-D distance ``distance_m`` (clamped to >= 1 m)."""
        d = np.maximum(np.asarray(distance_m, dtype=np.float64), 1.0)
        pl0 = 20.0 * math.log10(4.0 * math.pi * self.frequency_hz / 299_792_458.0)
        return np.asarray(eirp_dbm - (pl0 + 10.0 * self.path_loss_exponent * np.log10(d)), np.float64)

    def level(self, rsrp_dbm: ArrayLike) -> FloatArray:
        """Coverage level in [0, 10] for an RSRP [dBm]."""
        r = np.asarray(rsrp_dbm, dtype=np.float64)
        lv = 10.0 * (r - self.rsrp_min_dbm) / (self.rsrp_max_dbm - self.rsrp_min_dbm)
        return np.asarray(np.clip(lv, 0.0, 10.0), dtype=np.float64)


def coverage_from_antennas(
    geometry: MapGeometry,
    sites: Sequence[AntennaSite],
    altitude_agl_m: float,
    model: CoverageModel | None = None,
) -> FloatArray:
    """Coverage layer ``C`` in [0, 10] at a flight altitude from antenna sites (§3.2.6).

    Examples
    --------
    >>> g = MapGeometry(rows=1, cols=1, cell_size_m=10.0, anchor_lat_deg=0.0, anchor_lon_deg=0.0)
    >>> coverage_from_antennas(g, [], 50.0).tolist()   # degenerate: no antenna, no signal
    [[0.0]]
    """
    m = model or CoverageModel()
    best = np.full(geometry.shape, -np.inf)
    if sites:
        east, north = geometry.cell_centres_enu()
        se, sn = geometry.wgs84_to_enu([s.lat_deg for s in sites], [s.lon_deg for s in sites])
        for k, s in enumerate(sites):
            d = np.sqrt((east - se[k]) ** 2 + (north - sn[k]) ** 2 + (altitude_agl_m - s.height_m) ** 2)
            best = np.maximum(best, m.rsrp_dbm(d, s.eirp_dbm))
    return m.level(best)


def update_coverage(
    coverage: ArrayLike, rows: ArrayLike, cols: ArrayLike, reported: ArrayLike, *, weight: float = 1.0
) -> FloatArray:
    """Blend coverage levels reported by vehicles into the layer (§3.2.6: updated by UAS data).

    ``C[r, c] = (1 - weight) C[r, c] + weight * mean(reports in that cell)``; returns a new array.

    Examples
    --------
    >>> update_coverage([[5.0, 5.0]], [0, 0], [1, 1], [1.0, 3.0]).tolist()
    [[5.0, 2.0]]
    """
    C = np.array(coverage, dtype=np.float64)
    r = np.asarray(rows, dtype=np.int64).reshape(-1)
    c = np.asarray(cols, dtype=np.int64).reshape(-1)
    v = np.asarray(reported, dtype=np.float64).reshape(-1)
    if not (r.size == c.size == v.size):
        raise LayerShapeError("reported", "rows, cols and reported must have the same length")
    if not 0.0 <= weight <= 1.0:
        raise MapInputError("weight", "must be in [0, 1]")
    if r.size == 0:
        return C
    if np.any((r < 0) | (r >= C.shape[0]) | (c < 0) | (c >= C.shape[1])):
        raise LayerShapeError("rows", "report outside the map")
    if not np.all((v >= 0) & (v <= 10)):
        raise LayerShapeError("reported", "coverage levels must lie in [0, 10]")
    flat = r * C.shape[1] + c
    s = np.bincount(flat, weights=v, minlength=C.size)
    n = np.bincount(flat, minlength=C.size)
    hit = n > 0
    Cf = C.reshape(-1)
    Cf[hit] = (1 - weight) * Cf[hit] + weight * s[hit] / n[hit]
    return C
