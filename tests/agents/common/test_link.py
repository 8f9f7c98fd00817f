"""The agent's Zenoh client config: its identity on a TLS bus, fast reconnection when the router re-opens."""

from __future__ import annotations

import json

import pytest

from agents.common import AgentIdentity, IdentityError, zenoh_client_config


def _identity(tmp_path) -> AgentIdentity:
    for name in ("ca.pem", "cert.pem", "key.pem"):
        (tmp_path / name).write_text("pem")
    return AgentIdentity.from_folder(tmp_path)


def test_a_tls_endpoint_needs_an_identity_and_presents_it(tmp_path):
    with pytest.raises(IdentityError, match="--identity"):
        zenoh_client_config("tls/127.0.0.1:7447")
    ident = _identity(tmp_path)
    conf = zenoh_client_config("tls/127.0.0.1:7447", ident)
    tls = json.loads(conf.get_json("transport/link/tls"))
    assert tls["enable_mtls"] is True
    assert tls["connect_certificate"] == str(tmp_path / "cert.pem")
    assert tls["connect_private_key"] == str(tmp_path / "key.pem")
    assert tls["root_ca_certificate"] == str(tmp_path / "ca.pem")
    assert json.loads(conf.get_json("connect/retry"))["period_init_ms"] == 100


def test_a_plain_endpoint_needs_none(tmp_path):
    conf = zenoh_client_config("tcp/127.0.0.1:7447")
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(conf.get_json("transport/link/tls"))["connect_certificate"] is None


def test_an_incomplete_identity_folder_is_named(tmp_path):
    (tmp_path / "cert.pem").write_text("pem")
    with pytest.raises(IdentityError, match=r"lacks ca\.pem, key\.pem"):
        AgentIdentity.from_folder(tmp_path)
