"""The fleet CA: created on first use, agent certificates named by the agent id, revocation for good."""

from __future__ import annotations

import stat

import pytest
from cryptography import x509
from cryptography.hazmat.primitives import serialization
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from app.fleet.pki import (
    CLOUD_CN,
    ROUTER_CN,
    AgentAlreadyEnrolled,
    AgentNotEnrolled,
    AgentRevoked,
    Pki,
    PkiError,
    load_identity,
    router_names,
)


def _cert(pem: bytes) -> x509.Certificate:
    return x509.load_pem_x509_certificate(pem)


def _cn(cert: x509.Certificate) -> str:
    return str(cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value)


def test_the_ca_is_made_on_first_use_with_private_files(tmp_path):
    pki = Pki(tmp_path / "pki")
    pki.ensure(["localhost", "127.0.0.1", "api"])
    for name in ("ca.key", "router.key", "cloud.key"):
        assert stat.S_IMODE((pki.root / name).stat().st_mode) == 0o600
    assert stat.S_IMODE(pki.root.stat().st_mode) == 0o700
    ca = _cert(pki.ca_cert_path.read_bytes())
    router = _cert(pki.router_cert_path.read_bytes())
    router.verify_directly_issued_by(ca)
    assert _cn(router) == ROUTER_CN
    san = router.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert {"localhost", "api"} <= set(san.get_values_for_type(x509.DNSName))
    eku = router.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
    assert ExtendedKeyUsageOID.SERVER_AUTH in eku
    assert _cn(_cert(pki.cloud_cert_path.read_bytes())) == CLOUD_CN
    before = pki.router_cert_path.read_bytes()
    pki.ensure(["localhost", "127.0.0.1"])  # still valid for these names: kept
    assert pki.router_cert_path.read_bytes() == before
    pki.ensure(["localhost", "cloud.example.org"])  # a new name: reissued, same CA
    assert pki.router_cert_path.read_bytes() != before
    assert pki.ca_cert_path.read_bytes() == ca.public_bytes(serialization.Encoding.PEM)


def test_an_agent_certificate_names_the_agent_and_its_key_is_not_kept(tmp_path):
    pki = Pki(tmp_path / "pki")
    rec, ident = pki.enrol("uav-1", "uav", days=30)
    cert = _cert(ident.cert_pem)
    cert.verify_directly_issued_by(_cert(pki.ca_cert_path.read_bytes()))
    assert _cn(cert) == "uav-1" == ident.common_name()
    eku = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
    assert ExtendedKeyUsageOID.CLIENT_AUTH in eku
    assert rec.serial_hex == f"{cert.serial_number:x}" and rec.kind == "uav" and rec.active
    assert 29 * 86400 < rec.not_after_unix_s - rec.enrolled_unix_s < 31 * 86400
    key_text = ident.key_pem.decode().splitlines()[1]
    assert not any(key_text in p.read_text(errors="ignore") for p in pki.root.iterdir() if p.is_file())
    folder = ident.write(tmp_path / "id")
    assert stat.S_IMODE((folder / "key.pem").stat().st_mode) == 0o600
    assert load_identity(folder) == ident


def test_enrolment_refuses_bad_ids_duplicates_and_revoked_ids(tmp_path):
    pki = Pki(tmp_path / "pki")
    for bad in ("", "a/b", "x" * 65, CLOUD_CN, "../etc", "uav 1"):
        with pytest.raises(ValueError):
            pki.enrol(bad, "uav")
    with pytest.raises(ValueError):
        pki.enrol("r1", "boat")
    pki.enrol("r1", "robot")
    with pytest.raises(AgentAlreadyEnrolled):
        pki.enrol("r1", "robot")
    f1 = pki.fingerprint()
    assert pki.revoke("r1").revoked_unix_s is not None
    assert pki.revoke("r1").revoked_unix_s is not None  # idempotent
    assert pki.fingerprint() != f1 and pki.active() == []
    with pytest.raises(AgentRevoked):  # the rules are keyed on the name: a revoked name is never reissued
        pki.enrol("r1", "robot")
    with pytest.raises(AgentNotEnrolled):
        pki.revoke("nobody")
    assert [e.agent_id for e in pki.enrolments()] == ["r1"]


def test_a_missing_identity_file_is_named(tmp_path):
    with pytest.raises(PkiError, match=r"ca\.pem|cert\.pem"):
        load_identity(tmp_path)


def test_router_names_cover_loopback_and_the_endpoint_host():
    assert {"localhost", "127.0.0.1", "api"} <= set(router_names("tls/api:7447"))
    assert "0.0.0.0" not in router_names("tls/0.0.0.0:7447")
