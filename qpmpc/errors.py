"""Exceptions of qpmpc: one base, each also a built-in so callers can catch standard types."""

from __future__ import annotations

__all__ = ["BackendNotFound", "OptionError", "ProblemError", "QPMPCError", "SolveFailed"]


class QPMPCError(Exception):
    """Base class of every qpmpc error."""


class ProblemError(QPMPCError, ValueError):
    """Problem data are malformed: the message names the field, what was expected and what came."""


class OptionError(ProblemError, TypeError):
    """A solver option is unknown to the backend, or one it cannot honour: the message names it."""


class BackendNotFound(QPMPCError, ImportError):
    """A solver backend is not installed: the message names the extra to install."""


class SolveFailed(QPMPCError, RuntimeError):
    """A solve did not succeed and ``raise_on_failure`` was set; ``solution`` holds the status."""

    def __init__(self, message: str, solution: object) -> None:
        super().__init__(message)
        self.solution = solution
