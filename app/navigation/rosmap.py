"""The ROS map_server map format (yaml + PGM/PNG image), read once for the cloud and the simulator.

A map is a yaml of flat ``key: value`` fields (``image``, ``resolution``, ``origin``, ``negate``,
``occupied_thresh``, ``free_thresh``, ``mode``) next to an image. Value conventions follow map_server
(trinary mode): for a pixel of grey value ``v`` (colour channels averaged, alpha dropped, 16-bit images
scaled to 0-255), the occupancy is ``p = (255 - v) / 255`` (``v / 255`` with ``negate: 1``); a cell is
occupied if ``p > occupied_thresh``, free if ``p < free_thresh``, unknown otherwise. ``mode: scale`` and
``raw`` classify the same way here (only the classes are used); ``p`` is kept.

Frame: the image's row 0 is its **top** row; the arrays here are flipped so that row 0 is the
**bottom** (smallest y), and the yaml ``origin`` ``[x_m, y_m, yaw_rad]`` is the map-frame pose of the
outer corner of the bottom-left pixel: :meth:`MapMetadata.frame` is the map's
:class:`~app.navigation.frame.GridFrame` (``row0="south"``, no WGS84 anchor).

Pure: functions take text, bytes and arrays and return arrays and frozen dataclasses. The one file read,
the image named by the yaml, goes through the ``read_image`` callable of :func:`read_map_server`; the
simulator (``sim.robot.maps``) and the cloud (``app.navigator.robots.maps``) each give theirs.

Examples
--------
>>> files = {"m.pgm": b"P5 2 2 255 " + bytes([0, 254, 205, 254])}   # top row: occupied, free
>>> m = read_map_server("image: m.pgm\\nresolution: 0.5\\norigin: [1.0, 2.0, 0.0]\\n", files.__getitem__)
>>> m.occupied.astype(int).tolist(), m.free.astype(int).tolist()   # row 0 is now the bottom
([[0, 0], [1, 0]], [[0, 1], [0, 1]])
>>> [float(v) for v in m.frame.cell_to_local(1, 0)]                # the top-left pixel's centre
[1.25, 2.75]
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.navigation.frame import GridFrame

__all__ = [
    "MapFormatError",
    "MapMetadata",
    "RosMap",
    "classify_grey",
    "decode_map_image",
    "grey_from_pixels",
    "parse_map_yaml",
    "read_map_server",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Pillow modes read as stored (grey, colour with or without alpha, 16-bit); any other goes through RGB.
_AS_STORED = ("L", "LA", "RGB", "RGBA", "I", "I;16", "I;16B", "I;16L")


class MapFormatError(ValueError):
    """A map yaml or image does not follow the map_server format; the message names the field."""


@dataclass(frozen=True)
class MapMetadata:
    """The fields of a map_server yaml (``origin_*``: the pose of the bottom-left pixel's outer corner)."""

    image: str
    resolution_m: float
    origin_x_m: float = 0.0
    origin_y_m: float = 0.0
    origin_yaw_rad: float = 0.0
    negate: bool = False
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196
    mode: str = "trinary"

    def frame(self, rows: int, cols: int) -> GridFrame:
        """The frame of a ``rows x cols`` image with this metadata (row 0 at the bottom).

        >>> MapMetadata("m.pgm", 0.05, -1.0, -2.0).frame(10, 20).cell_to_local(0, 0)[0].item()
        -0.975
        """
        return GridFrame(int(rows), int(cols), float(self.resolution_m), "south", float(self.origin_x_m),
                         float(self.origin_y_m), float(self.origin_yaw_rad))


def _scalar(text: str) -> Any:
    t = text.strip()
    if len(t) >= 2 and t[0] == t[-1] and t[0] in "'\"":
        return t[1:-1]
    if t.startswith("[") and t.endswith("]"):
        return [_scalar(p) for p in t[1:-1].split(",") if p.strip()]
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


def _number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def parse_map_yaml(text: str) -> MapMetadata:
    """Parse the flat ``key: value`` yaml of a map_server map (comments and flow lists supported).

    Raises :class:`MapFormatError` naming the field for a missing ``image``, ``resolution`` or
    ``origin``, a resolution that is not a positive number, an origin that is not three finite numbers,
    a ``negate`` that is not 0/1 or thresholds outside [0, 1].

    Examples
    --------
    >>> m = parse_map_yaml("image: a.pgm\\nresolution: 0.05\\norigin: [-1.0, -2, 0.0]  # c\\nnegate: 0\\n")
    >>> m.image, m.resolution_m, (m.origin_x_m, m.origin_y_m, m.origin_yaw_rad), m.negate, m.free_thresh
    ('a.pgm', 0.05, (-1.0, -2.0, 0.0), False, 0.196)
    >>> parse_map_yaml("resolution: 0.05")
    Traceback (most recent call last):
    ...
    app.navigation.rosmap.MapFormatError: map yaml lacks 'image'
    """
    fields: dict[str, Any] = {}
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].rstrip()
        if not line.strip():
            continue
        if ":" not in line:
            raise MapFormatError(f"map yaml: cannot parse line {raw!r}")
        key, value = line.split(":", 1)
        fields[key.strip()] = _scalar(value)
    for key in ("image", "resolution", "origin"):
        if key not in fields:
            raise MapFormatError(f"map yaml lacks {key!r}")
    res = fields["resolution"]
    if not (_number(res) and res > 0):
        raise MapFormatError(f"map yaml: resolution must be a positive number, got {res!r}")
    o = fields["origin"]
    if not (isinstance(o, list) and len(o) == 3 and all(_number(v) for v in o)):
        raise MapFormatError(f"map yaml: origin must be [x, y, yaw], got {o!r}")
    negate = fields.get("negate", 0)
    if negate not in (0, 1):  # True/False compare equal to 1/0
        raise MapFormatError(f"map yaml: negate must be 0 or 1, got {negate!r}")
    thresholds = {}
    for key, default in (("occupied_thresh", 0.65), ("free_thresh", 0.196)):
        v = fields.get(key, default)
        if not (_number(v) and 0.0 <= v <= 1.0):
            raise MapFormatError(f"map yaml: {key} must be a number in [0, 1], got {v!r}")
        thresholds[key] = float(v)
    return MapMetadata(
        image=str(fields["image"]),
        resolution_m=float(res),
        origin_x_m=float(o[0]),
        origin_y_m=float(o[1]),
        origin_yaw_rad=float(o[2]),
        negate=bool(negate),
        occupied_thresh=thresholds["occupied_thresh"],
        free_thresh=thresholds["free_thresh"],
        mode=str(fields.get("mode", "trinary")),
    )


def grey_from_pixels(pixels: NDArray[Any]) -> FloatArray:
    """Grey values 0-255 of an image array as read (row 0 = top): colour channels averaged, an alpha
    channel (2 or 4 channels) dropped, 16-bit values scaled to 0-255.

    >>> grey_from_pixels(np.array([[[0, 30, 60, 255]]], dtype=np.uint8)).tolist()
    [[30.0]]
    >>> grey_from_pixels(np.array([[65535, 0]], dtype=np.uint16)).tolist()
    [[255.0, 0.0]]
    """
    arr = np.asarray(pixels)
    if arr.ndim == 3:
        channels = arr.shape[2]
        if channels in (2, 4):
            arr = arr[..., : channels - 1]
        grey: FloatArray = arr.astype(np.float64).mean(axis=2)
    elif arr.ndim == 2:
        grey = arr.astype(np.float64)
    else:
        raise MapFormatError(f"map image must be 2-D or 3-D, got shape {arr.shape}")
    if arr.dtype == np.uint16 or (arr.ndim == 2 and arr.size and float(arr.max()) > 255):
        grey = grey * (255.0 / 65535.0)
    return grey


def decode_map_image(data: bytes) -> FloatArray:
    """Grey values 0-255 (row 0 = top) of a PGM/PNG image file's bytes (Pillow; palette and bilevel
    images through RGB, then :func:`grey_from_pixels`)."""
    from PIL import Image

    with Image.open(io.BytesIO(data)) as im:
        pixels = np.asarray(im if im.mode in _AS_STORED else im.convert("RGB"))
    return grey_from_pixels(pixels)


def classify_grey(grey: NDArray[Any], meta: MapMetadata) -> tuple[BoolArray, BoolArray, FloatArray]:
    """``(occupied, free, occupancy)`` of grey values (row 0 = top, as stored), each flipped so that
    row 0 is the bottom (module docstring for the rules).

    >>> occ, free, p = classify_grey(np.array([[0, 254], [205, 254]]), MapMetadata("x", 1.0))
    >>> occ.astype(int).tolist(), free.astype(int).tolist(), round(float(p[0, 0]), 3)
    ([[0, 0], [1, 0]], [[0, 1], [0, 1]], 0.196)
    """
    v = np.asarray(grey, dtype=np.float64)
    if v.ndim != 2:
        raise MapFormatError(f"grey image must be 2-D, got shape {v.shape}")
    p = v / 255.0 if meta.negate else (255.0 - v) / 255.0
    p = np.ascontiguousarray(p[::-1])  # image row 0 is the top, grid row 0 the bottom
    return (np.ascontiguousarray(p > meta.occupied_thresh), np.ascontiguousarray(p < meta.free_thresh), p)


@dataclass(frozen=True, eq=False)
class RosMap:
    """A map_server map, read: metadata, frame and the classes (row 0 at the bottom)."""

    meta: MapMetadata
    frame: GridFrame
    occupied: BoolArray
    free: BoolArray
    occupancy: FloatArray


def read_map_server(yaml_text: str, read_image: Callable[[str], bytes]) -> RosMap:
    """Read a map_server map from its yaml text; ``read_image(name)`` returns the bytes of the image the
    yaml names (the caller resolves ``name`` relative to the yaml's folder).

    Raises :class:`MapFormatError` for a malformed yaml or an image that cannot be read or decoded.
    """
    meta = parse_map_yaml(yaml_text)
    try:
        grey = decode_map_image(read_image(meta.image))
    except OSError as exc:  # missing file, unreadable, not an image (PIL.UnidentifiedImageError)
        raise MapFormatError(f"cannot read map image {meta.image}: {exc}") from exc
    occupied, free, p = classify_grey(grey, meta)
    rows, cols = occupied.shape
    if rows == 0 or cols == 0:
        raise MapFormatError(f"map image {meta.image} is empty")
    return RosMap(meta, meta.frame(rows, cols), occupied, free, p)
