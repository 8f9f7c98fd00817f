"""Robot maps for the cloud: ROS map_server yaml + image, resolved by ``map_id`` under a maps directory.

The cloud may not import ``sim`` (import-linter), so this is its own small reader of the same format
(``sim.robot.maps`` is the simulator's; the tests check both agree cell for cell on the shipped maps).

Grid convention (as ``sim.robot.maps`` and :mod:`app.navigation.crowd.occupancy`): arrays indexed
``[row, col]`` with **row 0 at the bottom** (smallest y), i.e. the image flipped upside down; the yaml
``origin`` ``[x_m, y_m, yaw_rad]`` is the map-frame pose of the bottom-left corner of the bottom-left
pixel. Trinary classes: occupancy ``p = (255 - v) / 255`` (``v / 255`` with ``negate: 1``) for grey value
``v``; occupied if ``p > occupied_thresh``, free if ``p < free_thresh``, unknown otherwise.

``map_id`` resolution (:func:`resolve_map_yaml`): ``<dir>/<id>.yaml``, else ``<dir>/<id>/`` holding one
yaml (or several: the one named like the folder's image, sorted first otherwise), else
``<dir>/*/<id>.yaml``. Ids are ``[A-Za-z0-9_.-]`` chunks joined by ``/``; no ``..``.
"""

from __future__ import annotations

import io
import math
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from PIL import Image

__all__ = [
    "MapError",
    "MapOrigin",
    "RobotMap",
    "grid_from_pixels",
    "load_map",
    "load_map_yaml",
    "map_png",
    "parse_map_yaml",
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

    def to_cells(self, x_m: float, y_m: float) -> tuple[float, float]:
        """Map-frame point to fractional ``(col, row)`` (row 0 at the bottom)."""
        c, s = math.cos(self.origin.theta_rad), math.sin(self.origin.theta_rad)
        dx, dy = x_m - self.origin.x_m, y_m - self.origin.y_m
        return (c * dx + s * dy) / self.resolution_m, (-s * dx + c * dy) / self.resolution_m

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
        c, s = math.cos(self.origin.theta_rad), math.sin(self.origin.theta_rad)
        w, h = cols * self.resolution_m, rows * self.resolution_m
        corners = [(self.origin.x_m + c * u - s * v, self.origin.y_m + s * u + c * v)
                   for u, v in ((0.0, 0.0), (w, 0.0), (w, h), (0.0, h))]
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


def _scalar(text: str) -> Any:
    t = text.strip()
    if len(t) >= 2 and t[0] == t[-1] and t[0] in "'\"":
        return t[1:-1]
    if t.startswith("[") and t.endswith("]"):
        return [_scalar(p) for p in t[1:-1].split(",") if p.strip()]
    try:
        return float(t)
    except ValueError:
        return t


def parse_map_yaml(text: str) -> dict[str, Any]:
    """The flat ``key: value`` fields of a map_server yaml, checked.

    Examples
    --------
    >>> f = parse_map_yaml("image: a.pgm\\nresolution: 0.05\\norigin: [-1.0, -2, 0.0]  # c\\nnegate: 0\\n")
    >>> f["image"], f["resolution"], f["origin"], f["negate"], f["occupied_thresh"]
    ('a.pgm', 0.05, [-1.0, -2.0, 0.0], False, 0.65)
    >>> parse_map_yaml("image: a.pgm\\nresolution: -1\\norigin: [0, 0, 0]")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    app.navigator.robots.maps.MapError: map yaml: resolution must be a positive number...
    """
    fields: dict[str, Any] = {}
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].rstrip()
        if not line.strip():
            continue
        if ":" not in line:
            raise MapError(f"map yaml: cannot parse line {raw!r}")
        k, v = line.split(":", 1)
        fields[k.strip()] = _scalar(v)
    for k in ("image", "resolution", "origin"):
        if k not in fields:
            raise MapError(f"map yaml lacks '{k}'")
    res = fields["resolution"]
    if not isinstance(res, float) or not (res > 0 and math.isfinite(res)):
        raise MapError(f"map yaml: resolution must be a positive number, got {res!r}")
    o = fields["origin"]
    ok = isinstance(o, list) and len(o) == 3 and all(isinstance(v, float) and math.isfinite(v) for v in o)
    if not ok:
        raise MapError(f"map yaml: origin must be [x, y, yaw], got {o!r}")
    fields["negate"] = bool(fields.get("negate", 0.0) not in (0.0, "false", "False", "no"))
    fields["occupied_thresh"] = float(fields.get("occupied_thresh", 0.65))
    fields["free_thresh"] = float(fields.get("free_thresh", 0.196))
    return fields


def grid_from_pixels(map_id: str, grey: NDArray[Any], fields: dict[str, Any]) -> RobotMap:
    """Classify a grey image (row 0 = top, as stored) into a :class:`RobotMap` (row 0 = bottom).

    Examples
    --------
    >>> g = np.array([[0, 254], [205, 254]], np.uint8)  # top row: occupied, free
    >>> m = grid_from_pixels("t", g, {"resolution": 1.0, "origin": [0.0, 0.0, 0.0], "negate": False,
    ...                               "occupied_thresh": 0.65, "free_thresh": 0.196})
    >>> m.occupied.tolist(), m.free.tolist()
    ([[False, False], [True, False]], [[False, True], [False, True]])
    """
    v = np.asarray(grey, dtype=np.float64)
    p = v / 255.0 if fields["negate"] else (255.0 - v) / 255.0
    p = p[::-1]
    occ = np.ascontiguousarray(p > fields["occupied_thresh"])
    free = np.ascontiguousarray(p < fields["free_thresh"])
    o = fields["origin"]
    return RobotMap(map_id, occ, free, float(fields["resolution"]), MapOrigin(float(o[0]), float(o[1]),
                                                                                float(o[2])))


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
    """Read a map_server yaml and its image (pgm/png; colour averaged to grey)."""
    p = Path(path)
    fields = parse_map_yaml(p.read_text())
    img_path = (p.parent / str(fields["image"])).resolve()
    try:
        with Image.open(img_path) as im:
            arr = np.asarray(im.convert("RGB") if im.mode not in ("L", "I", "I;16") else im)
    except OSError as exc:
        raise MapError(f"map image {img_path}: {exc}") from exc
    grey = arr.mean(axis=2) if arr.ndim == 3 else arr
    if arr.dtype == np.uint16 or (arr.ndim == 2 and arr.max(initial=0) > 255):
        grey = grey * (255.0 / 65535.0)
    return grid_from_pixels(map_id or p.stem, grey, fields)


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
