"""Robot maps for the cloud: ROS map_server yaml + image, resolved by ``map_id`` under a maps directory.

The format is read by :mod:`app.navigation.rosmap`, the pure reader the cloud and the simulator share
(the cloud may not import ``sim``, and ``sim`` imports no manager: both import the core); this module
only finds and reads the files, and keeps the map's id.

Grid convention (as ``sim.robot.maps`` and :mod:`app.navigation.crowd.occupancy`): arrays indexed
``[row, col]`` with **row 0 at the bottom** (smallest y), i.e. the image flipped upside down; the yaml
``origin`` ``[x_m, y_m, yaw_rad]`` is the map-frame pose of the bottom-left corner of the bottom-left
pixel. :attr:`RobotMap.frame` is the map's :class:`~app.navigation.frame.GridFrame`.

``map_id`` resolution (:func:`resolve_map_yaml`): ``<dir>/<id>.yaml``, else ``<dir>/<id>/`` holding one
yaml (or several: the one named like the folder's image, sorted first otherwise), else
``<dir>/*/<id>.yaml``. Ids are ``[A-Za-z0-9_.-]`` chunks joined by ``/``; no ``..``.
"""

from __future__ import annotations

import io
import math
import re
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from PIL import Image

from app.navigation.frame import GridFrame
from app.navigation.rosmap import MapFormatError, read_map_server

__all__ = [
    "MapError",
    "MapOrigin",
    "RobotMap",
    "load_map",
    "load_map_yaml",
    "map_png",
    "resolve_map_yaml",
]

BoolArray = NDArray[np.bool_]
_ID_RE = re.compile(r"^[A-Za-z0-9_.-]+(/[A-Za-z0-9_.-]+)?$")


class MapError(ValueError):
    """A map id is malformed or unknown, or its files do not follow the map_server format."""


@dataclass(frozen=True)
class MapOrigin:
    """Map-frame pose of the bottom-left pixel corner."""

    x_m: float
    y_m: float
    theta_rad: float


@dataclass(frozen=True, eq=False)
class RobotMap:
    """An occupancy grid shaped like ``sim.robot.maps.OccupancyGrid`` (what the planner needs)."""

    map_id: str
    occupied: BoolArray
    free: BoolArray
    resolution_m: float
    origin: MapOrigin

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return (int(self.occupied.shape[0]), int(self.occupied.shape[1]))

    @cached_property
    def frame(self) -> GridFrame:
        """The map's frame: row 0 at the bottom, the origin pose at the bottom-left pixel's outer corner."""
        rows, cols = self.shape
        o = self.origin
        return GridFrame(rows, cols, float(self.resolution_m), "south", o.x_m, o.y_m, o.theta_rad)

    @cached_property
    def _grid_cells(self) -> Any:
        return self.frame.grid_cells_fn()

    def to_cells(self, x_m: float, y_m: float) -> tuple[float, float]:
        """Map-frame point to fractional ``(col, row)`` from the bottom-left corner (row 0 at the bottom)."""
        out: tuple[float, float] = self._grid_cells(x_m, y_m)
        return out

    def classify(self, x_m: float, y_m: float) -> str:
        """``"free"``, ``"occupied"``, ``"unknown"`` or ``"outside"`` for a map-frame point.

        Examples
        --------
        >>> occ = np.zeros((2, 3), bool); occ[1, 2] = True
        >>> m = RobotMap("t", occ, ~occ, 0.5, MapOrigin(-1.0, 0.0, 0.0))
        >>> [m.classify(*p) for p in [(-0.9, 0.1), (0.4, 0.9), (0.6, 0.1), (-1.1, 0.1)]]
        ['free', 'occupied', 'outside', 'outside']
        """
        if not (math.isfinite(x_m) and math.isfinite(y_m)):
            return "outside"
        gx, gy = self.to_cells(x_m, y_m)
        rows, cols = self.shape
        if not (0.0 <= gx < cols and 0.0 <= gy < rows):
            return "outside"
        i, j = int(gy), int(gx)
        if self.occupied[i, j]:
            return "occupied"
        return "free" if self.free[i, j] else "unknown"

    def public(self) -> dict[str, Any]:
        """Metadata for the dashboard (extent and corners in the map frame)."""
        rows, cols = self.shape
        w, h = self.frame.width_m, self.frame.height_m
        xs, ys = self.frame.grid_m_to_local([0.0, w, w, 0.0], [0.0, 0.0, h, h])
        corners = [(float(x), float(y)) for x, y in zip(xs, ys, strict=True)]
        return {
            "map_id": self.map_id,
            "resolution_m": self.resolution_m,
            "origin": {"x_m": self.origin.x_m, "y_m": self.origin.y_m, "theta_rad": self.origin.theta_rad},
            "width_px": cols,
            "height_px": rows,
            "width_m": w,
            "height_m": h,
            "corners_xy_m": corners,
            "free_fraction": float(self.free.mean()) if self.free.size else 0.0,
        }


def resolve_map_yaml(maps_dir: Path, map_id: str) -> Path:
    """The yaml of ``map_id`` under ``maps_dir`` (module docstring); :class:`MapError` if none."""
    if not _ID_RE.match(map_id) or ".." in map_id.split("/"):
        raise MapError(f"map id {map_id!r} must be [A-Za-z0-9_.-] chunks (optionally 'folder/name')")
    root = Path(maps_dir)
    direct = root / f"{map_id}.yaml"
    if direct.is_file():
        return direct
    folder = root / map_id
    if folder.is_dir():
        yamls = sorted(folder.glob("*.yaml"))
        if yamls:
            return yamls[0]
    hits = sorted(root.glob(f"*/{map_id}.yaml")) if "/" not in map_id else []
    if hits:
        return hits[0]
    raise MapError(f"no map '{map_id}' under {root}")


def load_map_yaml(path: Path, map_id: str | None = None) -> RobotMap:
    """Read a map_server yaml and the image it names (:func:`app.navigation.rosmap.read_map_server`);
    :class:`MapError` if they do not follow the format."""
    p = Path(path)
    try:
        m = read_map_server(p.read_text(), lambda name: (p.parent / name).read_bytes())
    except MapFormatError as exc:
        raise MapError(str(exc)) from exc
    o = m.meta
    return RobotMap(map_id or p.stem, m.occupied, m.free, o.resolution_m,
                    MapOrigin(o.origin_x_m, o.origin_y_m, o.origin_yaw_rad))


@lru_cache(maxsize=16)
def _cached(maps_dir: str, map_id: str, mtime_ns: int) -> RobotMap:
    return load_map_yaml(resolve_map_yaml(Path(maps_dir), map_id), map_id)


def load_map(maps_dir: Path, map_id: str) -> RobotMap:
    """:func:`resolve_map_yaml` + :func:`load_map_yaml`, cached per (dir, id, yaml mtime)."""
    path = resolve_map_yaml(maps_dir, map_id)
    return _cached(str(Path(maps_dir).resolve()), map_id, path.stat().st_mtime_ns)


def map_png(m: RobotMap) -> bytes:
    """PNG of the map as the dashboard draws it: free white, occupied black, unknown grey; image row 0 is
    the top (largest y, as map_server stores it)."""
    img = np.full(m.occupied.shape, 205, dtype=np.uint8)
    img[m.free] = 254
    img[m.occupied] = 0
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(img[::-1])).save(buf, format="PNG", optimize=False)
    return buf.getvalue()
