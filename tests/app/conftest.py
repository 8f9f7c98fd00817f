"""Store URLs for the app tests: SQLite always, PostgreSQL when CLOUDNAV_TEST_POSTGRES_URL is set."""

import os
import uuid

import pytest
from sqlalchemy import create_engine, text

PG_URL = os.environ.get("CLOUDNAV_TEST_POSTGRES_URL")


def _pg_database():
    """A fresh database on the PostgreSQL server, dropped afterwards."""
    name = f"cloudnav_test_{uuid.uuid4().hex[:10]}"
    admin = create_engine(PG_URL, isolation_level="AUTOCOMMIT")
    with admin.connect() as c:
        c.execute(text(f'CREATE DATABASE "{name}"'))
    base = PG_URL.rsplit("/", 1)[0]
    return f"{base}/{name}", lambda: _drop(admin, name)


def _drop(admin, name):
    with admin.connect() as c:
        c.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
    admin.dispose()


BACKENDS = [
    "sqlite",
    pytest.param(
        "postgres", marks=pytest.mark.skipif(not PG_URL, reason="CLOUDNAV_TEST_POSTGRES_URL not set")
    ),
]


@pytest.fixture(params=BACKENDS)
def store_url(request, tmp_path):
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'store.sqlite3'}"
    else:
        url, drop = _pg_database()
        yield url
        drop()
