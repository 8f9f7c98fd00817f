"""One shape for the managers' errors (app/coordinator/errors.py): the mission, Courier and Virgil errors are
each a DomainError with ``code``, ``field`` and ``reason``, and the API still answers them as before."""

from __future__ import annotations

import pytest

from app.api.errors import domain_error
from app.coordinator.courier import exceptions as courier
from app.coordinator.errors import DomainError
from app.coordinator.exceptions import MissionError
from app.coordinator.virgil import exceptions as virgil


@pytest.mark.parametrize("cls", [MissionError, courier.CourierError, courier.VisitInvalid,
                                 courier.VisitNotFound, courier.RobotNotFound, courier.CourierActionRefused,
                                 courier.NoRobotAvailable, virgil.VirgilError, virgil.UnknownStop,
                                 virgil.UnknownMedia, virgil.RobotOffline, virgil.CatalogueInvalid])
def test_every_manager_error_has_the_one_shape(cls):
    e = cls("why", field="the_field")
    assert isinstance(e, DomainError)
    assert (e.code, e.field, e.reason, str(e)) == (cls.code, "the_field", "why", "why")
    assert cls("why").field is None


def test_the_api_answers_them_as_before():
    assert domain_error(courier.VisitInvalid("empty", field="visitor_name", code="empty_name"))[:3] == (
        422, "empty_name", "visitor_name")
    assert domain_error(courier.VisitNotFound("no visit", field="visit_id"))[:3] == (
        404, "visit_not_found", "visit_id")
    refused = courier.CourierActionRefused("not now", state="docked", allowed=["start"])
    assert domain_error(refused)[:2] == (409, "courier_state_conflict")
    assert (refused.state, refused.allowed) == ("docked", ["start"])
    nobody = courier.NoRobotAvailable("no robot", code="no_robot_available", reasons=["battery"])
    assert (nobody.code, nobody.reasons) == ("no_robot_available", ["battery"])
    assert virgil.UnknownStop("no stop", field="stop_id").code == "unknown_stop"
