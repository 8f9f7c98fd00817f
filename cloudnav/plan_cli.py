"""``cloudnav plan``: plan a flight on local risk-map files, with the outputs of the service.

Input map: a risk-map GeoTIFF written by CloudNav (band ``total`` or the first band, geometry in the
``cloudnav_geometry`` tag), a stored version folder (``bands.npz`` + ``meta.json``), or a ``.npy`` grid with
``--geometry geometry.json`` (:meth:`MapGeometry.to_dict` fields). Outputs in ``--out``: ``path.geojson``,
``mission.plan`` (QGroundControl) and ``result.json`` (metrics, risk profile, everything the API returns).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

__all__ = ["cmd_plan", "load_map_file", "register"]


class _Progress:
    """Stage progress on stderr (``[2/4] planning with riskastar ... 0.31 s``)."""

    def __init__(self, stages: int, quiet: bool) -> None:
        self.n, self.i, self.quiet, self.t = stages, 0, quiet, time.perf_counter()

    def step(self, what: str) -> None:
        self.i += 1
        if not self.quiet:
            print(f"[{self.i}/{self.n}] {what} ({time.perf_counter() - self.t:.2f} s)", file=sys.stderr,
                  flush=True)


def _error(msg: str) -> Exception:
    from cloudnav.cli import CliError

    return CliError(msg)


def load_map_file(path: Path, geometry_json: Path | None) -> Any:
    """A :class:`~app.navigator.uav.maps.StoredRiskMap` from a GeoTIFF, a version folder or .npy+geometry."""
    from app.navigator.uav.maps import StoredRiskMap, read_local_map
    from app.riskmap.geometry import MapGeometry

    if not path.exists():
        raise _error(f"--map: {path} does not exist")
    if path.is_dir():
        if (path / "bands.npz").is_file() and (path / "meta.json").is_file():
            from app.navigator.maps.repository import RiskMapRepository

            try:
                return RiskMapRepository(path.parent).load(path.name)
            except (KeyError, ValueError) as e:
                raise _error(f"--map: {path} is not a complete risk-map version ({e})") from None
        raise _error(f"--map: folder {path} has no bands.npz + meta.json (a stored risk-map version)")
    suffix = path.suffix.lower()
    if suffix == ".npy":
        if geometry_json is None:
            raise _error("--map is a .npy grid: give its --geometry JSON (rows, cols, cell_size_m, anchor_*)")
        try:
            return read_local_map(path, geometry_json)
        except (ValueError, OSError) as e:
            raise _error(f"--map/--geometry: {e}") from None
    if suffix in (".tif", ".tiff"):
        import numpy as np
        import rasterio

        try:
            with rasterio.open(path) as ds:
                tags = ds.tags()
                names = list(ds.descriptions)
                band = names.index("total") + 1 if "total" in names else 1
                total = ds.read(band).astype(np.float64)
        except rasterio.errors.RasterioIOError as e:
            raise _error(f"--map: cannot read {path}: {e}") from None
        if geometry_json is not None:
            geo_d = json.loads(geometry_json.read_text())
            geo_d = geo_d.get("geometry", geo_d)
        elif "cloudnav_geometry" in tags:
            geo_d = json.loads(tags["cloudnav_geometry"])
        else:
            raise _error(f"--map: {path} has no cloudnav_geometry tag: give --geometry")
        geometry = MapGeometry(**{k: geo_d[k] for k in ("rows", "cols", "cell_size_m", "anchor_lat_deg",
                                                       "anchor_lon_deg")})
        if total.shape != geometry.shape:
            raise _error(f"--map: raster {total.shape} does not match the geometry {geometry.shape}")
        meta: dict[str, Any] = {}
        if "elos_per_h" in tags:
            try:
                meta["elos_per_h"] = float(tags["elos_per_h"])
            except ValueError:
                pass
        return StoredRiskMap(str(tags.get("version_id") or path.stem), geometry, total, {}, meta)
    raise _error(f"--map: {path.name}: expected a .tif, a .npy or a stored version folder")


class _OneMap:
    def __init__(self, stored: Any) -> None:
        self.stored = stored

    def load(self, version_id: str) -> Any:
        if version_id != self.stored.version_id:
            raise KeyError(version_id)
        return self.stored

    def exists(self, version_id: str) -> bool:
        return bool(version_id == self.stored.version_id)


def _latlon(text: str, what: str) -> dict[str, float]:
    from cloudnav.cli import _floats

    lat, lon = _floats(text, 2, what)
    return {"lat_deg": lat, "lon_deg": lon}


def _params(pairs: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for p in pairs:
        if "=" not in p:
            raise _error(f"--param must be NAME=VALUE, got {p!r}")
        k, v = p.split("=", 1)
        try:
            out[k] = json.loads(v)
        except ValueError:
            out[k] = v
    return out


def cmd_plan(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from app.navigation import default_registry
    from app.navigator.uav.exceptions import PlanRequestInvalid
    from app.navigator.uav.jobs import mission_plan_text
    from app.navigator.uav.requests import PlanCreate
    from app.navigator.uav.service import execute_plan, resolve_plan, result_public

    prog = _Progress(4, args.quiet)
    stored = load_map_file(Path(args.map), Path(args.geometry) if args.geometry else None)
    prog.step(f"loaded map {stored.version_id} ({stored.geometry.rows}x{stored.geometry.cols} cells of "
              f"{stored.geometry.cell_size_m:g} m)")
    try:
        req = PlanCreate(
            map_version=stored.version_id, start=_latlon(args.start, "--start"),  # type: ignore[arg-type]
            goal=_latlon(args.goal, "--goal"), planner=args.planner,  # type: ignore[arg-type]
            params=_params(args.param), altitude_m=args.altitude, cruise_speed_mps=args.speed,
            turn_radius_m=args.turn_radius, elos_per_h=args.elos, deadline_s=args.deadline, seed=args.seed,
        )
    except ValidationError as e:
        err = e.errors()[0]
        raise _error(f"{'.'.join(str(x) for x in err['loc'])}: {err['msg']}") from None
    registry = default_registry()
    try:
        resolved = resolve_plan(req, _OneMap(stored), registry, seed=args.seed or 0)
    except PlanRequestInvalid as e:
        raise _error(f"{e.field}: {e.message}") from None
    prog.step(f"planning with {req.planner} from cell {resolved.problem.start_cell} to "
              f"{resolved.problem.goal_cell}")
    outcome = execute_plan(resolved, registry)
    res = outcome.result
    prog.step(f"{res.status.value}: {res.message or 'path found'}")
    public = result_public(res, altitude_m=req.altitude_m, kind="offline",
                           elos_per_h=resolved.problem.elos_per_h, to_wgs84=resolved.problem.to_wgs84,
                           extra={"seed": resolved.seed if resolved.randomised else None,
                                  "start_cell": list(resolved.problem.start_cell),
                                  "goal_cell": list(resolved.problem.goal_cell)})
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "result.json").write_text(json.dumps(public, indent=2, allow_nan=False))
    (out / "path.geojson").write_text(json.dumps(public["path"], indent=2))
    text = mission_plan_text(res, req.altitude_m)
    if text is not None:
        (out / "mission.plan").write_text(text)
    prog.step(f"wrote {out}/result.json, path.geojson" + (", mission.plan" if text else ""))
    m = public["metrics"]
    summary = {"status": public["status"], "length_m": m["length_m"], "flight_time_s": m["flight_time_s"],
               "expected_casualties": m["expected_casualties"], "max_risk_per_h": m["max_risk_per_h"],
               "elos_compliant": m["elos_compliant"], "solve_time_s": m["solve_time_s"], "out": str(out)}
    print(json.dumps(summary))
    return 0 if res.ok else 1


def register(sub: Any) -> None:
    """Add ``plan`` to the ``cloudnav`` sub-commands (``cloudnav.cli.CLI_EXTENSIONS``)."""
    p = sub.add_parser("plan", help="plan a flight on a local risk map (GeoJSON, .plan, metrics JSON)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--map", required=True, help="risk-map GeoTIFF, stored version folder, or .npy grid")
    p.add_argument("--geometry", help="geometry JSON for a .npy grid (or to override a GeoTIFF's)")
    p.add_argument("--start", required=True, help="lat,lon (WGS84 degrees)")
    p.add_argument("--goal", required=True, help="lat,lon (WGS84 degrees)")
    p.add_argument("--planner", default="riskastar", help="riskastar (default), astar, rastar, riskrrtx, ...")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="planner parameter")
    p.add_argument("--altitude", type=float, default=50.0, help="mission altitude above take-off, m")
    p.add_argument("--speed", type=float, default=10.0, help="cruise speed, m/s")
    p.add_argument("--turn-radius", type=float, default=None, help="Dubins turn radius, m")
    p.add_argument("--elos", type=float, default=None, help="ELOS, casualties per flight hour")
    p.add_argument("--deadline", type=float, default=60.0, help="planner time budget, s")
    p.add_argument("--seed", type=int, default=None, help="seed of randomised planners")
    p.add_argument("--out", default="plan_out", help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=cmd_plan)
