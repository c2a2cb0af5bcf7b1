"""Errors the service reports to users; the API maps each class to one HTTP status."""


class NotFound(LookupError):
    """An unknown id (HTTP 404), e.g. "project 42 not found"."""


class Conflict(Exception):
    """The request is well formed but the current state does not allow it (HTTP 409)."""


class InvalidInput(ValueError):
    """The request's content is wrong in a way the user can fix (HTTP 422)."""
