"""``cloudnav agent enroll | revoke | enrolments`` and the identity options of the agent commands."""

from __future__ import annotations

import argparse

import pytest

from cloudnav.cli import main
from cloudnav.pki_cli import enrol_local_agents, identity_from_args


def test_enroll_writes_an_identity_folder_once_and_revoke_is_for_good(tmp_path, capsys):
    data = str(tmp_path / "data")
    out = tmp_path / "id-u1"
    enroll = ["agent", "enroll", "--id", "u1", "--kind", "uav", "--data-dir", data, "--out"]
    assert main([*enroll, str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["ca.pem", "cert.pem", "key.pem"]
    assert "enrolled uav u1" in capsys.readouterr().out
    assert main([*enroll, str(out)]) == 2
    assert "not empty" in capsys.readouterr().err
    again = str(tmp_path / "again")
    assert main(["agent", "enroll", "--id", "u1", "--kind", "uav", "--out", again, "--data-dir", data]) == 2
    assert "enrolled already" in capsys.readouterr().err
    assert main(["agent", "revoke", "--id", "u1", "--data-dir", data]) == 0
    assert main(["agent", "enrolments", "--data-dir", data]) == 0
    assert "u1\tuav\tREVOKED" in capsys.readouterr().out
    assert main(["agent", "revoke", "--id", "nobody", "--data-dir", data]) == 2
    with pytest.raises(SystemExit) as exc:
        main(["agent", "enroll", "--id", "u2", "--kind", "boat", "--out", again, "--data-dir", data])
    assert exc.value.code == 2


def test_the_agent_commands_check_the_identity_against_the_id(tmp_path):
    folder = tmp_path / "id"
    assert main(["agent", "enroll", "--id", "r1", "--kind", "robot", "--out", str(folder),
                 "--data-dir", str(tmp_path / "d")]) == 0
    ns = argparse.Namespace(identity=str(folder), id="r1", cloud="tls/127.0.0.1:7447")
    assert identity_from_args(ns).cert == folder / "cert.pem"
    with pytest.raises(ValueError, match="certificate of 'r1', not of --id r2"):
        identity_from_args(argparse.Namespace(identity=str(folder), id="r2", cloud="tls/127.0.0.1:7447"))
    with pytest.raises(ValueError, match="pass --identity"):
        identity_from_args(argparse.Namespace(identity=None, id="r1", cloud="tls/127.0.0.1:7447"))
    assert identity_from_args(argparse.Namespace(identity=None, id="r1", cloud="tcp/127.0.0.1:7447")) is None
    with pytest.raises(ValueError, match="No such file"):
        identity_from_args(argparse.Namespace(identity=str(tmp_path), id="r1", cloud="tls/x:1"))


def test_cloudnav_up_enrols_its_simulated_agents_once(tmp_path):
    fleet = [("uav", "uav-1"), ("robot", "robot-1")]
    first = enrol_local_agents(tmp_path, fleet)
    key = (first["uav-1"] / "key.pem").read_bytes()
    second = enrol_local_agents(tmp_path, fleet)  # the next `cloudnav up` on the same data folder
    assert second == first and (second["uav-1"] / "key.pem").read_bytes() == key
    assert main(["agent", "revoke", "--id", "uav-1", "--data-dir", str(tmp_path)]) == 0
    from app.fleet.pki import PkiError

    with pytest.raises(PkiError, match="revoked"):
        enrol_local_agents(tmp_path, fleet)
