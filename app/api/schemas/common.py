"""What the schema families share: ``...Create`` bodies forbid unknown members, ``...Public`` answers do
not."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class CreateModel(BaseModel):
    """A request body: an unknown member is an error (422 naming it), not silently dropped."""

    model_config = ConfigDict(extra="forbid")


class PublicModel(BaseModel):
    """A response body."""
