"""Bearer tokens with roles. Only a token's SHA-256 is stored; the token itself is shown once, at creation.

Roles: ``operator`` (read, command vehicles and robots, manage tokens), ``viewer`` (read only), ``service``
(a service application such as the Courier or Virgil apps: read and its own service endpoints).

A ``service`` token is *automatic* (:data:`AUTOMATIC_ROLES`): it may send robot goals and request missions
(the demo errands of ``cloudnav up`` have one), but an operator's hold on a vehicle or robot refuses them
(:mod:`app.fleet.holds`); an ``operator`` token is a person, whose stops, goals and commands set the hold.
"""

from __future__ import annotations

import enum
import hashlib
import secrets
import time
import uuid
from dataclasses import dataclass

from app.store import Store, TokenRecord


class Role(enum.StrEnum):
    """What a token may do."""

    OPERATOR = "operator"
    VIEWER = "viewer"
    SERVICE = "service"


READ_ROLES = frozenset({Role.OPERATOR, Role.VIEWER, Role.SERVICE})
COMMAND_ROLES = frozenset({Role.OPERATOR})
ADMIN_ROLES = frozenset({Role.OPERATOR})
#: who may send robot goals: operators, and automatic clients subject to the operator holds
GOAL_ROLES = frozenset({Role.OPERATOR, Role.SERVICE})
#: automatic clients: refused while an operator holds the vehicle or robot
AUTOMATIC_ROLES = frozenset({Role.SERVICE})

TOKEN_PREFIX = "cn_"


def hash_token(token: str) -> str:
    """SHA-256 hex of a token (tokens are 256-bit random, so a fast hash is enough)."""
    return hashlib.sha256(token.encode()).hexdigest()


def new_token() -> str:
    """A fresh random token."""
    return TOKEN_PREFIX + secrets.token_urlsafe(32)


@dataclass(frozen=True)
class Principal:
    """Who is calling."""

    token_id: str
    name: str
    role: Role


def issue_token(store: Store, name: str, role: Role, token: str | None = None) -> tuple[str, TokenRecord]:
    """Create and store a token (``token`` given: register that exact secret); returns it and its row."""
    secret = token or new_token()
    row = TokenRecord(uuid.uuid4().hex[:16], name, role.value, hash_token(secret), time.time(), False)
    store.add_token(row)
    return secret, row


def authenticate(store: Store, token: str) -> Principal | None:
    """The principal of a valid, unrevoked token, else None."""
    row = store.find_token(hash_token(token))
    if row is None or row.revoked:
        return None
    return Principal(row.token_id, row.name, Role(row.role))
