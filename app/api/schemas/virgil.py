"""Virgil bodies and answers (thesis §9.3.1): the guide device's commands and the guide session.

Poses are in the robot map's frame (x east/right, y north/up, metres; theta CCW from +x, radians).
"""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import Field, model_validator

from app.api.schemas.common import CreateModel, PublicModel

__all__ = ["CatalogueMediaPublic", "CataloguePublic", "GuideSessionPublic", "StopPublic",
           "VirgilCameraCreate", "VirgilGoalCreate", "VirgilPoseCreate", "VirgilScreenCreate",
           "VirgilTeleopCreate"]


class VirgilGoalCreate(CreateModel):
    """Go to a stop of the museum (``stop_id``), or to a point of the map (``x_m``, ``y_m``, ``theta_rad``).
    """

    stop_id: str | None = Field(default=None, min_length=1, max_length=64, description="a stop of the museum")
    x_m: float | None = Field(default=None, allow_inf_nan=False, description="goal x, map frame [m]")
    y_m: float | None = Field(default=None, allow_inf_nan=False, description="goal y, map frame [m]")
    theta_rad: float = Field(default=0.0, allow_inf_nan=False, description="goal heading [rad]")

    @model_validator(mode="after")
    def _stop_or_point(self) -> VirgilGoalCreate:
        if self.stop_id is not None and (self.x_m is not None or self.y_m is not None):
            raise ValueError("give stop_id or x_m/y_m, not both")
        if self.stop_id is None and (self.x_m is None or self.y_m is None):
            raise ValueError("give stop_id, or both x_m and y_m")
        return self


class VirgilTeleopCreate(CreateModel):
    """A teleoperation step: the robot moves so for ``duration_s`` (the guide device repeats it while a button
    is held), stopped by its velocity manager before obstacles."""

    v_mps: float = Field(ge=-0.4, le=0.4, allow_inf_nan=False, description="forward speed [m/s]")
    w_radps: float = Field(default=0.0, ge=-0.5, le=0.5, allow_inf_nan=False,
                           description="turn rate, CCW [rad/s]")
    duration_s: float = Field(default=0.5, gt=0, le=3.0, allow_inf_nan=False, description="dead-man time [s]")


class VirgilPoseCreate(CreateModel):
    """Where the robot really is (the *initial pose* button: re-initialises its localisation)."""

    x_m: float = Field(allow_inf_nan=False, description="x, map frame [m]")
    y_m: float = Field(allow_inf_nan=False, description="y, map frame [m]")
    theta_rad: float = Field(default=0.0, allow_inf_nan=False, description="heading [rad]")


class VirgilCameraCreate(CreateModel):
    """Point the pan/tilt camera."""

    pan_rad: float = Field(default=0.0, ge=-math.pi, le=math.pi, allow_inf_nan=False,
                           description="pan, CCW from the robot heading [rad]")
    tilt_rad: float = Field(default=0.0, ge=-math.pi / 2, le=math.pi / 2, allow_inf_nan=False,
                            description="tilt, up from horizontal [rad]")


class VirgilScreenCreate(CreateModel):
    """Put a multimedia item on the wide screen (``null``: only the live video)."""

    media_id: str | None = Field(min_length=1, max_length=64,
                                 description="a multimedia item of the catalogue")


class CatalogueMediaPublic(PublicModel):
    media_id: str
    title: str
    kind: str
    file: str | None
    url: str | None
    credit: str
    href: str = Field(description="where the screen fetches it (with the token)")


class StopPublic(PublicModel):
    stop_id: str
    name: str
    x_m: float
    y_m: float
    theta_rad: float
    description: str
    media_ids: list[str]


class CataloguePublic(PublicModel):
    """The museum: its map, stops and multimedia items."""

    map_id: str
    stops: list[StopPublic]
    media: list[CatalogueMediaPublic]


class GuideSessionPublic(PublicModel):
    """A robot's guide session: who moves it, where it was sent, what the wide screen shows, the camera."""

    robot_id: str
    mode: Literal["idle", "autonomous", "teleop", "stopped"]
    goal: dict[str, Any] | None = Field(description="x_m, y_m, theta_rad, stop_id, status (active, reached, "
                                        "cancelled), sent_unix_s, ended_unix_s")
    screen: dict[str, Any] = Field(description="media_id, title, kind, since_unix_s, media (with href) or "
                                   "null")
    pan_rad: float
    tilt_rad: float
    initial_pose: list[float] | None
    seq: int
    updated_unix_s: float
    obstacles: dict[str, Any] | None = Field(default=None, description="the latest obstacle panel")
