"""Uniform cost + blocked cells: riskA* length equals the published Moving AI optimal lengths."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.navigation.grid import grid_search, parse_movingai_map, parse_movingai_scen, path_is_valid

MAPS = [
    "dao/arena.map",
    "dao/arena2.map",
    "maze/maze512-1-0.map",
    "random/random512-10-0.map",
    "room/8room_000.map",
    "street/Berlin_0_512.map",
    "street/Boston_0_512.map",
]
N_SCEN = 100
UNIFORM_RC = 0.37  # any constant in (0, 1): the cost is length * 0.37


def printed_half_ulp(scen_text: str) -> np.ndarray:
    """Half a unit of the last printed digit of each optimal length. The old ``arena`` file prints 6
    significant digits (3.41421), so its lengths are only known to that precision; the others print 8
    decimals, where the 1e-6 relative tolerance is the binding one."""
    out = []
    for ln in scen_text.replace("\r", "").split("\n")[1:]:
        if ln.strip():
            field = ln.split("\t")[8].strip()
            dec = len(field.split(".")[1]) if "." in field else 0
            out.append(0.5 * 10.0**-dec)
    return np.array(out)


def sample_scenarios(bucket: np.ndarray, n: int) -> np.ndarray:
    """Deterministic spread over the buckets: evenly spaced indices of the bucket-sorted scenarios."""
    order = np.argsort(bucket, kind="stable")
    return order[np.unique(np.linspace(0, len(order) - 1, n).round().astype(int))]


@pytest.mark.parametrize("map_rel", MAPS)
def test_optimal_lengths(datasets: Path, map_rel: str) -> None:
    base = datasets / "movingai"
    free = parse_movingai_map((base / map_rel).read_text())
    scen_text = (base / (map_rel + ".scen")).read_text()
    bucket, starts, goals, optimal = parse_movingai_scen(scen_text)
    half_ulp = printed_half_ulp(scen_text)
    rc = np.where(free, UNIFORM_RC, 1.0)
    idx = sample_scenarios(bucket, N_SCEN)
    assert len(idx) >= 100
    assert len(np.unique(bucket[idx])) >= min(10, len(np.unique(bucket)))
    for i in idx:
        s, g = (int(starts[i, 0]), int(starts[i, 1])), (int(goals[i, 0]), int(goals[i, 1]))
        out = grid_search(rc, s, g, k=1.0)
        tol = max(1e-6 * optimal[i], half_ulp[i] * (1 + 1e-9))
        assert out.cost / UNIFORM_RC == pytest.approx(optimal[i], rel=0, abs=tol), (map_rel, i, s, g)
        assert path_is_valid(rc, out.cells)
