"""``cloudnav riskmap``: build a risk map from local files (or named datasets) to GeoTIFF/PNG/JSON.

The same validation and the same computation as the service (``POST /api/v1/riskmaps``): a request
built from the options (or read with ``--request`` as the API's JSON body) goes through
:func:`app.navigator.maps.schema.validate_request` (local paths allowed) and
:func:`app.navigator.maps.build.compute_map`; the files are those of a stored map version.

Examples::

    cloudnav riskmap --bbox 9.18,45.46,9.20,45.47 --aircraft phantom4 \\
        --population census:data/population/milan_istat2021_500m.geojson --out milan-p4
    cloudnav riskmap --bbox 24.94,60.165,24.95,60.172 --aircraft evo --buildings osm:helsinki_osm \\
        --population osm --demo-zones helsinki --out helsinki-evo
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from app.settings import Settings
from cloudnav.cli import CliError

__all__ = ["build_request", "cmd_riskmap", "register"]


def _floats(text: str, n: tuple[int, ...], what: str) -> list[float]:
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        raise CliError(f"{what} must be comma-separated numbers, got {text!r}") from None
    if len(v) not in n:
        raise CliError(f"{what} must be {' or '.join(map(str, n))} comma-separated numbers, got {text!r}")
    return v


def _dataset_or_path(value: str) -> dict[str, str]:
    from app.navigator.maps.schema import DATASETS

    return {"dataset": value} if value in DATASETS else {"path": str(Path(value).expanduser().resolve())}


def _population(text: str, hour: float | None) -> dict[str, Any]:
    kind, _, arg = text.partition(":")
    out: dict[str, Any]
    if kind == "uniform":
        out = {"kind": "uniform", "density_ppl_per_m2": _floats(arg, (1,), "--population uniform:")[0]}
    elif kind == "census":
        out = {"kind": "census", **_dataset_or_path(arg or "milan_istat2021")}
    elif kind == "raster":
        if not arg:
            raise CliError("--population raster: needs a GeoTIFF path or dataset")
        out = {"kind": "raster", **_dataset_or_path(arg)}
    elif kind == "osm":
        out = {"kind": "osm_buildings", **(_dataset_or_path(arg) if arg else {})}
    else:
        raise CliError(
            f"--population must be uniform:D, census:FILE, raster:FILE or osm[:FILE], got {text!r}"
        )
    if hour is not None:
        out["hour"] = hour
    return out


def build_request(args: argparse.Namespace) -> dict[str, Any]:
    """The API request body the options describe."""
    if args.request:
        try:
            body: dict[str, Any] = json.loads(Path(args.request).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise CliError(f"--request {args.request}: {exc}") from None
        return body
    if (args.bbox is None) == (args.polygon is None):
        raise CliError("give exactly one of --bbox or --polygon (or --request)")
    if args.bbox is not None:
        area: dict[str, Any] = {"bbox": _floats(args.bbox, (4,), "--bbox")}
    else:
        try:
            area = {"polygon": json.loads(Path(args.polygon).read_text(encoding="utf-8"))}
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise CliError(f"--polygon {args.polygon}: {exc}") from None
    aircraft: Any = args.aircraft
    if args.aircraft.endswith(".json"):
        try:
            aircraft = json.loads(Path(args.aircraft).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise CliError(f"--aircraft {args.aircraft}: {exc}") from None
    alt = _floats(args.altitude, (1, 2), "--altitude")
    wind = _floats(args.wind, (1, 2), "--wind")
    wdir = _floats(args.wind_dir, (1, 2), "--wind-dir")
    buildings: dict[str, Any] = {"kind": "none", "sheltering": args.sheltering}
    if args.buildings:
        kind, _, arg = args.buildings.partition(":")
        if kind != "osm" or not arg:
            raise CliError(f"--buildings must be osm:FILE_OR_DATASET, got {args.buildings!r}")
        buildings = {"kind": "osm", **_dataset_or_path(arg)}
    zones: list[dict[str, Any]] = []
    for f in args.zones_geojson or []:
        zones.append({"kind": "geojson", "path": str(Path(f).expanduser().resolve())})
    for f in args.ed269 or []:
        zones.append({"kind": "ed269", **_dataset_or_path(f)})
    for city in args.demo_zones or []:
        zones.append({"kind": "demo", "dataset": f"{city}_demo_zones"})
    kind, _, arg = args.coverage_model.partition(":")
    if kind == "uniform":
        coverage: dict[str, Any] = {
            "kind": "uniform",
            "value": _floats(arg or "10", (1,), "--coverage-model")[0],
        }
    elif kind == "antennas":
        coverage = {"kind": "antennas", "spacing_m": _floats(arg or "1200", (1,), "--coverage-model")[0]}
    else:
        raise CliError(
            f"--coverage-model must be antennas[:SPACING_M] or uniform[:C], got {args.coverage_model!r}"
        )
    return {
        "area": area,
        "cell_size_m": args.cell_size,
        "aircraft": aircraft,
        "altitude_m": {"mean": alt[0], "std": alt[1] if len(alt) > 1 else 0.0},
        "wind": {
            "speed_mps": {"mean": wind[0], "std": wind[1] if len(wind) > 1 else 0.0},
            "direction_rad": {"mean": wdir[0], "std": wdir[1] if len(wdir) > 1 else 0.0},
        },
        "required_coverage": args.required_coverage,
        "sources": {
            "population": _population(args.population, args.hour),
            "buildings": buildings,
            "no_fly": zones,
            "coverage": coverage,
        },
        "params": {"n_samples": args.samples, "seed": args.seed},
        "label": args.label or "",
    }


def cmd_riskmap(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from app.navigator.maps.build import compute_map
    from app.navigator.maps.exceptions import InvalidJobRequest
    from app.navigator.maps.repository import write_version_files
    from app.navigator.maps.schema import validate_request
    from app.riskmap import MapInputError, PhysicsInputError

    settings = Settings()
    data_dir = Path(args.data).expanduser() if args.data else settings.resolved_datasets_dir()
    body = build_request(args)
    out = Path(args.out)
    try:
        spec = validate_request(body, settings.riskmap.limits(), data_dir=data_dir, allow_paths=True)
        if spec.base_version is not None:
            raise InvalidJobRequest("base_version", "is for the service; the CLI builds one version")
        fmt = "{desc}: {percentage:3.0f}%|{bar}| [{elapsed}<{remaining}{postfix}]"
        with tqdm(total=100, desc="risk map", bar_format=fmt, file=sys.stderr, disable=args.quiet) as bar:
            state = {"pct": 0.0}

            def progress(pct: float, phase: str) -> None:
                bar.set_postfix_str(phase[:40])
                step = max(0.0, pct - state["pct"])
                state["pct"] += step
                bar.update(step)

            stored = compute_map(spec, data_dir, progress)
            progress(97.0, "writing")
            meta = write_version_files(out, stored)
            progress(100.0, "done")
    except (InvalidJobRequest, MapInputError, PhysicsInputError) as exc:
        raise CliError(f"{exc.field}: {exc.reason}") from None
    except OSError as exc:
        raise CliError(str(exc)) from None
    tot = meta["stats"]["bands"]["total"]
    g = spec.geometry
    print(f"version {spec.key}: {g.rows} x {g.cols} cells of {g.cell_size_m:g} m")
    print(
        f"  total risk [1/h]: min {tot['min']:.3g}  max {tot['max']:.3g}  mean {tot['mean']:.3g};"
        f" {100 * tot['share_above_elos']:.1f}% of allowed cells above the ELOS;"
        f" forbidden {100 * meta['stats']['forbidden_share']:.1f}%"
    )
    for name in ("raster.tif", "layers.tif", "preview.png", "stats.json", "meta.json"):
        print(f"  {out / name}")
    return 0


def register(sub: Any) -> None:
    """Add ``riskmap`` to the ``cloudnav`` subcommands."""
    p = sub.add_parser(
        "riskmap",
        help="build a risk map from layer files to GeoTIFF/PNG/JSON",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--out", required=True, help="output folder (raster.tif, layers.tif, preview.png, stats.json)"
    )
    p.add_argument(
        "--request", help="a JSON request (the body of POST /api/v1/riskmaps) instead of the options"
    )
    p.add_argument("--bbox", help="min_lon,min_lat,max_lon,max_lat (WGS84)")
    p.add_argument("--polygon", help="GeoJSON file with the area polygon (any CRS in its crs member)")
    p.add_argument("--cell-size", type=float, default=10.0, help="cell side [m] (default 10)")
    p.add_argument(
        "--aircraft",
        default="phantom4",
        help="Table 3.2 id (talon, phantom4, inspire, disco, "
        "mavic, bebop, evo) or a JSON file of a user aircraft",
    )
    p.add_argument("--altitude", default="50,5", help="flight altitude mean[,std] [m] (default 50,5)")
    p.add_argument("--wind", default="5,1", help="wind speed mean[,std] [m/s] (default 5,1)")
    p.add_argument("--wind-dir", default="-0.52", help="direction the wind blows to, NED [rad] mean[,std]")
    p.add_argument("--required-coverage", type=float, default=4.0, help="c* of (3.16), 0-10 (default 4)")
    p.add_argument(
        "--population",
        default="uniform:0",
        help="uniform:D | census:FILE_OR_DATASET | raster:FILE | osm[:FILE] (dasymetric from buildings)",
    )
    p.add_argument("--hour", type=float, default=None, help="local hour of day for the population")
    p.add_argument(
        "--buildings",
        default=None,
        help="osm:FILE_OR_DATASET (.osm.pbf or GeoJSON folder): obstacles and sheltering; default none",
    )
    p.add_argument("--sheltering", type=float, default=2.5, help="uniform sheltering without buildings")
    p.add_argument("--zones-geojson", action="append", help="GeoJSON no-fly zones (repeatable)")
    p.add_argument("--ed269", action="append", help="ED-269 zone file (repeatable)")
    p.add_argument(
        "--demo-zones", action="append", choices=["helsinki", "milan"], help="fictitious demo zones"
    )
    p.add_argument("--coverage-model", default="antennas", help="antennas[:SPACING_M] | uniform[:C]")
    p.add_argument("--samples", type=int, default=100_000, help="Monte Carlo samples per event")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--label", default="")
    p.add_argument("--data", default=None,
                   help="folder of the named datasets (default $CLOUDNAV_DATASETS_DIR or the carried data/)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_riskmap)
