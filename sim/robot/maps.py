"""Occupancy grids and the ROS map_server (yaml + image) format.

Grid convention (read this before indexing)
-------------------------------------------
:class:`OccupancyGrid` stores boolean arrays indexed ``[row, col]`` with **row 0 at the BOTTOM** of the
map (smallest y) and col 0 at the left (smallest x), so ``row`` grows with ``y`` and ``col`` with ``x``.
This is the *flipped* image: in a map_server image row 0 is the TOP row, and the yaml ``origin`` is the
map-frame pose ``[x_m, y_m, yaw_rad]`` of the **bottom-left corner of the bottom-left pixel**.
Cell ``(row, col)`` therefore covers, in grid-aligned coordinates,
``[col*res, (col+1)*res] x [row*res, (row+1)*res]``, rotated by the origin yaw and shifted by the origin.

Value conventions follow map_server (trinary mode): for a pixel of grey value ``v`` (mean of the colour
channels), occupancy ``p = (255 - v) / 255`` (or ``v / 255`` with ``negate: 1``); occupied if
``p > occupied_thresh``, free if ``p < free_thresh``, unknown otherwise. ``mode: scale`` and ``raw``
classify the same way here (only the boolean classes are used by the simulator); ``p`` is kept in
:attr:`OccupancyGrid.occupancy`.

:func:`parse_map_yaml` and :func:`grid_from_image` are pure; :func:`load_map` does the file I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sim.robot.base import Pose2D

__all__ = [
    "CellClass",
    "MapFormatError",
    "MapMetadata",
    "OccupancyGrid",
    "grid_from_image",
    "grid_from_rectangles",
    "load_map",
    "parse_map_yaml",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]


class MapFormatError(ValueError):
    """A map yaml or image does not follow the map_server format."""


class CellClass:
    """Integer codes returned by :meth:`OccupancyGrid.classify`."""

    FREE = 0
    OCCUPIED = 1
    UNKNOWN = 2
    OUTSIDE = 3


@dataclass(frozen=True)
class MapMetadata:
    """The fields of a map_server yaml (``origin`` is the bottom-left pixel corner's pose)."""

    image: str
    resolution_m: float
    origin: Pose2D
    negate: bool = False
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196
    mode: str = "trinary"


def _parse_scalar(text: str) -> Any:
    t = text.strip()
    if len(t) >= 2 and t[0] == t[-1] and t[0] in "'\"":
        return t[1:-1]
    if t.startswith("[") and t.endswith("]"):
        return [_parse_scalar(p) for p in t[1:-1].split(",") if p.strip()]
    low = t.lower()
    if low in ("true", "yes", "on"):
        return True
    if low in ("false", "no", "off"):
        return False
    try:
        return int(t)
    except ValueError:
        pass
    try:
        return float(t)
    except ValueError:
        return t


def parse_map_yaml(text: str) -> MapMetadata:
    """Parse the flat ``key: value`` yaml of a map_server map (comments and flow lists supported).

    Examples
    --------
    >>> m = parse_map_yaml("image: a.pgm\\nresolution: 0.05\\norigin: [-1.0, -2, 0.0]\\nnegate: 0\\n"
    ...                    "occupied_thresh: 0.65\\nfree_thresh: 0.196  # comment\\n")
    >>> m.resolution_m, m.origin.x_m, m.negate, m.free_thresh
    (0.05, -1.0, False, 0.196)
    >>> parse_map_yaml("resolution: 0.05")  # doctest: +IGNORE_EXCEPTION_DETAIL
    Traceback (most recent call last):
    ...
    sim.robot.maps.MapFormatError: map yaml lacks 'image'
    """
    fields: dict[str, Any] = {}
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].rstrip()
        if not line.strip():
            continue
        if ":" not in line:
            raise MapFormatError(f"cannot parse map yaml line {raw!r}")
        key, value = line.split(":", 1)
        fields[key.strip()] = _parse_scalar(value)
    for key in ("image", "resolution", "origin"):
        if key not in fields:
            raise MapFormatError(f"map yaml lacks {key!r}")
    origin = fields["origin"]
    if not isinstance(origin, list) or len(origin) != 3:
        raise MapFormatError(f"origin must be [x, y, yaw], got {origin!r}")
    res = float(fields["resolution"])
    if not res > 0.0:
        raise MapFormatError(f"resolution must be > 0, got {res}")
    return MapMetadata(
        image=str(fields["image"]),
        resolution_m=res,
        origin=Pose2D(float(origin[0]), float(origin[1]), float(origin[2])),
        negate=bool(int(fields.get("negate", 0))),
        occupied_thresh=float(fields.get("occupied_thresh", 0.65)),
        free_thresh=float(fields.get("free_thresh", 0.196)),
        mode=str(fields.get("mode", "trinary")),
    )


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A 2-D occupancy grid, row 0 at the bottom (see module docstring).

    Parameters
    ----------
    occupied, free : ndarray of bool, shape (rows, cols)
        Class masks; cells in neither are unknown. They must not overlap.
    resolution_m : float
        Cell size (m/cell).
    origin : Pose2D
        Map-frame pose of the bottom-left corner of cell (0, 0).
    occupancy : ndarray of float, optional
        Occupancy probability per cell in [0, 1] (1 occupied); derived from the masks if omitted.

    Examples
    --------
    >>> g = OccupancyGrid(np.array([[False, True]]), np.array([[True, False]]), 0.5, Pose2D(0, 0, 0))
    >>> g.classify(np.array([0.25, 0.75, 2.0]), np.array([0.25, 0.25, 0.25])).tolist()
    [0, 1, 3]
    """

    occupied: BoolArray
    free: BoolArray
    resolution_m: float
    origin: Pose2D = field(default_factory=lambda: Pose2D(0.0, 0.0, 0.0))
    occupancy: FloatArray | None = None

    def __post_init__(self) -> None:
        occ = np.asarray(self.occupied, dtype=bool)
        fr = np.asarray(self.free, dtype=bool)
        if occ.ndim != 2 or occ.shape != fr.shape:
            raise ValueError(f"occupied and free must be 2-D of one shape, got {occ.shape}, {fr.shape}")
        if np.any(occ & fr):
            raise ValueError("a cell cannot be both occupied and free")
        if not self.resolution_m > 0.0:
            raise ValueError(f"resolution_m must be > 0, got {self.resolution_m}")
        object.__setattr__(self, "occupied", occ)
        object.__setattr__(self, "free", fr)
        if self.occupancy is None:
            p = np.where(occ, 1.0, np.where(fr, 0.0, 0.5))
            object.__setattr__(self, "occupancy", p)

    # ---- shape ---------------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        r, c = self.occupied.shape
        return int(r), int(c)

    @cached_property
    def unknown(self) -> BoolArray:
        """Cells neither occupied nor free."""
        out: BoolArray = ~(self.occupied | self.free)
        return out

    @property
    def width_m(self) -> float:
        """Extent along the grid's x axis (columns)."""
        return self.shape[1] * self.resolution_m

    @property
    def height_m(self) -> float:
        """Extent along the grid's y axis (rows)."""
        return self.shape[0] * self.resolution_m

    # ---- frames ----------------------------------------------------------------------------------
    def world_to_grid(self, x_m: FloatArray | float,
                      y_m: FloatArray | float) -> tuple[FloatArray, FloatArray]:
        """Map-frame points -> grid-aligned coordinates ``(gx_m, gy_m)`` from cell (0,0)'s outer corner."""
        o = self.origin
        dx = np.asarray(x_m, dtype=float) - o.x_m
        dy = np.asarray(y_m, dtype=float) - o.y_m
        c, s = math.cos(o.theta_rad), math.sin(o.theta_rad)
        return c * dx + s * dy, -s * dx + c * dy

    def grid_to_world(self, gx_m: FloatArray | float,
                      gy_m: FloatArray | float) -> tuple[FloatArray, FloatArray]:
        """Inverse of :meth:`world_to_grid`."""
        o = self.origin
        gx = np.asarray(gx_m, dtype=float)
        gy = np.asarray(gy_m, dtype=float)
        c, s = math.cos(o.theta_rad), math.sin(o.theta_rad)
        return o.x_m + c * gx - s * gy, o.y_m + s * gx + c * gy

    def world_to_cell(self, x_m: FloatArray | float, y_m: FloatArray | float) -> tuple[IntArray, IntArray]:
        """Map-frame points -> ``(row, col)`` (floor; may be out of bounds, check :meth:`in_bounds`)."""
        gx, gy = self.world_to_grid(x_m, y_m)
        col = np.floor(gx / self.resolution_m).astype(np.int64)
        row = np.floor(gy / self.resolution_m).astype(np.int64)
        return row, col

    def cell_to_world(self, row: IntArray | int, col: IntArray | int) -> tuple[FloatArray, FloatArray]:
        """Centre of cell ``(row, col)`` in the map frame."""
        gx = (np.asarray(col, dtype=float) + 0.5) * self.resolution_m
        gy = (np.asarray(row, dtype=float) + 0.5) * self.resolution_m
        return self.grid_to_world(gx, gy)

    def in_bounds(self, row: IntArray | int, col: IntArray | int) -> BoolArray:
        """True where ``(row, col)`` is inside the grid."""
        r = np.asarray(row)
        c = np.asarray(col)
        out: BoolArray = (r >= 0) & (r < self.shape[0]) & (c >= 0) & (c < self.shape[1])
        return out

    def classify(self, x_m: FloatArray | float, y_m: FloatArray | float) -> IntArray:
        """:class:`CellClass` code of the cell holding each map-frame point (``OUTSIDE`` off the grid)."""
        row, col = self.world_to_cell(x_m, y_m)
        inside = self.in_bounds(row, col)
        rr = np.where(inside, row, 0)
        cc = np.where(inside, col, 0)
        code = np.where(self.occupied[rr, cc], CellClass.OCCUPIED,
                        np.where(self.free[rr, cc], CellClass.FREE, CellClass.UNKNOWN))
        out: IntArray = np.where(inside, code, CellClass.OUTSIDE).astype(np.int64)
        return out

    def blocked_mask(self, unknown_is_blocked: bool = False) -> BoolArray:
        """Cells that stop rays and bodies: occupied, plus unknown if asked."""
        if unknown_is_blocked:
            out: BoolArray = self.occupied | self.unknown
            return out
        return self.occupied

    def blocked_u8(self, unknown_is_blocked: bool = False) -> NDArray[np.uint8]:
        """:meth:`blocked_mask` as a C-contiguous uint8 array, computed once per grid (compiled kernels)."""
        key = "_blocked_u8_unknown" if unknown_is_blocked else "_blocked_u8"
        cached = self.__dict__.get(key)
        if cached is None:
            cached = np.ascontiguousarray(self.blocked_mask(unknown_is_blocked), dtype=np.uint8)
            cached.flags.writeable = False
            self.__dict__[key] = cached
        out: NDArray[np.uint8] = cached
        return out

    @cached_property
    def distance_to_occupied_m(self) -> FloatArray:
        """Euclidean distance (m) from each cell centre to the nearest occupied cell centre (inf if none)."""
        from scipy.ndimage import distance_transform_edt

        if not self.occupied.any():
            return np.full(self.shape, np.inf)
        d: FloatArray = distance_transform_edt(~self.occupied) * self.resolution_m
        return d


def grid_from_image(image: NDArray[Any], meta: MapMetadata) -> OccupancyGrid:
    """Classify a map_server image (as read from the file, row 0 = TOP) into an :class:`OccupancyGrid`.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C), integer 0-255
        The pixels; colour images are averaged over channels (an alpha channel, if C is 2 or 4, is
        dropped as map_server does for trinary mode).
    meta : MapMetadata
        Thresholds, negate, resolution and origin.

    Examples
    --------
    >>> img = np.array([[0, 254], [205, 254]], dtype=np.uint8)       # top row: occupied, free
    >>> g = grid_from_image(img, MapMetadata("x", 1.0, Pose2D(0, 0, 0)))
    >>> g.occupied.astype(int).tolist(), g.unknown.astype(int).tolist()   # row 0 is now the bottom
    ([[0, 0], [1, 0]], [[1, 0], [0, 0]])
    """
    arr = np.asarray(image)
    if arr.ndim == 3:
        channels = arr.shape[2]
        if channels in (2, 4):
            arr = arr[..., : channels - 1]
        value = arr.astype(float).mean(axis=2)
    elif arr.ndim == 2:
        value = arr.astype(float)
    else:
        raise MapFormatError(f"map image must be 2-D or 3-D, got shape {arr.shape}")
    p = value / 255.0 if meta.negate else (255.0 - value) / 255.0
    occupied = p > meta.occupied_thresh
    free = p < meta.free_thresh
    # flip: image row 0 is the top, grid row 0 is the bottom
    return OccupancyGrid(occupied[::-1].copy(), free[::-1].copy(), meta.resolution_m, meta.origin,
                         occupancy=p[::-1].copy())


def grid_from_rectangles(width_m: float, height_m: float, resolution_m: float,
                         rectangles_m: list[tuple[float, float, float, float]],
                         origin: Pose2D | None = None, wall_thickness_m: float = 0.0) -> OccupancyGrid:
    """Build a free grid with occupied axis-aligned rectangles ``(x0, y0, x1, y1)`` (grid-aligned metres).

    A cell is occupied when its centre lies in a rectangle. ``wall_thickness_m > 0`` also adds a border
    wall of that thickness around the whole grid. Handy for tests and toy worlds.

    Examples
    --------
    >>> g = grid_from_rectangles(1.0, 1.0, 0.25, [(0.5, 0.5, 1.0, 1.0)])
    >>> int(g.occupied.sum())
    4
    >>> int(grid_from_rectangles(1.0, 1.0, 0.25, []).occupied.sum())
    0
    """
    cols = round(width_m / resolution_m)
    rows = round(height_m / resolution_m)
    cx = (np.arange(cols) + 0.5) * resolution_m
    cy = (np.arange(rows) + 0.5) * resolution_m
    xs, ys = np.meshgrid(cx, cy)
    occ = np.zeros((rows, cols), dtype=bool)
    for x0, y0, x1, y1 in rectangles_m:
        occ |= (xs >= min(x0, x1)) & (xs <= max(x0, x1)) & (ys >= min(y0, y1)) & (ys <= max(y0, y1))
    if wall_thickness_m > 0.0:
        t = wall_thickness_m
        occ |= (xs < t) | (xs > width_m - t) | (ys < t) | (ys > height_m - t)
    return OccupancyGrid(occ, ~occ, resolution_m, origin or Pose2D(0.0, 0.0, 0.0))


def load_map(yaml_path: str | Path) -> OccupancyGrid:
    """Load a ROS map_server map: read the yaml, then its image (PGM/PNG via Pillow), relative to the yaml.

    Raises
    ------
    MapFormatError
        If the yaml is malformed or the image cannot be read.
    """
    from PIL import Image

    path = Path(yaml_path)
    meta = parse_map_yaml(path.read_text())
    img_path = Path(meta.image)
    if not img_path.is_absolute():
        img_path = path.parent / img_path
    try:
        with Image.open(img_path) as im:
            if im.mode in ("I;16", "I;16B", "I"):
                raise MapFormatError(f"{img_path}: 16-bit map images are not supported")
            pixels = np.asarray(im.convert("L") if im.mode in ("P", "1") else im)
    except OSError as exc:
        raise MapFormatError(f"cannot read map image {img_path}: {exc}") from exc
    return grid_from_image(pixels, meta)
