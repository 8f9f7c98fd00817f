"""On-board contingency: fires once per outage, only airborne, after the timeout."""

import pytest

from agents.uav.contingency import ContingencyAction, ContingencyPolicy, ContingencyTracker
from protocol import LinkState

D, C, G = LinkState.DISCONNECTED, LinkState.CONNECTED, LinkState.DEGRADED


def test_fires_after_timeout_once_and_rearms_after_recovery():
    t = ContingencyTracker(ContingencyPolicy(ContingencyAction.LAND, timeout_s=2.0))
    assert t.update(C, 0.0, True) is None
    assert t.update(D, 1.0, True) is None
    assert t.update(D, 2.9, True) is None
    assert t.update(D, 3.0, True) is ContingencyAction.LAND
    assert t.active is ContingencyAction.LAND
    assert t.update(D, 4.0, True) is None
    assert t.update(C, 5.0, True) is None and t.active is ContingencyAction.LAND  # still reported
    t.clear()
    assert t.active is None
    assert t.update(D, 6.0, True) is None
    assert t.update(D, 8.0, True) is ContingencyAction.LAND


def test_degraded_is_not_lost_and_ground_does_not_fire():
    t = ContingencyTracker(ContingencyPolicy(ContingencyAction.RETURN, timeout_s=0.5))
    assert t.update(G, 0.0, True) is None
    assert t.update(G, 10.0, True) is None
    assert t.update(D, 11.0, False) is None
    assert t.update(D, 20.0, False) is None
    # takes off while lost (e.g. manual): fires, counting from the start of the outage
    assert t.update(D, 20.1, True) is ContingencyAction.RETURN


def test_negative_timeout_rejected():
    with pytest.raises(ValueError, match="timeout_s"):
        ContingencyPolicy(timeout_s=-1)
