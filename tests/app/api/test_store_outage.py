"""A store (database) that cannot be reached is a quick 503 ``store_unavailable`` with ``Retry-After``, in the
one error body — never a 500. (With a real PostgreSQL restarted under load:
``tests/integration/test_postgres_restart.py``.)"""

from __future__ import annotations

from fastapi.testclient import TestClient
from sqlalchemy.exc import OperationalError

from app.api.deps import get_store
from app.api.main import create_app
from tests.app.api.conftest import bearer, offline_settings


def test_an_unreachable_store_is_a_503_with_retry_after(tmp_path) -> None:
    app = create_app(offline_settings(tmp_path))

    def down() -> None:
        raise OperationalError("SELECT 1", {}, Exception("connection refused"))

    with TestClient(app) as c:
        app.dependency_overrides[get_store] = down
        r = c.get("/api/v1/tokens", headers=bearer())
    assert r.status_code == 503, r.text
    assert r.headers["Retry-After"] == "2"
    assert r.json() == {"error": {"code": "store_unavailable", "field": None,
                                  "reason": "the store (database) cannot be reached",
                                  "message": "the store (database) cannot be reached; try again in 2 s"}}
