"""``cloudnav up`` prints one line per Courier / Virgil page, each with a token of its own in the
fragment: the kiosk's and the wide screen's ``service`` tokens, the receiver's and each tablet's ``service``
tokens named as the Courier API binds devices (``courier-receiver:<person id>``,
``courier-tablet:<robot id>``), the guide's operator token; the next run revokes the previous run's."""

from __future__ import annotations

import re

import httpx

from cloudnav import demo_robots
from cloudnav.demo_robots import ServicePages, page_lines

PAGES = ServicePages(("robot-1", "robot-2"), "ada-lindqvist", "Ada Lindqvist", "virgil-1")


def test_page_lines_put_each_pages_parameters_and_token_in_the_fragment():
    secrets = {name: f"cn_{i}" for i, name in enumerate(PAGES.tokens_wanted())}
    assert PAGES.tokens_wanted() == {
        demo_robots.KIOSK_TOKEN_NAME: "service", "courier-receiver:ada-lindqvist": "service",
        "courier-tablet:robot-1": "service", "courier-tablet:robot-2": "service",
        demo_robots.GUIDE_TOKEN_NAME: "operator", demo_robots.SCREEN_TOKEN_NAME: "service"}
    urls = [re.search(r"http\S+", line).group(0) for line in page_lines("http://h:1", PAGES, secrets)]
    assert urls == [
        "http://h:1/courier/kiosk/#token=cn_0",
        "http://h:1/courier/receiver/#receiver=ada-lindqvist&token=cn_1",
        "http://h:1/courier/tablet/#robot=robot-1&token=cn_2",
        "http://h:1/courier/tablet/#robot=robot-2&token=cn_3",
        "http://h:1/virgil/guide/#robot=virgil-1&token=cn_4",
        "http://h:1/virgil/screen/#robot=virgil-1&token=cn_5",
    ]
    # no robots, no person (cloudnav up --no-fleet with an empty directory): the kiosk only
    assert len(page_lines("http://h:1", ServicePages(), {demo_robots.KIOSK_TOKEN_NAME: "k"})) == 1


def test_service_pages_issue_the_tokens_through_the_api_and_revoke_the_previous_runs(tmp_path, monkeypatch):
    from fastapi.testclient import TestClient

    from app.api.main import create_app
    from tests.app.api.conftest import OPERATOR, bearer, offline_settings

    with TestClient(create_app(offline_settings(tmp_path))) as api:
        monkeypatch.setattr(httpx, "Client", lambda base_url, headers, timeout: TestClient(
            api.app, base_url=base_url, headers=headers))
        first = demo_robots.service_pages("http://testserver", OPERATOR, PAGES)
        second = demo_robots.service_pages("http://testserver", OPERATOR, PAGES)  # the next `cloudnav up`
        tokens = api.get("/api/v1/tokens", headers=bearer()).json()
        live = {t["name"]: t["role"] for t in tokens if not t["revoked"]}
        assert {n: r for n, r in live.items() if n in PAGES.tokens_wanted()} == PAGES.tokens_wanted()
        assert sum(t["revoked"] for t in tokens if t["name"] in PAGES.tokens_wanted()) == 6  # the first run's

        def secret(lines: list[str], page: str) -> str:
            return next(re.search(r"token=(\S+)", ln).group(1) for ln in lines if f"/{page}/" in ln)

        assert api.get("/api/v1/robots", headers=bearer(secret(first, "courier/kiosk"))).status_code == 401
        for page in ("courier/kiosk", "courier/receiver", "courier/tablet", "virgil/guide", "virgil/screen"):
            assert api.get("/api/v1/robots", headers=bearer(secret(second, page))).status_code == 200, page
        # the guide drives (operator), the screen only listens (service: a stop is refused)
        assert api.post("/api/v1/robots/rb-1/stop", headers=bearer(secret(second, "virgil/screen"))
                        ).status_code == 403
        assert api.post("/api/v1/robots/rb-1/stop", headers=bearer(secret(second, "virgil/guide"))
                        ).status_code != 403
