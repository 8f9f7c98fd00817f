"""The fleet's certificate authority: agent identity on the Zenoh bus (mutual TLS).

A small CA kept under the store's data folder (``<data_dir>/pki/``), created on first start. It issues

- one certificate per enrolled agent, whose common name is the agent id (what the router's access-control
  rules name as ``cert_common_names``); the private key is generated here, handed out once and never kept;
- the router's own certificate (server authentication, with the names agents dial);
- the cloud's client certificate (common name :data:`CLOUD_CN`) for the cloud's own client sessions, such
  as the robot navigator's.

:data:`CLOUD_CN` and :data:`ROUTER_CN` contain a ``.``, which an agent id may not
(:func:`protocol.keys.check_agent_id`), so no enrolment can ever yield the cloud's identity.

The enrolments (id, kind, serial, validity, revocation) live in ``agents.json`` beside the CA, written
atomically under a file lock, so the API and the ``cloudnav agent enroll|revoke`` command may both change
it. Revocation is by agent id: the router's rules are keyed on the common name, so a revoked id is never
issued again (the agent gets a new id). Files holding private keys are created mode 0600.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import fcntl
import hashlib
import ipaddress
import json
import os
import socket
import time
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from protocol.keys import AGENT_KINDS, check_agent_id

__all__ = [
    "CLOUD_CN",
    "ROUTER_CN",
    "AgentAlreadyEnrolled",
    "AgentNotEnrolled",
    "AgentRevoked",
    "Enrolment",
    "Identity",
    "Pki",
    "PkiError",
    "load_identity",
]

CLOUD_CN = "cloud.cloudnav"
ROUTER_CN = "router.cloudnav"
CA_CN = "CloudNav fleet CA"

CA_DAYS = 3650
ROUTER_DAYS = 730
AGENT_DAYS = 365
RENEW_BEFORE_DAYS = 30

#: the files of an identity folder (``cloudnav agent enroll --out DIR`` writes, ``--identity DIR`` reads)
CA_FILE, CERT_FILE, KEY_FILE = "ca.pem", "cert.pem", "key.pem"


class PkiError(RuntimeError):
    """The CA cannot do what was asked."""


class AgentAlreadyEnrolled(PkiError):
    """The agent id holds a valid certificate already (revoke it first; the agent then gets a new id)."""


class AgentRevoked(PkiError):
    """The agent id was revoked: its common name stays denied for ever, so it is never issued again."""


class AgentNotEnrolled(PkiError):
    """No enrolment under that agent id."""


class PkiLocked(PkiError):
    """Another process held the CA folder's lock for longer than :attr:`Pki.lock_timeout_s`."""


@dataclass(frozen=True)
class Enrolment:
    """One agent's record in the CA: who, which kind, which certificate, revoked or not."""

    agent_id: str
    kind: str
    serial_hex: str
    sha256_hex: str
    enrolled_unix_s: float
    not_after_unix_s: float
    revoked_unix_s: float | None = None

    @property
    def active(self) -> bool:
        """Not revoked (expiry is checked by the TLS handshake)."""
        return self.revoked_unix_s is None

    def public(self) -> dict[str, object]:
        """The record as JSON-ready data (no secret in it)."""
        return {**asdict(self), "active": self.active}


@dataclass(frozen=True)
class Identity:
    """What an agent needs to join the bus: the CA to trust, its certificate and its private key (PEM)."""

    ca_pem: bytes
    cert_pem: bytes
    key_pem: bytes

    def write(self, folder: Path) -> Path:
        """Write ``ca.pem``, ``cert.pem`` and ``key.pem`` (mode 0600) into ``folder``; returns ``folder``."""
        folder.mkdir(parents=True, exist_ok=True)
        _write_atomic(folder / CA_FILE, self.ca_pem)
        _write_atomic(folder / CERT_FILE, self.cert_pem)
        _write_atomic(folder / KEY_FILE, self.key_pem, private=True)
        return folder

    def common_name(self) -> str:
        """The common name of the certificate (the agent id for an agent)."""
        return _cn(x509.load_pem_x509_certificate(self.cert_pem))


def load_identity(folder: Path) -> Identity:
    """Read an identity folder written by :meth:`Identity.write`; :class:`PkiError` naming a missing file."""
    try:
        return Identity(*((folder / f).read_bytes() for f in (CA_FILE, CERT_FILE, KEY_FILE)))
    except OSError as exc:
        raise PkiError(f"identity folder {folder}: {exc.strerror}: {exc.filename}") from None


# --------------------------------------------------------------------------------------------- helpers
def _write_atomic(path: Path, data: bytes, private: bool = False) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600 if private else 0o644)
    try:
        os.write(fd, data)
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)


def _cn(cert: x509.Certificate) -> str:
    attrs = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    return str(attrs[0].value) if attrs else ""


def _now() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
    )


def _san(names: Iterable[str]) -> list[x509.GeneralName]:
    out: list[x509.GeneralName] = []
    for n in dict.fromkeys(names):
        try:
            out.append(x509.IPAddress(ipaddress.ip_address(n)))
        except ValueError:
            out.append(x509.DNSName(n))
    return out


def endpoint_host(endpoint: str) -> str:
    """The host of a Zenoh endpoint ``proto/host:port`` (brackets of an IPv6 address removed).

    >>> endpoint_host("tls/127.0.0.1:7447"), endpoint_host("tls/[::1]:7447"), endpoint_host("tls/api:7447")
    ('127.0.0.1', '::1', 'api')
    """
    addr = endpoint.split("/", 1)[-1].split("#", 1)[0]
    host = addr.rsplit(":", 1)[0]
    return host.strip("[]")


def router_names(endpoint: str) -> list[str]:
    """Names the router's certificate is valid for: loopback, this host, and the endpoint's host."""
    names = ["localhost", "127.0.0.1", "::1", socket.gethostname()]
    host = endpoint_host(endpoint)
    if host and host not in ("0.0.0.0", "::"):
        names.append(host)
    return names


class Pki:
    """The CA folder: ``ca.pem``/``ca.key``, ``router.pem``/``router.key``, ``cloud.pem``/``cloud.key``,
    ``agents.json``."""

    def __init__(self, root: Path, lock_timeout_s: float = 5.0) -> None:
        self.root = root
        self.lock_timeout_s = lock_timeout_s  # the longest a caller waits for another process's lock

    # ------------------------------------------------------------------------------------- paths
    @property
    def ca_cert_path(self) -> Path:
        return self.root / "ca.pem"

    @property
    def router_cert_path(self) -> Path:
        return self.root / "router.pem"

    @property
    def router_key_path(self) -> Path:
        return self.root / "router.key"

    @property
    def cloud_cert_path(self) -> Path:
        return self.root / "cloud.pem"

    @property
    def cloud_key_path(self) -> Path:
        return self.root / "cloud.key"

    @property
    def registry_path(self) -> Path:
        return self.root / "agents.json"

    @contextlib.contextmanager
    def _locked(self) -> Iterator[None]:
        self.root.mkdir(parents=True, exist_ok=True)
        os.chmod(self.root, 0o700)
        with open(self.root / ".lock", "a+") as fh:
            deadline = time.monotonic() + self.lock_timeout_s
            while True:  # bounded: a hung `cloudnav agent enroll` must not hang the API's enrol and revoke
                try:
                    fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if time.monotonic() >= deadline:
                        raise PkiLocked(f"the CA folder {self.root} is locked by another process (waited "
                                        f"{self.lock_timeout_s:g} s)") from None
                    time.sleep(0.02)
            try:
                yield
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)

    # ------------------------------------------------------------------------------------ the CA
    def ensure(self, router_hostnames: Iterable[str] = ("localhost", "127.0.0.1")) -> None:
        """Create the CA on first use; (re)issue the router and cloud certificates when missing, about to
        expire, issued by another CA, or (router) not valid for every name in ``router_hostnames``."""
        names = list(router_hostnames)
        with self._locked():
            ca_cert, ca_key = self._ca()
            if self._needs_issue(self.router_cert_path, ca_cert, names):
                cert, key = self._issue(ca_cert, ca_key, ROUTER_CN, ROUTER_DAYS, server=True, names=names)
                _write_atomic(self.router_key_path, key, private=True)
                _write_atomic(self.router_cert_path, cert)
            if self._needs_issue(self.cloud_cert_path, ca_cert, []):
                cert, key = self._issue(ca_cert, ca_key, CLOUD_CN, ROUTER_DAYS, server=False)
                _write_atomic(self.cloud_key_path, key, private=True)
                _write_atomic(self.cloud_cert_path, cert)

    def cloud_identity(self) -> Identity:
        """The cloud's client identity (for the cloud's own client sessions); :meth:`ensure` first."""
        self.ensure()
        paths = (self.ca_cert_path, self.cloud_cert_path, self.cloud_key_path)
        return Identity(*(p.read_bytes() for p in paths))

    def _ca(self) -> tuple[x509.Certificate, ec.EllipticCurvePrivateKey]:
        key_path = self.root / "ca.key"
        if self.ca_cert_path.exists() and key_path.exists():
            cert = x509.load_pem_x509_certificate(self.ca_cert_path.read_bytes())
            key = serialization.load_pem_private_key(key_path.read_bytes(), password=None)
            if not isinstance(key, ec.EllipticCurvePrivateKey):
                raise PkiError(f"{key_path} is not an EC key")
            return cert, key
        key = ec.generate_private_key(ec.SECP256R1())
        name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, CA_CN)])
        now = _now()
        cert = (
            x509.CertificateBuilder()
            .subject_name(name)
            .issuer_name(name)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5))
            .not_valid_after(now + dt.timedelta(days=CA_DAYS))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(
                x509.KeyUsage(
                    digital_signature=True, content_commitment=False, key_encipherment=False,
                    data_encipherment=False, key_agreement=False, key_cert_sign=True, crl_sign=True,
                    encipher_only=False, decipher_only=False,
                ),
                critical=True,
            )
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
            .sign(key, hashes.SHA256())
        )
        _write_atomic(key_path, _key_pem(key), private=True)
        _write_atomic(self.ca_cert_path, cert.public_bytes(serialization.Encoding.PEM))
        return cert, key

    def _needs_issue(self, path: Path, ca_cert: x509.Certificate, names: list[str]) -> bool:
        if not path.exists():
            return True
        cert = x509.load_pem_x509_certificate(path.read_bytes())
        if cert.issuer != ca_cert.subject:
            return True
        try:
            cert.verify_directly_issued_by(ca_cert)
        except (ValueError, TypeError, Exception):
            return True
        if cert.not_valid_after_utc - _now() < dt.timedelta(days=RENEW_BEFORE_DAYS):
            return True
        if names:
            try:
                san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
            except x509.ExtensionNotFound:
                return True
            have = {str(v) for v in san.get_values_for_type(x509.DNSName)}
            have |= {str(v) for v in san.get_values_for_type(x509.IPAddress)}
            if not {str(ipaddress.ip_address(n)) if _is_ip(n) else n for n in names} <= have:
                return True
        return False

    @staticmethod
    def _issue(
        ca_cert: x509.Certificate,
        ca_key: ec.EllipticCurvePrivateKey,
        cn: str,
        days: int,
        server: bool,
        names: list[str] | None = None,
    ) -> tuple[bytes, bytes]:
        key = ec.generate_private_key(ec.SECP256R1())
        now = _now()
        builder = (
            x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)]))
            .issuer_name(ca_cert.subject)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5))
            .not_valid_after(now + dt.timedelta(days=days))
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(
                x509.KeyUsage(
                    digital_signature=True, content_commitment=False, key_encipherment=False,
                    data_encipherment=False, key_agreement=False, key_cert_sign=False, crl_sign=False,
                    encipher_only=False, decipher_only=False,
                ),
                critical=True,
            )
            .add_extension(
                x509.ExtendedKeyUsage(
                    [ExtendedKeyUsageOID.SERVER_AUTH if server else ExtendedKeyUsageOID.CLIENT_AUTH]
                ),
                critical=False,
            )
            .add_extension(
                x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_cert.public_key()),  # type: ignore[arg-type]
                critical=False,
            )
        )
        if names:
            builder = builder.add_extension(x509.SubjectAlternativeName(_san(names)), critical=False)
        cert = builder.sign(ca_key, hashes.SHA256())
        return cert.public_bytes(serialization.Encoding.PEM), _key_pem(key)

    # ------------------------------------------------------------------------------ enrolments
    def _read(self) -> dict[str, Enrolment]:
        try:
            raw = json.loads(self.registry_path.read_text())
        except FileNotFoundError:
            return {}
        except (OSError, ValueError) as exc:
            raise PkiError(f"{self.registry_path} is unreadable: {exc}") from None
        return {a["agent_id"]: Enrolment(**a) for a in raw.get("agents", [])}

    def _write(self, agents: dict[str, Enrolment]) -> None:
        rows = [asdict(a) for a in sorted(agents.values(), key=lambda a: a.agent_id)]
        data = {"version": 1, "agents": rows}
        _write_atomic(self.registry_path, json.dumps(data, indent=1).encode())

    def enrolments(self) -> list[Enrolment]:
        """Every enrolment, revoked ones included, sorted by agent id."""
        return sorted(self._read().values(), key=lambda a: a.agent_id)

    def enrolment(self, agent_id: str) -> Enrolment:
        """One enrolment; :class:`AgentNotEnrolled` if there is none."""
        found = self._read().get(agent_id)
        if found is None:
            raise AgentNotEnrolled(f"agent '{agent_id}' is not enrolled")
        return found

    def active(self) -> list[Enrolment]:
        """The enrolments not revoked (the subjects of the router's access-control rules)."""
        return [a for a in self.enrolments() if a.active]

    def fingerprint(self) -> str:
        """A digest of the active (id, kind) pairs: it changes exactly when the router's rules must."""
        text = ";".join(f"{a.agent_id}:{a.kind}" for a in self.active())
        return hashlib.sha256(text.encode()).hexdigest()

    def enrol(self, agent_id: str, kind: str, days: int = AGENT_DAYS) -> tuple[Enrolment, Identity]:
        """Issue an agent's certificate (common name = ``agent_id``) and a fresh key, and record it.

        Returns the record and the identity; the private key is not kept anywhere by the CA.
        Raises ``ValueError`` for a bad id or kind, :class:`AgentAlreadyEnrolled` or :class:`AgentRevoked`.
        """
        check_agent_id(agent_id)
        if kind not in AGENT_KINDS:
            raise ValueError(f"agent kind {kind!r} must be one of {AGENT_KINDS}")
        if not 1 <= days <= CA_DAYS:
            raise ValueError(f"validity {days} days must be within 1..{CA_DAYS}")
        self.ensure()
        with self._locked():
            agents = self._read()
            old = agents.get(agent_id)
            if old is not None and old.active:
                raise AgentAlreadyEnrolled(
                    f"agent '{agent_id}' is enrolled already (since {_iso(old.enrolled_unix_s)}); "
                    "revoke it first and enrol the agent under a new id"
                )
            if old is not None:
                raise AgentRevoked(
                    f"agent id '{agent_id}' was revoked on {_iso(old.revoked_unix_s or 0)} and is never "
                    "issued again: enrol the agent under a new id"
                )
            ca_cert, ca_key = self._ca()
            cert_pem, key_pem = self._issue(ca_cert, ca_key, agent_id, days, server=False)
            cert = x509.load_pem_x509_certificate(cert_pem)
            rec = Enrolment(
                agent_id=agent_id,
                kind=kind,
                serial_hex=f"{cert.serial_number:x}",
                sha256_hex=cert.fingerprint(hashes.SHA256()).hex(),
                enrolled_unix_s=time.time(),
                not_after_unix_s=cert.not_valid_after_utc.timestamp(),
            )
            agents[agent_id] = rec
            self._write(agents)
            return rec, Identity(self.ca_cert_path.read_bytes(), cert_pem, key_pem)

    def revoke(self, agent_id: str) -> Enrolment:
        """Mark an agent revoked (idempotent); :class:`AgentNotEnrolled` if it never was enrolled."""
        with self._locked():
            agents = self._read()
            rec = agents.get(agent_id)
            if rec is None:
                raise AgentNotEnrolled(f"agent '{agent_id}' is not enrolled")
            if rec.active:
                rec = Enrolment(**{**asdict(rec), "revoked_unix_s": time.time()})
                agents[agent_id] = rec
                self._write(agents)
            return rec


def _is_ip(text: str) -> bool:
    try:
        ipaddress.ip_address(text)
    except ValueError:
        return False
    return True


def _iso(t: float) -> str:
    return dt.datetime.fromtimestamp(t, dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
