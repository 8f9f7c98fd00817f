"""The one shape of the managers' typed errors: each package's ``exceptions`` module (missions
:mod:`app.coordinator.exceptions`, Courier :mod:`app.coordinator.courier.exceptions`, Virgil
:mod:`app.coordinator.virgil.exceptions`) derives its errors from :class:`DomainError`, so the API reads
``code``, ``field`` and ``reason`` of any of them the same way (:func:`app.api.errors.domain_error`). Pure:
no framework (the import-linter contract of the managers' domain logic).

>>> e = DomainError("the name is empty", field="visitor_name", code="empty_name")
>>> e.code, e.field, e.reason, str(e)
('empty_name', 'visitor_name', 'the name is empty', 'the name is empty')
>>> DomainError("no field").field is None                # degenerate: the error names no field
True
"""

from __future__ import annotations

__all__ = ["DomainError"]


class DomainError(Exception):
    """Base of the managers' errors: ``code`` (the error body's code: the class's, or the one given),
    ``field`` (the request field at fault, or None) and ``reason`` (for people)."""

    code = "domain_error"

    def __init__(self, reason: str, *, field: str | None = None, code: str | None = None) -> None:
        super().__init__(reason)
        self.reason = reason
        self.field = field
        if code is not None:
            self.code = code
