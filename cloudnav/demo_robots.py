"""Demo errands for the simulated robots of ``cloudnav up``: each robot is sent, through the API, from one
office pose to the next (the navigator plans and keeps the path, the robot drives it with PF-MPEPC among the
simulated people), so a new user sees the robots at work at once. Stops with the process.

The demo loops (these errands and :mod:`cloudnav.demo_missions`) are automatic clients: ``cloudnav up`` gives
them a ``service`` token of their own (:func:`automatic_token`), so an operator's stop, goal or command holds
the robot or drone and the API refuses their requests (409 ``operator_hold``) until the operator releases it;
they then wait and try again, logging the pause once."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Sequence

log = logging.getLogger(__name__)

#: the name of the demo loops' token (``cloudnav up`` revokes the previous run's before issuing a new one)
AUTOMATIC_TOKEN_NAME = "demo errands and missions (automatic)"
#: seconds between tries while an operator holds the robot or drone
HELD_RETRY_S = 10.0


def automatic_token(base_url: str, operator_token: str, timeout_s: float = 10.0) -> str:
    """Issue the demo loops' ``service`` token through the API (revoking the previous run's): they are
    automatic clients, refused while an operator holds their robot or drone. Raises ``httpx.HTTPError``."""
    import httpx

    with httpx.Client(base_url=base_url, headers={"Authorization": f"Bearer {operator_token}"},
                      timeout=timeout_s) as http:
        old = http.get("/api/v1/tokens")
        old.raise_for_status()
        for t in old.json():
            if t["name"] == AUTOMATIC_TOKEN_NAME and not t["revoked"]:
                http.delete(f"/api/v1/tokens/{t['token_id']}").raise_for_status()
        r = http.post("/api/v1/tokens", json={"name": AUTOMATIC_TOKEN_NAME, "role": "service"})
        r.raise_for_status()
        return str(r.json()["token"])


def held_by_operator(r: object) -> str | None:
    """The API's message when a response is the 409 ``operator_hold`` refusal, else None."""
    if getattr(r, "status_code", None) != 409:
        return None
    try:
        err = r.json().get("error") or {}  # type: ignore[attr-defined]
    except ValueError:
        return None
    return str(err.get("message", "")) if err.get("code") == "operator_hold" else None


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
    held = False
    with httpx.Client(base_url=base_url, headers=headers, timeout=5.0) as http:
        while not stop.is_set():
            x, y = goals[k % len(goals)]
            try:
                r = http.post(f"/api/v1/robots/{robot_id}/goal", json={"x_m": x, "y_m": y})
            except httpx.HTTPError as exc:
                log.debug("demo errand for %s: %s", robot_id, exc)
                stop.wait(3.0)
                continue
            why = held_by_operator(r)
            if why is not None:  # an operator has the robot: wait for the release, say so once
                if not held:
                    log.info("demo errands of %s paused: %s", robot_id, why)
                    held = True
                stop.wait(HELD_RETRY_S)
                continue
            if held and r.status_code == 202:
                log.info("demo errands of %s resumed: the operator released it", robot_id)
                held = False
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
