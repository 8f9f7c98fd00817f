"""Agent identity on the bus: enrol an agent (its certificate and key, shown once) and revoke one.

``POST /agents/{id}/enrol`` (operator) issues the agent's certificate from the fleet CA, whose common name
is the agent id, with a fresh private key that the cloud does not keep: the answer is the only copy.
``POST /agents/{id}/revoke`` (operator) cuts the agent off the bus at once (the router re-opens without
its access-control rules) and the id is never issued again. ``GET /agents`` lists the enrolments.
Every enrolment and revocation is an event in ``/events`` naming the token that did it.
"""

from __future__ import annotations

from fastapi import APIRouter, Path, status
from fastapi.concurrency import run_in_threadpool

from app.api.deps import Admin, FleetDep
from app.api.errors import ApiError, error_responses
from app.api.schemas import EnrolmentCreate, EnrolmentPublic, IdentityPublic, RevokedPublic
from app.fleet.pki import Enrolment

router = APIRouter(prefix="/api/v1", tags=["agents"])

AgentIdPath = Path(pattern=r"^[A-Za-z0-9_-]{1,64}$", description="the agent id (key chunk of its topics)")


def _out(rec: Enrolment) -> dict[str, object]:
    return rec.public()


@router.get("/agents", response_model=list[EnrolmentPublic], responses=error_responses(401, 403),
            summary="Every enrolled agent, revoked ones too")
def list_enrolments(fleet: FleetDep, _: Admin) -> list[dict[str, object]]:
    return [_out(e) for e in fleet.enrolments()]


@router.post(
    "/agents/{agent_id}/enrol",
    response_model=IdentityPublic,
    status_code=status.HTTP_201_CREATED,
    responses=error_responses(401, 403, 409, 422, 503),
    summary="Enrol an agent: its certificate and private key, returned once",
)
async def enrol_agent(
    body: EnrolmentCreate, fleet: FleetDep, who: Admin, agent_id: str = AgentIdPath
) -> dict[str, object]:
    try:  # the PKI's errors (already enrolled or revoked: 409; no CA: 503) are the handlers' to answer
        rec, ident = await run_in_threadpool(fleet.enrol, agent_id, body.kind, _actor(who))
    except ValueError as exc:  # the CA's own check of the id or kind
        raise ApiError(422, "invalid_enrolment", str(exc)) from None
    return {
        **_out(rec),
        "ca_certificate_pem": ident.ca_pem.decode(),
        "certificate_pem": ident.cert_pem.decode(),
        "private_key_pem": ident.key_pem.decode(),
        "bus_secured": fleet.bus_secured,
    }


@router.post(
    "/agents/{agent_id}/revoke",
    response_model=RevokedPublic,
    responses=error_responses(401, 403, 404, 422, 503),
    summary="Revoke an agent: cut off the bus at once",
)
async def revoke_agent(fleet: FleetDep, who: Admin, agent_id: str = AgentIdPath) -> dict[str, object]:
    rec = await run_in_threadpool(fleet.revoke, agent_id, _actor(who))  # not enrolled: 404 by the handlers
    return {**_out(rec), "cut_off_s": fleet.last_revocation_s}


def _actor(who: object) -> str:
    token_id = getattr(who, "token_id", "?")
    role = getattr(getattr(who, "role", None), "value", "?")
    return f"token {token_id} ({role})"
