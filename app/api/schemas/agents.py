"""Agent identity on the bus: enrolments (the fleet CA's records) and the identity returned once."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from app.api.schemas.common import CreateModel, PublicModel


class EnrolmentCreate(CreateModel):
    """What kind of agent to enrol."""

    kind: Literal["uav", "robot"] = Field(description="'uav' (a drone's UAS agent) or 'robot'")
    validity_days: int = Field(default=365, ge=1, le=3650, description="certificate lifetime")


class EnrolmentPublic(PublicModel):
    """An enrolment as the CA records it (no secret in it)."""

    agent_id: str
    kind: str
    serial_hex: str
    sha256_hex: str = Field(description="SHA-256 fingerprint of the certificate")
    enrolled_unix_s: float
    not_after_unix_s: float
    revoked_unix_s: float | None
    active: bool


class IdentityPublic(EnrolmentPublic):
    """A new enrolment with the agent's identity: write the three PEMs to ``ca.pem``, ``cert.pem`` and
    ``key.pem`` of a folder and start the agent with ``--identity <folder>``. Shown once."""

    ca_certificate_pem: str
    certificate_pem: str
    private_key_pem: str
    bus_secured: bool = Field(description="whether the running router enforces TLS and access control")


class RevokedPublic(EnrolmentPublic):
    """A revoked enrolment and how long the cut took."""

    cut_off_s: float | None = Field(description="seconds from the revocation to the router without the agent")
