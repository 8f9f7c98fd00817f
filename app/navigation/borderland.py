"""Borderland: repair a grid path after the risk map changed (§4.3.2, Alg. 3, Eqs. (4.10)-(4.11)).

The repair starts at the vehicle's current position (an index into the stored cell path): the part
already flown is dropped. Everything a later repair needs sits in :class:`GridPathState` (map at the
previous step, its r_c grid, the dense 8-connected cell path), so a service can keep the state and call
:func:`borderland_repair` again with the next map.

Steps (Alg. 3):

1. differential map ``R_diff = r_c(k) > r_c(k-1)`` (4.10)-(4.11); path cells with ``R_diff > 0`` form
   the set D (l. 2-6); a diagonal step whose corner cell became forbidden puts both ends in D too;
2. maximal runs of consecutive D cells are the segments ``S[x_a, x_b]`` (l. 7); each is replaced between
   its entry (the cell before) and exit (the cell after) cells;
3. **escape** (l. 9-11): the current position is in a changed area: go to the nearest cell with
   ``R_diff = 0`` (breadth-first), then on to the exit;
4. **circumnavigate** (l. 13): search entry -> exit in a window around the changed areas touching the
   segment (bounding box + margin), with every changed cell forbidden; retried once with a wider window;
5. **reduce** (l. 15-16): the changed area is flyable: erode it (8-connected) step by step, so the path
   may cross its thinnest rim, until a segment exists;
6. **no-fly fall-back** (l. 17-18): the changed area is forbidden: search around no-fly areas on the new
   map R, in growing windows up to the whole map;
7. **keep the old segment** (l. 22-25) when the new one costs more under the new map;
8. **no solution** (l. 26-28): :class:`NoPathFound` (the goal is cut off) or :class:`GoalBlocked`;
9. reconstruct and simplify with the post-optimisation of Alg. 2 (l. 31-32).
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from app.navigation.contract import (
    FloatArray,
    IntArray,
    PlanningProblem,
    PlanResult,
    check_endpoints,
    risk_cost_grid,
    success_result,
)
from app.navigation.exceptions import GoalBlocked, InvalidParameter, NoPathFound, PlannerTimedOut
from app.navigation.grid import grid_search, path_cost
from app.navigation.postopt import post_optimise, simplify_collinear
from app.navigation.riskastar import riskastar

__all__ = ["BorderlandOutcome", "GridPathState", "RepairReport", "borderland_repair", "initial_state"]

_EIGHT = np.ones((3, 3), dtype=bool)


@dataclass(frozen=True, eq=False)
class GridPathState:
    """What a repair needs: the problem and r_c grid of the map the path was planned on, and the path.

    ``cells`` is the dense 8-connected path from the vehicle's position at planning time to the goal.
    """

    problem: PlanningProblem
    rc: FloatArray
    cells: IntArray
    k: float = 0.75

    def cost(self) -> float:
        """Cost of the stored path on its own map, metres of r_c (4.6)."""
        return path_cost(self.rc, self.cells) * self.problem.cell_size_m


@dataclass(frozen=True)
class RepairReport:
    """Which cases of Alg. 3 the repair went through (one entry per segment)."""

    segments: tuple[tuple[int, int], ...] = ()
    cases: tuple[str, ...] = ()
    kept_old: tuple[bool, ...] = ()


@dataclass(frozen=True, eq=False)
class BorderlandOutcome:
    """Result of a repair: the :class:`PlanResult`, the state for the next repair, the report."""

    result: PlanResult
    state: GridPathState
    report: RepairReport = field(default_factory=RepairReport)


def initial_state(
    problem: PlanningProblem, *, k: float = 0.75, deadline_s: float = math.inf
) -> BorderlandOutcome:
    """Offline plan with riskA* (post-optimised) and the state for later repairs.

    >>> import numpy as np
    >>> out = initial_state(PlanningProblem(np.zeros((4, 6)), 5.0, (0, 0), (3, 5)))
    >>> out.result.ok, out.state.cells[0].tolist(), out.state.cells[-1].tolist()
    (True, [0, 0], [3, 5])
    """
    res = riskastar(problem, k=k, post_optimisation=True, deadline_s=deadline_s)
    assert res.grid_path is not None
    return BorderlandOutcome(res, GridPathState(problem, risk_cost_grid(problem), res.grid_path, k))


def _window(
    boxes: list[tuple[int, int, int, int]], shape: tuple[int, int], margin: int
) -> tuple[int, int, int, int]:
    r0 = min(b[0] for b in boxes) - margin
    c0 = min(b[1] for b in boxes) - margin
    r1 = max(b[2] for b in boxes) + margin + 1
    c1 = max(b[3] for b in boxes) + margin + 1
    return max(r0, 0), max(c0, 0), min(r1, shape[0]), min(c1, shape[1])


def _search_in(
    grid: FloatArray, win: tuple[int, int, int, int], a: tuple[int, int], b: tuple[int, int], k: float,
    deadline_s: float,
    counter: list[int],
    block: NDArray[np.bool_] | None = None,
) -> tuple[IntArray, int] | None:
    """riskA* from a to b inside the window; cells of ``block`` (except a and b) are forbidden."""
    r0, c0, r1, c1 = win
    sub = grid[r0:r1, c0:c1]
    if block is not None:
        sub = sub.copy()
        sub[block[r0:r1, c0:c1]] = 1.0
        sub[a[0] - r0, a[1] - c0] = grid[a]
        sub[b[0] - r0, b[1] - c0] = grid[b]
    try:
        out = grid_search(sub, (a[0] - r0, a[1] - c0), (b[0] - r0, b[1] - c0), k=k, deadline_s=deadline_s)
    except NoPathFound:
        return None
    cells = out.cells + np.array([r0, c0])
    counter[0] += out.expanded
    return cells, out.expanded


def _nearest_unchanged(
    rc: FloatArray, diff: NDArray[np.bool_], pos: tuple[int, int]
) -> tuple[int, int] | None:
    """Breadth-first (8-connected, corner rule) from ``pos`` through flyable cells to the nearest cell
    with R_diff = 0 (Alg. 3, l. 10). ``pos`` itself may be forbidden."""
    n_rows, n_cols = rc.shape
    seen = {pos}
    q: deque[tuple[int, int]] = deque([pos])
    while q:
        r, c = q.popleft()
        if (r, c) != pos and not diff[r, c]:
            return (r, c)
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                vr, vc = r + dr, c + dc
                if (dr == 0 and dc == 0) or not (0 <= vr < n_rows and 0 <= vc < n_cols) or (vr, vc) in seen:
                    continue
                if rc[vr, vc] >= 1.0:
                    continue
                if dr and dc and (rc[r, vc] >= 1.0 or rc[vr, c] >= 1.0):
                    continue
                seen.add((vr, vc))
                q.append((vr, vc))
    return None


def borderland_repair(
    state: GridPathState,
    new_risk_per_h: NDArray[np.float64],
    position_index: int = 0,
    *,
    map_version: str | None = None,
    margin: int = 4,
    post_optimisation: bool = True,
    deadline_s: float = math.inf,
    rc_new: FloatArray | None = None,
) -> BorderlandOutcome:
    """Repair the remaining path after a map change (Alg. 3).

    Parameters
    ----------
    state
        State of the previous plan or repair.
    new_risk_per_h
        The risk map at time k (same shape).
    position_index
        Index into ``state.cells`` of the vehicle's current cell; the repaired path starts there.
    margin
        Cells added around the changed areas to form the circumnavigation window.
    rc_new
        Precomputed r_c of the new map (optional, saves one normalisation).

    Raises
    ------
    NoPathFound
        The goal is cut off from the current position.
    GoalBlocked
        The goal cell became forbidden.
    PlannerTimedOut, InvalidParameter

    Examples
    --------
    >>> import numpy as np
    >>> out = initial_state(PlanningProblem(np.zeros((5, 9)), 5.0, (2, 0), (2, 8)))
    >>> risk = np.zeros((5, 9)); risk[1:4, 4] = -1.0  # a no-fly wall across the straight path
    >>> rep = borderland_repair(out.state, risk, position_index=1)
    >>> rep.result.ok, rep.report.cases, rep.state.cells[0].tolist()
    (True, ('circumnavigate',), [2, 1])
    """
    t0 = time.perf_counter()
    if margin < 1:
        raise InvalidParameter("margin", f"must be >= 1, got {margin}")
    cells_all = state.cells
    if not (0 <= position_index < len(cells_all)):
        raise InvalidParameter("position_index", f"must be in [0, {len(cells_all)}), got {position_index}")
    R_new = np.asarray(new_risk_per_h, dtype=np.float64)
    if R_new.shape != state.rc.shape:
        raise InvalidParameter("new_risk_per_h", f"shape {R_new.shape} differs from {state.rc.shape}")
    pos = (int(cells_all[position_index, 0]), int(cells_all[position_index, 1]))
    problem = state.problem.with_risk(R_new, map_version).with_endpoints(pos, state.problem.goal_cell)
    rc = risk_cost_grid(problem) if rc_new is None else rc_new
    goal = problem.goal_cell
    if rc[goal] >= 1.0:
        raise GoalBlocked(goal)
    path = cells_all[position_index:]
    n = len(path)
    # (4.10)-(4.11): the differential map, only where it matters
    diff = rc > state.rc
    in_d = diff[path[:, 0], path[:, 1]].copy()  # Alg. 3, l. 2-6
    if n > 1:  # a diagonal step whose corner became forbidden is invalid too
        st = np.diff(path, axis=0)
        dg = np.nonzero(np.all(st != 0, axis=1))[0]
        bad = (rc[path[dg, 0], path[dg + 1, 1]] >= 1.0) | (rc[path[dg + 1, 0], path[dg, 1]] >= 1.0)
        in_d[dg[bad]] = True
        in_d[dg[bad] + 1] = True
    segs: list[tuple[int, int]] = []
    i = 0
    while n > 1 and i < n:  # l. 7: runs of consecutive D cells
        if in_d[i]:
            j = i
            while j + 1 < n and in_d[j + 1]:
                j += 1
            segs.append((i, j))
            i = j + 1
        else:
            i += 1
    cases: list[str] = []
    kept: list[bool] = []
    counter = [0]
    pieces: list[tuple[int, int, IntArray]] = []  # (entry index, exit index, replacement entry..exit)
    labels: NDArray[np.int32] | None = None
    lab_off = (0, 0)
    if segs:
        rows_any = np.flatnonzero(diff.any(axis=1))
        cols_any = np.flatnonzero(diff.any(axis=0))
        lr0, lc0 = int(rows_any[0]), int(cols_any[0])
        lab_off = (lr0, lc0)
        box = diff[lr0 : int(rows_any[-1]) + 1, lc0 : int(cols_any[-1]) + 1]
        labels_raw, _ = ndimage.label(box, structure=_EIGHT)
        labels = labels_raw.astype(np.int32)

    def remaining() -> float:
        return deadline_s - (time.perf_counter() - t0)

    for a, b in segs:
        if remaining() < 0:
            raise PlannerTimedOut(deadline_s, time.perf_counter() - t0)
        seg_cells = path[a : b + 1]
        # areas of R_diff touching this segment and their bounding boxes
        assert labels is not None
        lr = seg_cells[:, 0] - lab_off[0]
        lc = seg_cells[:, 1] - lab_off[1]
        ok_l = (lr >= 0) & (lc >= 0) & (lr < labels.shape[0]) & (lc < labels.shape[1])
        ids = np.unique(labels[lr[ok_l], lc[ok_l]])
        ids = ids[ids > 0]
        boxes = [
            (int(seg_cells[:, 0].min()), int(seg_cells[:, 1].min()), int(seg_cells[:, 0].max()),
             int(seg_cells[:, 1].max()))
        ]
        area = np.isin(labels, ids) if len(ids) else np.zeros_like(labels, dtype=bool)
        if len(ids):
            ar, ac = np.nonzero(area)
            boxes.append(
                (int(ar.min()) + lab_off[0], int(ac.min()) + lab_off[1], int(ar.max()) + lab_off[0],
                 int(ac.max()) + lab_off[1])
            )
        escape = a == 0
        entry_i = 0 if escape else a - 1
        exit_i = min(b + 1, n - 1)
        entry = (int(path[entry_i, 0]), int(path[entry_i, 1]))
        exit_ = (int(path[exit_i, 0]), int(path[exit_i, 1]))
        boxes.append((min(entry[0], exit_[0]), min(entry[1], exit_[1]), max(entry[0], exit_[0]),
                      max(entry[1], exit_[1])))
        prefix: IntArray | None = None
        src = entry
        case = "circumnavigate"
        if escape:  # l. 9-11
            case = "escape"
            esc = _nearest_unchanged(rc, diff, entry)
            if esc is None:
                raise NoPathFound(f"no escape from {entry}: every reachable cell changed")
            if esc != entry:
                win = _window([*boxes, (*esc, *esc)], rc.shape, margin)
                found = _search_in(rc, win, entry, esc, state.k, remaining(), counter)
                if found is None:
                    raise NoPathFound(f"no escape route from {entry} to {esc}")
                prefix = found[0]
                src = esc
                boxes.append((*esc, *esc))
        seg_new: IntArray | None = None
        for m in (margin, 4 * margin):  # l. 13: changed cells forbidden
            win = _window(boxes, rc.shape, m)
            found = _search_in(rc, win, src, exit_, state.k, remaining(), counter, diff)
            if found is not None:
                seg_new = found[0]
                break
        if seg_new is None:
            if not escape:
                case = "reduce" if bool(np.all(rc[seg_cells[:, 0], seg_cells[:, 1]] < 1.0)) else "no-fly"
            win = _window(boxes, rc.shape, 4 * margin)
            if case == "reduce":  # l. 15-16: erode the changed area until a segment exists
                r0, c0, r1, c1 = win
                red = np.zeros_like(diff)
                red[r0:r1, c0:c1] = diff[r0:r1, c0:c1]
                while seg_new is None and red.any():
                    red[r0:r1, c0:c1] = ndimage.binary_erosion(red[r0:r1, c0:c1], structure=_EIGHT)
                    found = _search_in(rc, win, src, exit_, state.k, remaining(), counter, red)
                    seg_new = None if found is None else found[0]
            if seg_new is None:  # l. 17-18: around no-fly areas on R, growing windows, then the whole map
                m = 4 * margin
                while True:
                    win = _window(boxes, rc.shape, m)
                    found = _search_in(rc, win, src, exit_, state.k, remaining(), counter)
                    if found is not None:
                        seg_new = found[0]
                        break
                    if win == (0, 0, rc.shape[0], rc.shape[1]):
                        raise NoPathFound(f"goal {goal} cut off from {pos}")  # l. 26-28
                    m *= 4
        if prefix is not None:
            seg_new = np.concatenate([prefix, seg_new[1:]])
        old_cost = path_cost(rc, path[entry_i : exit_i + 1])
        if old_cost < math.inf:
            o = path[entry_i : exit_i + 1]
            st = np.diff(o, axis=0)
            dgi = np.nonzero(np.all(st != 0, axis=1))[0]
            if np.any(rc[o[dgi, 0], o[dgi + 1, 1]] >= 1.0) or np.any(rc[o[dgi + 1, 0], o[dgi, 1]] >= 1.0):
                old_cost = math.inf
        new_cost = path_cost(rc, seg_new)
        keep_old = new_cost > old_cost  # l. 23-25
        cases.append(case)
        kept.append(bool(keep_old))
        if not keep_old:
            pieces.append((entry_i, exit_i, seg_new))
    # l. 31: reconstruct (each replacement runs from path[entry] to path[exit])
    out_parts: list[IntArray] = []
    cursor = 0
    for entry_i, exit_i, rep in pieces:
        out_parts.append(path[cursor:entry_i])
        out_parts.append(rep[:-1])
        cursor = exit_i
    out_parts.append(path[cursor:])
    new_cells = np.concatenate(out_parts)
    new_cells = _drop_repeats(new_cells)
    check_endpoints(problem.with_endpoints(goal, goal), rc)
    wps = post_optimise(rc, new_cells) if post_optimisation else simplify_collinear(new_cells)  # l. 32
    res = success_result(
        problem,
        wps,
        planner="borderland",
        params={"margin": margin, "k": state.k, "post_optimisation": post_optimisation},
        solve_time_s=time.perf_counter() - t0,
        nodes=counter[0],
        grid_path=new_cells,
        rc=rc,
        message=", ".join(cases) if cases else "path unaffected",
    )
    new_state = GridPathState(problem, rc, new_cells, state.k)
    return BorderlandOutcome(res, new_state, RepairReport(tuple(segs), tuple(cases), tuple(kept)))


def _drop_repeats(cells: IntArray) -> IntArray:
    if len(cells) < 2:
        return cells
    keep = np.concatenate([[True], np.any(np.diff(cells, axis=0) != 0, axis=1)])
    out: IntArray = cells[keep]
    return out
