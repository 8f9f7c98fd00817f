"""Zenoh's own TLS and access-control configuration for the cloud's router and the cloud's client sessions.

No layer of our own: the router listens on ``tls/…`` with mutual TLS (``transport/link/tls``:
``root_ca_certificate``, ``listen_certificate``, ``listen_private_key``, ``enable_mtls``), so a client without
a certificate of the fleet CA is refused during the handshake; and an ``access_control`` block (zenoh 1.x:
``rules`` / ``subjects`` / ``policies``, ``default_permission: "deny"``) whose subjects are
``cert_common_names`` lets each agent do only what its role needs (:func:`agent_rules`). The cloud's own
client sessions (the robot navigator) present :data:`~app.fleet.pki.CLOUD_CN` and may do anything under
``cloudnav/v1/**``. The router's in-process session (the API) is not a remote face: the rules do not apply
to it.

Zenoh reads the access-control rules when a session opens and never again; the fleet re-opens its router
when the set of enrolled agents changes (:meth:`app.fleet.bus.CloudBus.reload`), which also closes the
transports of revoked agents.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from typing import Any

import zenoh

from app.fleet.pki import CLOUD_CN, Enrolment, Pki
from protocol import alive_key, camera_key, command_key, event_key, link_key, robot_key, telemetry_key
from protocol.keys import PREFIX

__all__ = [
    "ALL_MESSAGES",
    "access_control",
    "agent_rules",
    "client_tls",
    "cloud_client_config",
    "is_tls",
    "router_tls",
]

#: every message kind the zenoh 1.x access control filters
ALL_MESSAGES = [
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
]


def is_tls(endpoint: str) -> bool:
    """Whether a Zenoh endpoint is a TLS one (``tls/host:port``)."""
    return endpoint.startswith("tls/")


def agent_keys(kind: str, agent_id: str) -> dict[str, list[str]]:
    """The keys of one agent, by what it may do with them.

    ``publish``: what it puts (telemetry, events, its pings and pongs; a robot's scans, controller
    state and camera frames); ``receive``: what it may subscribe to and be sent (the cloud's pings and
    pongs to it; a robot's path); ``command``: its command queryable; ``presence``: its liveliness token.

    >>> agent_keys("uav", "u1")["command"]
    ['cloudnav/v1/uav/u1/cmd']
    """
    publish = [
        telemetry_key(kind, agent_id),
        event_key(kind, agent_id),
        link_key(kind, agent_id, "up", "ping"),
        link_key(kind, agent_id, "up", "pong"),
    ]
    receive = [link_key(kind, agent_id, "down", "ping"), link_key(kind, agent_id, "down", "pong")]
    if kind == "robot":
        publish += [robot_key(agent_id, "scan"), robot_key(agent_id, "control"), camera_key(agent_id)]
        receive += [robot_key(agent_id, "path")]
    return {
        "publish": publish,
        "receive": receive,
        "command": [command_key(kind, agent_id)],
        "presence": [alive_key(kind, agent_id)],
    }


def agent_rules(kind: str, agent_id: str) -> list[dict[str, Any]]:
    """The allow rules of one agent (everything else is denied by the default permission).

    ``ingress`` is what the router accepts from the agent, ``egress`` what it forwards to it. Rule ids
    start with ``{agent_id}/`` so that a policy can list them.
    """
    k = agent_keys(kind, agent_id)
    a = agent_id

    def rule(name: str, messages: list[str], flow: str, keys: list[str]) -> dict[str, Any]:
        return {"id": f"{a}/{name}", "messages": messages, "flows": [flow], "permission": "allow",
                "key_exprs": keys}

    return [
        rule("publish", ["put"], "ingress", k["publish"]),
        rule("subscribe", ["declare_subscriber"], "ingress", k["receive"]),
        rule("deliver", ["put"], "egress", k["receive"]),
        rule("answer", ["declare_queryable", "reply"], "ingress", k["command"]),
        rule("commanded", ["query"], "egress", k["command"]),
        rule("presence", ["liveliness_token"], "ingress", k["presence"]),
    ]


def access_control(enrolments: Iterable[Enrolment]) -> dict[str, Any]:
    """The router's ``access_control`` block for the cloud and the given (active) enrolments."""
    rules: list[dict[str, Any]] = [
        {"id": "cloud/all", "messages": ALL_MESSAGES, "flows": ["ingress", "egress"], "permission": "allow",
         "key_exprs": [f"{PREFIX}/**"]}
    ]
    subjects: list[dict[str, Any]] = [{"id": "cloud", "cert_common_names": [CLOUD_CN]}]
    policies: list[dict[str, Any]] = [{"id": "cloud", "rules": ["cloud/all"], "subjects": ["cloud"]}]
    for e in enrolments:
        own = agent_rules(e.kind, e.agent_id)
        rules += own
        sid = f"agent/{e.agent_id}"
        subjects.append({"id": sid, "cert_common_names": [e.agent_id]})
        policies.append({"id": sid, "rules": [r["id"] for r in own], "subjects": [sid]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def router_tls(pki: Pki) -> dict[str, Any]:
    """``transport/link/tls`` of the router: its certificate, and mutual TLS against the fleet CA."""
    return {
        "root_ca_certificate": str(pki.ca_cert_path),
        "listen_certificate": str(pki.router_cert_path),
        "listen_private_key": str(pki.router_key_path),
        "enable_mtls": True,
    }


def client_tls(ca: str, cert: str, key: str) -> dict[str, Any]:
    """``transport/link/tls`` of a client presenting ``cert``/``key`` and trusting ``ca`` (file paths)."""
    return {"root_ca_certificate": ca, "connect_certificate": cert, "connect_private_key": key,
            "enable_mtls": True}


def cloud_client_config(endpoint: str, pki: Pki) -> zenoh.Config:
    """A client session of the cloud itself (common name :data:`CLOUD_CN`) to the router at ``endpoint``.

    Plain ``tcp/`` endpoints get a plain client config (a bus without TLS has no identities).
    """
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    # back within ~0.1 s when the router re-opens for new rules (zenoh's default first retry is 1 s)
    conf.insert_json5("connect/retry", json.dumps({"period_init_ms": 100, "period_max_ms": 1000,
                                                   "period_increase_factor": 2}))
    if is_tls(endpoint):
        pki.ensure()
        conf.insert_json5(
            "transport/link/tls",
            json.dumps(client_tls(str(pki.ca_cert_path), str(pki.cloud_cert_path), str(pki.cloud_key_path))),
        )
    return conf
