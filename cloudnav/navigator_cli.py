"""``cloudnav navigator``: the cloud's navigation manager for ground robots (thesis Ch. 7).

Connects to the cloud's Zenoh router as a client, listens to every robot's scan, control state and goals
(``cloudnav/v1/robot/*/{scan,control,nav}``), runs the dynamic trajectory planner at ``--rate`` Hz and
streams each robot its path (``cloudnav/v1/robot/{id}/path``). Runs until SIGINT/SIGTERM.
"""

from __future__ import annotations

import argparse
import logging
import signal
import threading
from pathlib import Path
from typing import Any


def cmd_navigator(args: argparse.Namespace) -> int:
    import numpy as np

    from app.navigation.crowd.planner import DynamicPlannerParams
    from app.navigator.robots.core import NavigatorParams
    from app.navigator.robots.service import NavigatorService
    from app.settings import Settings

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    cloud = Settings()
    settings = cloud.robots
    endpoint = args.cloud or cloud.zenoh.listen
    rate = args.rate if args.rate is not None else settings.navigator_rate_hz
    maps_dir = Path(args.maps_dir) if args.maps_dir else settings.resolved_maps_dir()
    if maps_dir is not None and not maps_dir.is_dir():
        print(f"cloudnav: error: --maps-dir {maps_dir} is not a folder", flush=True)
        return 2
    try:
        params = NavigatorParams(loop_rate_hz=rate, scan_timeout_s=settings.navigator_scan_timeout_s,
                                 planner=DynamicPlannerParams(robot_radius_m=args.robot_radius))
    except Exception as exc:
        print(f"cloudnav: error: {exc}", flush=True)
        return 2
    seed = args.seed if args.seed is not None else settings.navigator_seed
    config = None
    if endpoint.startswith("tls/"):  # the cloud's own certificate, from the fleet CA beside the store
        from app.fleet.acl import cloud_client_config
        from app.fleet.pki import Pki

        pki = Pki(cloud.data_dir / "pki")
        config = lambda: cloud_client_config(endpoint, pki)  # noqa: E731
    svc = NavigatorService(endpoint, maps_dir, params, np.random.default_rng(seed), config=config)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    svc.start()
    print(f"navigator: {endpoint}, {rate:g} Hz, maps {maps_dir}", flush=True)
    try:
        while not stop.wait(10.0):
            st = svc.status()
            logging.getLogger("cloudnav.navigator").info(
                "loops %d, overruns %d, loop %.1f ms mean / %.1f ms max, robots %s", st["loops"],
                st["overruns"], st["loop_time_ms_mean"] or 0.0, st["loop_time_ms_max"] or 0.0,
                [(r["robot_id"], r["status"], r["last_action"]) for r in st["robots"]])
    finally:
        svc.stop()
    return 0


def register(sub: Any) -> None:
    """Add ``navigator`` to the ``cloudnav`` subcommands."""
    p = sub.add_parser("navigator", help="run the cloud's robot navigation manager (dynamic planner loop)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cloud", default=None, help="Zenoh router endpoint (default $CLOUDNAV_ZENOH_LISTEN)")
    p.add_argument("--rate", type=float, default=None, help="planner loop rate, Hz (>= 2; default 5)")
    p.add_argument("--maps-dir", default=None,
                   help="folder of map_server maps (default $CLOUDNAV_MAPS_DIR or the carried data/maps)")
    p.add_argument("--robot-radius", type=float, default=0.3, help="robot radius, m (default 0.3)")
    p.add_argument("--seed", type=int, default=None, help="seed of the planners' randomness")
    p.set_defaults(func=cmd_navigator)
