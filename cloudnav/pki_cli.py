"""``cloudnav agent enroll | revoke | enrolments``: agent identity on the bus, run beside the store.

The fleet CA lives in ``<data_dir>/pki`` (``$CLOUDNAV_DATA_DIR``, default ``.cloudnav``) and is created on
first use. ``enroll`` writes the agent's identity folder (``ca.pem``, ``cert.pem``, ``key.pem``; the key is
not kept by the CA) for ``cloudnav agent uav|robot --identity DIR``; ``revoke`` cuts the agent off the bus
(a running API re-opens its router within about 0.2 s) and its id is never issued again.

Also the pieces of ``cloudnav up`` and of the agent commands: :func:`enrol_local_agents`,
:func:`add_identity_args`, :func:`identity_from_args`.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any


def _pki(args: argparse.Namespace) -> Any:
    from app.fleet.pki import Pki

    data_dir = Path(args.data_dir or os.environ.get("CLOUDNAV_DATA_DIR", ".cloudnav"))
    return Pki(data_dir / "pki")


def cmd_enroll(args: argparse.Namespace) -> int:
    from app.fleet.pki import PkiError

    out = Path(args.out)
    if out.exists() and any(out.iterdir()):
        print(f"cloudnav: error: --out {out} is not empty (an identity is written once)", file=sys.stderr)
        return 2
    try:
        rec, ident = _pki(args).enrol(args.id, args.kind, days=args.days)
    except (ValueError, PkiError) as exc:
        print(f"cloudnav: error: {exc}", file=sys.stderr)
        return 2
    ident.write(out)
    print(f"enrolled {rec.kind} {rec.agent_id} (serial {rec.serial_hex}); identity in {out}/ — run the agent "
          f"with --identity {out}; the private key exists only there")
    return 0


def cmd_revoke(args: argparse.Namespace) -> int:
    from app.fleet.pki import PkiError

    try:
        rec = _pki(args).revoke(args.id)
    except PkiError as exc:
        print(f"cloudnav: error: {exc}", file=sys.stderr)
        return 2
    print(f"revoked {rec.kind} {rec.agent_id}: a running API cuts it off the bus within a second")
    return 0


def cmd_list(args: argparse.Namespace) -> int:
    for e in _pki(args).enrolments():
        state = "active" if e.active else "REVOKED"
        print(f"{e.agent_id}\t{e.kind}\t{state}\tserial {e.serial_hex}")
    return 0


# ------------------------------------------------------------------------------ for cloudnav up
def enrol_local_agents(data_dir: Path, agents: list[tuple[str, str]]) -> dict[str, Path]:
    """Identity folders of the simulated agents ``(kind, id)`` of ``cloudnav up``, enrolling those not yet.

    They live in ``<data_dir>/identities/<id>`` and are reused on the next run. Raises
    :class:`app.fleet.pki.PkiError` for an agent enrolled (or revoked) whose identity folder is gone.
    """
    from app.fleet.pki import Pki, PkiError, load_identity

    pki = Pki(data_dir / "pki")
    pki.ensure()
    known = {e.agent_id: e for e in pki.enrolments()}
    out: dict[str, Path] = {}
    for kind, agent_id in agents:
        folder = data_dir / "identities" / agent_id
        rec = known.get(agent_id)
        if rec is None:
            _, ident = pki.enrol(agent_id, kind)
            ident.write(folder)
        elif not rec.active:
            raise PkiError(f"agent {agent_id} was revoked: remove {data_dir} to start the demo afresh")
        else:
            try:
                load_identity(folder)
            except PkiError:
                raise PkiError(
                    f"agent {agent_id} is enrolled but {folder} is gone: remove {data_dir} to start afresh"
                ) from None
        out[agent_id] = folder
    return out


# --------------------------------------------------------------------------- for the agent commands
def add_identity_args(p: argparse.ArgumentParser) -> None:
    """``--identity DIR`` of ``cloudnav agent uav|robot``."""
    p.add_argument(
        "--identity",
        default=os.environ.get("CLOUDNAV_AGENT_IDENTITY"),
        help="identity folder from 'cloudnav agent enroll' (ca.pem, cert.pem, key.pem): needed on a tls/ "
        "endpoint; default $CLOUDNAV_AGENT_IDENTITY",
    )


def identity_from_args(args: argparse.Namespace) -> Any:
    """The :class:`~agents.common.AgentIdentity` of ``--identity`` (None without); checks that the
    certificate names this agent. Raises ``ValueError`` with the reason."""
    from agents.common import AgentIdentity
    from app.fleet.pki import PkiError, load_identity

    if not args.identity:
        if args.cloud.startswith("tls/"):
            raise ValueError(f"--cloud {args.cloud} is a TLS endpoint: pass --identity DIR "
                             "(from 'cloudnav agent enroll')")
        return None
    folder = Path(args.identity)
    try:
        cn = load_identity(folder).common_name()
    except PkiError as exc:
        raise ValueError(f"--identity: {exc}") from None
    if cn != args.id:
        raise ValueError(f"--identity {folder} is the certificate of '{cn}', not of --id {args.id}")
    return AgentIdentity.from_folder(folder)


def _agent_subparsers(sub: Any) -> Any:
    agent = sub.choices["agent"]
    return next(a for a in agent._actions if isinstance(a, argparse._SubParsersAction))


def register(sub: Any) -> None:
    """Add ``agent enroll``, ``agent revoke`` and ``agent enrolments`` to the ``cloudnav`` subcommands."""
    agents = _agent_subparsers(sub)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--data-dir", default=None,
                        help="the store's data folder, CA in its pki/ ($CLOUDNAV_DATA_DIR or .cloudnav)")
    en = agents.add_parser("enroll", parents=[common], help="issue an agent's certificate and key (once)",
                           description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    en.add_argument("--id", required=True, help="the agent id ([A-Za-z0-9_-]{1,64}): the certificate's CN")
    en.add_argument("--kind", required=True, choices=["uav", "robot"])
    en.add_argument("--out", required=True, help="folder to write ca.pem, cert.pem, key.pem into")
    en.add_argument("--days", type=int, default=365, help="validity of the certificate (default 365)")
    en.set_defaults(func=cmd_enroll)
    rv = agents.add_parser("revoke", parents=[common], help="cut an agent off the bus for good")
    rv.add_argument("--id", required=True)
    rv.set_defaults(func=cmd_revoke)
    ls = agents.add_parser("enrolments", parents=[common], help="list the enrolled agents")
    ls.set_defaults(func=cmd_list)
