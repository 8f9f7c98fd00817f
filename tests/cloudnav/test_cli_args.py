"""Bad CLI arguments are a clear `cloudnav … error:` and exit status 2, never a traceback."""

from __future__ import annotations

import subprocess
import sys

import pytest


@pytest.mark.parametrize(("value", "reason"), [("150", "between 0 and 100"), ("-1", "between 0 and 100"),
                                               ("full", "must be a number")])
def test_a_battery_out_of_range_names_the_flag_and_the_reason(value: str, reason: str) -> None:
    r = subprocess.run([sys.executable, "-m", "cloudnav", "agent", "robot", "--id", "x", "--sim",
                        f"--battery={value}"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert "argument --battery" in r.stderr and reason in r.stderr and "Traceback" not in r.stderr
