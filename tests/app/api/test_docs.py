"""/docs works offline: Swagger UI's assets come from this server, and they answer."""

from __future__ import annotations

import re
from html.parser import HTMLParser

from fastapi.testclient import TestClient


class _Refs(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.urls: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for name, value in attrs:
            if name in ("src", "href") and value:
                self.urls.append(value)


def test_docs_load_nothing_from_another_host(client: TestClient):
    r = client.get("/docs")
    assert r.status_code == 200 and "text/html" in r.headers["content-type"]
    html = r.text
    assert "<script>" not in html and "/static/swagger-init.js" in html  # no inline script (the CSP)
    external = re.findall(r"(?:https?:)?//[^\s\"'<>]+", html)
    assert not external, external
    refs = _Refs()
    refs.feed(html)
    assert {u.rsplit("/", 1)[-1] for u in refs.urls} >= {"swagger-ui-bundle.js", "swagger-ui.css"}
    for url in refs.urls:
        assert url.startswith("/"), url
        asset = client.get(url)
        assert asset.status_code == 200 and asset.content, url
    assert client.get("/openapi.json").status_code == 200
    assert client.get("/redoc").status_code == 404


def test_the_vendored_assets_carry_their_licence_and_version():
    from app.resources import web_dir

    folder = web_dir() / "static" / "vendor" / "swagger-ui"
    assert "Apache License" in (folder / "LICENSE").read_text()
    assert "swagger-ui-dist" in (folder / "README.md").read_text()
