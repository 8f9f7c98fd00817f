"""Demo risk maps submitted when ``cloudnav up`` starts, so a new user sees real maps at once.

Central Helsinki (OSM buildings: obstacles, sheltering, population estimated from the buildings) and
central Milan (ISTAT 2021 census population), each for the DJI Phantom 4 and the ADPM EVO at 50 m.
Submitting is idempotent (the job id is the hash of the request): a restart finds them stored.
"""

from __future__ import annotations

import threading
from typing import Any

from app.navigator.maps.formats.demo import HELSINKI_BBOX, MILAN_BBOX

__all__ = ["DEMO_AIRCRAFT", "demo_requests", "submit_demo_maps", "submit_demo_maps_in_background"]

DEMO_AIRCRAFT = ("phantom4", "evo")


def demo_requests(altitude_m: float = 50.0) -> list[dict[str, Any]]:
    """The four demo requests (bodies of ``POST /api/v1/riskmaps``)."""
    helsinki = {
        "area": {"bbox": list(HELSINKI_BBOX)},
        "cell_size_m": 10.0,
        "sources": {
            "population": {"kind": "osm_buildings", "hour": 10.0},
            "buildings": {"kind": "osm", "dataset": "helsinki_osm"},
            "no_fly": [{"kind": "demo", "dataset": "helsinki_demo_zones"}],
            "coverage": {"kind": "antennas", "spacing_m": 600.0},
        },
    }
    milan = {
        "area": {"bbox": list(MILAN_BBOX)},
        "cell_size_m": 10.0,
        "sources": {
            "population": {"kind": "census", "dataset": "milan_istat2021"},
            "buildings": {"kind": "none", "sheltering": 2.5},
            "no_fly": [{"kind": "demo", "dataset": "milan_demo_zones"}],
            "coverage": {"kind": "antennas", "spacing_m": 1200.0},
        },
    }
    out = []
    for city, base in (("Helsinki", helsinki), ("Milan", milan)):
        for ac in DEMO_AIRCRAFT:
            out.append(
                {
                    **base,
                    "aircraft": ac,
                    "altitude_m": {"mean": altitude_m, "std": 5.0},
                    "params": {"n_samples": 100_000, "seed": 0},
                    "label": f"demo: central {city}, {ac}, {altitude_m:g} m",
                }
            )
    return out


def submit_demo_maps(base_url: str, token: str, timeout_s: float = 30.0) -> list[str]:
    """Submit the demo maps to a running API; returns the job ids (stored ones come back at once)."""
    import httpx

    ids = []
    with httpx.Client(
        base_url=base_url, headers={"Authorization": f"Bearer {token}"}, timeout=timeout_s
    ) as c:
        for body in demo_requests():
            r = c.post("/api/v1/riskmaps", json=body)
            r.raise_for_status()
            ids.append(r.json()["id"])
    return ids


def submit_demo_maps_in_background(base_url: str, token: str) -> threading.Thread:
    """:func:`submit_demo_maps` in a daemon thread (``cloudnav up`` goes on starting the fleet);
    prints where to see them, or why they could not be submitted."""

    def run() -> None:
        try:
            ids = submit_demo_maps(base_url, token)
        except Exception as exc:
            print(f"cloudnav: warning: demo risk maps not submitted: {exc}", flush=True)
            return
        print(f"  demo risk maps ({len(ids)}): {base_url}/riskmap/#token={token}", flush=True)

    t = threading.Thread(target=run, name="demo-riskmaps", daemon=True)
    t.start()
    return t
