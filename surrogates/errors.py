"""Errors of the surrogates package (each is also a built-in exception type)."""

from __future__ import annotations

__all__ = ["NotFittedError", "SurrogateError"]


class SurrogateError(ValueError):
    """Invalid input to a surrogate: the message names the field, what was expected and what was received."""


class NotFittedError(SurrogateError, AttributeError):
    """A surrogate was used before :meth:`~surrogates.Surrogate.fit` or :func:`~surrogates.load`."""
