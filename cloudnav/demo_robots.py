"""The automatic clients and the service pages of ``cloudnav up``.

The demo loops (:mod:`cloudnav.demo_missions`, and these robot errands, which ``cloudnav up`` no longer
runs on the office robots: they are the Courier's, and an errand would fight the Courier Service Manager)
are automatic clients: ``cloudnav up`` gives them a ``service`` token of their own (:func:`automatic_token`),
so an operator's stop, goal or command holds the robot or drone and the API refuses their requests (409
``operator_hold``) until the operator releases it; they then wait and try again, logging the pause once.

:func:`service_pages` issues the tokens of the Courier and Virgil pages (kiosk, a receiver's phone, each
robot's tablet, the Virgil guide and wide screen; the previous run's revoked) and :func:`page_lines` writes
the lines ``cloudnav up`` prints, one per page with its token in the address's fragment."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

log = logging.getLogger(__name__)

#: the name of the demo loops' token (``cloudnav up`` revokes the previous run's before issuing a new one)
AUTOMATIC_TOKEN_NAME = "demo errands and missions (automatic)"
#: seconds between tries while an operator holds the robot or drone
HELD_RETRY_S = 10.0


def issue_tokens(base_url: str, operator_token: str, wanted: Mapping[str, str], timeout_s: float = 10.0
                 ) -> dict[str, str]:
    """Issue one token per ``name -> role`` of ``wanted`` through the API, revoking the tokens of those names
    not yet revoked (the previous run's); the secrets by name. Raises ``httpx.HTTPError``."""
    import httpx

    with httpx.Client(base_url=base_url, headers={"Authorization": f"Bearer {operator_token}"},
                      timeout=timeout_s) as http:
        old = http.get("/api/v1/tokens")
        old.raise_for_status()
        for t in old.json():
            if t["name"] in wanted and not t["revoked"]:
                http.delete(f"/api/v1/tokens/{t['token_id']}").raise_for_status()
        out = {}
        for name, role in wanted.items():
            r = http.post("/api/v1/tokens", json={"name": name, "role": role})
            r.raise_for_status()
            out[name] = str(r.json()["token"])
        return out


def automatic_token(base_url: str, operator_token: str, timeout_s: float = 10.0) -> str:
    """Issue the demo loops' ``service`` token through the API (revoking the previous run's): they are
    automatic clients, refused while an operator holds their robot or drone. Raises ``httpx.HTTPError``."""
    return issue_tokens(base_url, operator_token, {AUTOMATIC_TOKEN_NAME: "service"}, timeout_s)[
        AUTOMATIC_TOKEN_NAME]


#: the names of the page tokens ``cloudnav up`` issues (the receivers' and tablets' are the device names the
#: Courier API binds: ``courier-receiver:<person id>``, ``courier-tablet:<robot id>``)
KIOSK_TOKEN_NAME = "courier-kiosk (cloudnav up)"
GUIDE_TOKEN_NAME = "virgil-guide (cloudnav up)"
SCREEN_TOKEN_NAME = "virgil-screen (cloudnav up)"


@dataclass(frozen=True)
class ServicePages:
    """What the Courier and Virgil pages of one ``cloudnav up`` are for: the Courier robots (one tablet
    each), the directory's person whose receiver app is printed (None: none), the Virgil robot (None:
    none)."""

    courier_robot_ids: tuple[str, ...] = ()
    receiver_id: str | None = None
    receiver_name: str = ""
    virgil_robot_id: str | None = None

    def tokens_wanted(self) -> dict[str, str]:
        """Token name -> role, one per page (the guide is the person in charge of the robot: operator)."""
        from app.api.routes.courier import RECEIVER_PREFIX, TABLET_PREFIX

        wanted = {KIOSK_TOKEN_NAME: "service"}
        if self.receiver_id is not None:
            wanted[RECEIVER_PREFIX + self.receiver_id] = "service"
        for rid in self.courier_robot_ids:
            wanted[TABLET_PREFIX + rid] = "service"
        if self.virgil_robot_id is not None:
            wanted[GUIDE_TOKEN_NAME] = "operator"
            wanted[SCREEN_TOKEN_NAME] = "service"
        return wanted


def page_lines(base_url: str, pages: ServicePages, secrets: Mapping[str, str]) -> list[str]:
    """One line per page, its token (``secrets``: by name, as :func:`issue_tokens` returns them) in the
    address's fragment, after the page's own parameters.

    >>> page_lines("http://h", ServicePages(), {KIOSK_TOKEN_NAME: "cn_k"})   # degenerate: no robot, no person
    ['  courier kiosk:    http://h/courier/kiosk/#token=cn_k  (the reception: register a visitor)']
    """
    from urllib.parse import quote

    from app.api.routes.courier import RECEIVER_PREFIX, TABLET_PREFIX

    def url(page: str, token_name: str, **params: str) -> str:
        pairs = (*params.items(), ("token", secrets[token_name]))
        frag = "&".join(f"{k}={quote(v, safe='')}" for k, v in pairs)
        return f"{base_url}/{page}/#{frag}"

    out = [f"  courier kiosk:    {url('courier/kiosk', KIOSK_TOKEN_NAME)}"
           "  (the reception: register a visitor)"]
    pid = pages.receiver_id
    if pid is not None:
        who = f"{pages.receiver_name} ({pid})" if pages.receiver_name else pid
        out.append(f"  courier receiver: {url('courier/receiver', RECEIVER_PREFIX + pid, receiver=pid)}"
                   f"  (the phone of {who}: accept or decline)")
    for rid in pages.courier_robot_ids:
        out.append(f"  courier tablet:   {url('courier/tablet', TABLET_PREFIX + rid, robot=rid)}"
                   f"  (on {rid}: Start, Pause, Resume, Home)")
    if pages.virgil_robot_id is not None:
        vid = pages.virgil_robot_id
        out.append(f"  virgil guide:     {url('virgil/guide', GUIDE_TOKEN_NAME, robot=vid)}"
                   f"  (drive {vid} in the museum: an operator token)")
        out.append(f"  virgil screen:    {url('virgil/screen', SCREEN_TOKEN_NAME, robot=vid)}"
                   f"  (the wide screen: {vid}'s camera and the guide's items)")
    return out


def service_pages(base_url: str, operator_token: str, pages: ServicePages, timeout_s: float = 10.0
                  ) -> list[str]:
    """Issue the pages' tokens through the API (the previous run's revoked) and return the lines to print.
    Raises ``httpx.HTTPError``."""
    secrets = issue_tokens(base_url, operator_token, pages.tokens_wanted(), timeout_s)
    return page_lines(base_url, pages, secrets)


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
