"""Demo errands for the simulated robots of ``cloudnav up``: each robot is sent, through the API, from one
office pose to the next (the navigator plans and keeps the path, the robot drives it with PF-MPEPC among the
simulated people), so a new user sees the robots at work at once. Stops with the process."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Sequence

log = logging.getLogger(__name__)

# free poses in the corridor and rooms of the G4S office map (map frame, metres)
OFFICE_ERRANDS: tuple[tuple[float, float], ...] = ((-1.1, 7.3), (4.3, 4.6), (7.4, 7.3))


def run_errands(
    base_url: str,
    token: str,
    robot_id: str,
    goals: Sequence[tuple[float, float]] = OFFICE_ERRANDS,
    stop: threading.Event | None = None,
    per_goal_timeout_s: float = 120.0,
    first: int = 1,
) -> None:
    """Send ``robot_id`` to each goal in turn, forever (until ``stop``): next goal when the path is reached,
    reported impossible, or after ``per_goal_timeout_s``. Every request has a timeout; errors are logged."""
    import httpx

    stop = stop or threading.Event()
    headers = {"Authorization": f"Bearer {token}"}
    k = first  # the index of the first goal (a robot starting at goal i is sent to i + 1)
    with httpx.Client(base_url=base_url, headers=headers, timeout=5.0) as http:
        while not stop.is_set():
            x, y = goals[k % len(goals)]
            try:
                r = http.post(f"/api/v1/robots/{robot_id}/goal", json={"x_m": x, "y_m": y})
            except httpx.HTTPError as exc:
                log.debug("demo errand for %s: %s", robot_id, exc)
                stop.wait(3.0)
                continue
            if r.status_code != 202:  # not connected yet, or no map known yet
                stop.wait(3.0)
                continue
            sent = time.monotonic()
            while not stop.wait(2.0):
                try:
                    path = http.get(f"/api/v1/robots/{robot_id}/nav").json().get("path") or {}
                except (httpx.HTTPError, ValueError):
                    continue
                done = path.get("status") in ("reached", "no_path") and time.monotonic() - sent > 5.0
                if done or time.monotonic() - sent > per_goal_timeout_s:
                    break
            k += 1


def start_errands_in_background(base_url: str, token: str, robot_ids: Sequence[str]) -> threading.Event:
    """One daemon thread per robot; returns the event that stops them."""
    stop = threading.Event()
    for j, rid in enumerate(robot_ids):
        threading.Thread(
            target=run_errands,
            args=(base_url, token, rid),
            kwargs={"stop": stop, "first": j + 1},
            name=f"errands-{rid}",
            daemon=True,
        ).start()
    return stop
