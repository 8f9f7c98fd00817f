"""The API in-process for the tests of the HTTP layer: the real app and lifespan on a temporary SQLite
store, Zenoh off (no bus: commands and goals cannot reach anyone), an operator and a viewer token."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from app.api.auth import Role, issue_token
from app.api.main import create_app
from app.settings import RedisSettings, Settings, ZenohSettings

OPERATOR = "cn_api-test-operator-0123456789"


def offline_settings(tmp_path) -> Settings:
    return Settings(
        data_dir=tmp_path,
        zenoh=ZenohSettings(enabled=False),
        redis=RedisSettings(url="redis://127.0.0.1:1/0"),  # nothing is sent to a worker here
        bootstrap_token=OPERATOR,
    )


@pytest.fixture
def app(tmp_path):
    return create_app(offline_settings(tmp_path))


@pytest.fixture
def client(app):
    with TestClient(app) as c:
        c.viewer = issue_token(app.state.store, "test viewer", Role.VIEWER)[0]
        yield c


def bearer(token: str = OPERATOR) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}
