"""Exact traversal of a polyline through the cells (app.navigation.contract.polyline) against dense sampling.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.navigation.contract import (
    polyline_pieces,
)


def test_polyline_pieces_agree_with_dense_sampling() -> None:
    rng = np.random.default_rng(2)
    P = rng.uniform(0, 19, (6, 2))
    cells, lengths = polyline_pieces(P)
    seg = np.hypot(*np.diff(P, axis=0).T)
    assert lengths.sum() == pytest.approx(seg.sum(), rel=1e-12)
    # dense sampling: length per cell
    t = np.linspace(0, 1, 200001)[:-1] + 0.5 / 200000
    dense: dict[tuple[int, int], float] = {}
    for a, b, L in zip(P[:-1], P[1:], seg, strict=True):
        pts = np.floor(a + t[:, None] * (b - a) + 0.5).astype(int)
        u, n = np.unique(pts, axis=0, return_counts=True)
        for c, k in zip(map(tuple, u), n, strict=True):
            dense[c] = dense.get(c, 0.0) + k / len(t) * L
    exact: dict[tuple[int, int], float] = {}
    for c, L in zip(map(tuple, cells), lengths, strict=True):
        exact[c] = exact.get(c, 0.0) + L
    assert set(dense) <= set(exact)
    for c, L in exact.items():
        assert dense.get(c, 0.0) == pytest.approx(L, abs=2e-3)
