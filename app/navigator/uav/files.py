"""Files of a plan under ``settings.data_dir / "plans" / <plan_id>``: results, ``.plan`` exports and the
kept repair state, so a repair on another worker process (or after a restart) finds them.

Layout::

    plans/<plan_id>/result.json            the offline result (public JSON)
    plans/<plan_id>/mission.plan           QGroundControl export of the offline path
    plans/<plan_id>/state/<rev>/meta.json  repair state; rev "0" = offline plan, else the repair id
    plans/<plan_id>/state/<rev>/grid.npz   Borderland's GridPathState arrays    (kind "borderland")
    plans/<plan_id>/state/<rev>/tree.pkl   the riskRRT^X / dynamic RRT* tree    (kind "tree")
    plans/<plan_id>/repairs/<repair_id>.json   a repair's public JSON
    plans/<plan_id>/repairs/<repair_id>.plan   QGroundControl export of the repaired path

Every write goes to a temporary file first, then ``os.replace``: a crashed worker leaves either the old or
the new file, never half of one. Files are written only by this service (the pickle is trusted data).
"""

from __future__ import annotations

import io
import json
import os
import pickle
import re
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from app.navigation import GridPathState, PlanningProblem, RiskNormalisation
from app.navigator.uav.exceptions import StateMissing
from app.navigator.uav.service import RepairState
from app.riskmap.geometry import MapGeometry

__all__ = ["STATE_FORMAT", "PlanFiles", "check_id"]

STATE_FORMAT = 1
_ID_RE = re.compile(r"[0-9a-f]{8,64}")
_REV_RE = re.compile(r"[0-9a-f]{1,64}")


def _rev(revision: str | int) -> str:
    r = str(revision)
    if not _REV_RE.fullmatch(r):
        raise ValueError(f"not a state revision: {revision!r}")
    return r


def check_id(ident: str) -> str:
    """Plan and repair ids are lower-case hex (no path tricks); ValueError otherwise."""
    if not _ID_RE.fullmatch(ident):
        raise ValueError(f"not a plan id: {ident!r}")
    return ident


def _atomic_write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _problem_meta(p: PlanningProblem) -> dict[str, Any]:
    n = p.normalisation
    return {
        "cell_size_m": p.cell_size_m, "start_cell": list(p.start_cell), "goal_cell": list(p.goal_cell),
        "cruise_speed_mps": p.cruise_speed_mps, "turn_radius_m": p.turn_radius_m,
        "start_heading_rad": p.start_heading_rad, "goal_heading_rad": p.goal_heading_rad,
        "elos_per_h": p.elos_per_h, "map_version": p.map_version,
        "normalisation": {"method": n.method, "r_min": n.r_min, "decades": n.decades},
    }


def _problem_from(meta: dict[str, Any], risk: np.ndarray, geometry: MapGeometry) -> PlanningProblem:
    return PlanningProblem(
        risk, float(meta["cell_size_m"]), tuple(meta["start_cell"]), tuple(meta["goal_cell"]),
        cruise_speed_mps=float(meta["cruise_speed_mps"]), turn_radius_m=meta["turn_radius_m"],
        start_heading_rad=meta["start_heading_rad"], goal_heading_rad=meta["goal_heading_rad"],
        elos_per_h=float(meta["elos_per_h"]), map_version=str(meta["map_version"]),
        normalisation=RiskNormalisation(**meta["normalisation"]),
        to_wgs84=geometry.planning_frame.local_xy_to_wgs84,
    )


class PlanFiles:
    """The folder of one plan."""

    def __init__(self, data_dir: Path, plan_id: str) -> None:
        self.plan_id = check_id(plan_id)
        self.dir = Path(data_dir) / "plans" / plan_id

    # ---------------------------------------------------------------- JSON and text
    def write_json(self, rel: str, obj: Any) -> str:
        """Write ``obj`` as JSON at ``rel`` (atomic); return the result key ``plans/<id>/<rel>``."""
        _atomic_write(self.dir / rel, json.dumps(obj, allow_nan=False).encode())
        return f"plans/{self.plan_id}/{rel}"

    def read_json(self, rel: str) -> Any:
        """The JSON at ``rel``; FileNotFoundError if absent."""
        return json.loads((self.dir / rel).read_text())

    def write_text(self, rel: str, text: str) -> str:
        _atomic_write(self.dir / rel, text.encode())
        return f"plans/{self.plan_id}/{rel}"

    def read_text(self, rel: str) -> str:
        return (self.dir / rel).read_text()

    def exists(self, rel: str) -> bool:
        return (self.dir / rel).is_file()

    # ---------------------------------------------------------------- repair state
    def save_state(self, state: RepairState, revision: str | int) -> None:
        """Persist ``state`` as revision ``revision`` (files first, ``meta.json`` last: its presence marks
        a complete revision)."""
        d = self.dir / "state" / _rev(revision)
        meta: dict[str, Any] = {
            "format": STATE_FORMAT, "kind": state.kind, "planner": state.planner, "params": state.params,
            "seed": state.seed, "geometry": state.geometry.to_dict(), "problem": _problem_meta(state.problem),
            "waypoints_cells": np.asarray(state.waypoints_cells, dtype=float).tolist(),
        }
        risk = np.asarray(state.problem.risk_per_h, dtype=np.float64)
        if state.kind == "borderland":
            gs = state.grid
            assert gs is not None
            meta["k"] = gs.k
            meta["grid_problem"] = _problem_meta(gs.problem)
            buf = io.BytesIO()
            np.savez_compressed(buf, risk_per_h=risk, grid_risk_per_h=np.asarray(gs.problem.risk_per_h),
                                rc=np.asarray(gs.rc), cells=np.asarray(gs.cells, dtype=np.int64))
            _atomic_write(d / "grid.npz", buf.getvalue())
        else:
            buf = io.BytesIO()
            np.savez_compressed(buf, risk_per_h=risk)
            _atomic_write(d / "grid.npz", buf.getvalue())
            _atomic_write(d / "tree.pkl", pickle.dumps(state.tree, protocol=pickle.HIGHEST_PROTOCOL))
        _atomic_write(d / "meta.json", json.dumps(meta).encode())

    def load_state(self, revision: str | int, *, with_tree: bool = True) -> RepairState:
        """Revision ``revision`` of the kept state; :class:`StateMissing` if it is not on disk.

        ``with_tree=False`` skips unpickling a tree (enough to check a repair request)."""
        d = self.dir / "state" / _rev(revision)
        try:
            meta = json.loads((d / "meta.json").read_text())
            arrays = np.load(d / "grid.npz", allow_pickle=False)
        except FileNotFoundError:
            raise StateMissing(f"plan {self.plan_id} has no repair state revision {revision}") from None
        if meta.get("format") != STATE_FORMAT:
            raise StateMissing(f"repair state format {meta.get('format')} is not {STATE_FORMAT}")
        geometry = MapGeometry(**meta["geometry"])
        problem = _problem_from(meta["problem"], arrays["risk_per_h"], geometry)
        wps = np.asarray(meta["waypoints_cells"], dtype=np.float64).reshape(-1, 2)
        if meta["kind"] == "borderland":
            gp = _problem_from(meta["grid_problem"], arrays["grid_risk_per_h"], geometry)
            grid = GridPathState(gp, np.array(arrays["rc"]), np.array(arrays["cells"], dtype=np.int64),
                                 float(meta["k"]))
            return RepairState("borderland", meta["planner"], meta["params"], problem, geometry, wps,
                               grid=grid, seed=int(meta["seed"]))
        if not with_tree:
            return RepairState("tree", meta["planner"], meta["params"], problem, geometry, wps, tree=None,
                               seed=int(meta["seed"]))
        try:
            tree = pickle.loads((d / "tree.pkl").read_bytes())
        except FileNotFoundError:
            raise StateMissing(f"plan {self.plan_id} revision {revision} has no tree") from None
        return RepairState("tree", meta["planner"], meta["params"], problem, geometry, wps, tree=tree,
                           seed=int(meta["seed"]))

    def has_state(self, revision: str | int) -> bool:
        return (self.dir / "state" / _rev(revision) / "meta.json").is_file()
