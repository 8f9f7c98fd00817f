"""Typed errors of the ground-robot local planners."""

from __future__ import annotations

__all__ = ["EmptyPath", "InvalidProblem", "LocalPlannerError"]


class LocalPlannerError(Exception):
    """Base class of the local planners' expected failures."""


class InvalidProblem(LocalPlannerError, ValueError):
    """The inputs do not describe a valid local planning problem (shapes, NaNs)."""


class EmptyPath(LocalPlannerError, ValueError):
    """A local goal was asked on a global path with no point."""
