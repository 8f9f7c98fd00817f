"""The Moving AI benchmark text formats (``.map``, ``.scen``): parsing only, the caller reads the files.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["parse_movingai_map", "parse_movingai_scen"]


FloatArray = NDArray[np.float64]


IntArray = NDArray[np.int64]


def parse_movingai_map(text: str) -> NDArray[np.bool_]:
    """Passable mask (rows from the top) of a Moving AI ``.map`` text: ``.``, ``G``, ``S`` are passable.

    Handles CRLF line ends (street maps).

    >>> parse_movingai_map("type octile\\r\\nheight 1\\r\\nwidth 3\\r\\nmap\\r\\n.@G\\r\\n").tolist()
    [[True, False, True]]
    """
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    header: dict[str, str] = {}
    i = 0
    while i < len(lines) and lines[i].strip() != "map":
        parts = lines[i].split()
        if len(parts) == 2:
            header[parts[0]] = parts[1]
        i += 1
    h, w = int(header["height"]), int(header["width"])
    rows = lines[i + 1 : i + 1 + h]
    grid = np.array([[ch in ".GS" for ch in row[:w]] for row in rows], dtype=bool)
    if grid.shape != (h, w):
        raise ValueError(f"map body has shape {grid.shape}, header says {(h, w)}")
    return grid


def parse_movingai_scen(text: str) -> tuple[IntArray, IntArray, IntArray, FloatArray]:
    """Scenarios of a ``.scen`` text: ``(bucket (S,), start (S, 2) row/col, goal (S, 2), optimal (S,))``.

    In the file x is the column and y the row from the top, 0-based.

    >>> b, s, g, L = parse_movingai_scen("version 1\\n0\\tm.map\\t3\\t1\\t0\\t0\\t2\\t0\\t2.00000000\\n")
    >>> b.tolist(), s.tolist(), g.tolist(), L.tolist()
    ([0], [[0, 0]], [[0, 2]], [2.0])
    """
    rows = [ln.split("\t") for ln in text.replace("\r", "").split("\n")[1:] if ln.strip()]
    arr = [[float(x) for x in (r[0], r[4], r[5], r[6], r[7], r[8])] for r in rows]
    A = np.array(arr, dtype=np.float64).reshape(-1, 6)
    bucket = A[:, 0].astype(np.int64)
    start = np.stack([A[:, 2], A[:, 1]], axis=1).astype(np.int64)
    goal = np.stack([A[:, 4], A[:, 3]], axis=1).astype(np.int64)
    return bucket, start, goal, A[:, 5]
