"""The one emulator interface shared by the embedded emulators and the remote client.

Method names follow BOPTEST's worker handlers (``ibpsa/project1-boptest:testcase.py``);
arguments and return values are exactly BOPTEST's JSON ``payload`` objects, so code written
against :class:`Emulator` runs unchanged on an embedded emulator, on the real BOPTEST web
service, or on our BOPTEST-compatible server.

Conventions
-----------
* Every method returns the BOPTEST ``payload`` (plain ``dict``/``list``/``float``).
* The BOPTEST ``message`` of the most recent call is kept in ``last_message`` (for instance the
  clipping warning of ``advance``).  Clipping additionally emits :class:`BoptestWarning`.
* A BOPTEST error (HTTP 400 or 500) raises :class:`BoptestError` carrying ``status``,
  ``message`` and ``payload``: never a silent ``None``.
* Times are seconds of the year (``time``), steps and horizons are seconds.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

__all__ = ["BoptestError", "BoptestWarning", "Emulator"]


class BoptestError(RuntimeError):
    """A BOPTEST request failed (status 400 for bad input, 500 for a simulation failure).

    Attributes
    ----------
    status : int
        BOPTEST/HTTP status code (400, 404 or 500).
    message : str
        BOPTEST's message, e.g. ``"Unexpected input variable: time."``.
    payload : Any
        BOPTEST's payload on error (usually ``None``; a traceback text for 500).
    """

    def __init__(self, status: int, message: str, payload: Any = None) -> None:
        super().__init__(f"BOPTEST error {status}: {message}")
        self.status = int(status)
        self.message = str(message)
        self.payload = payload


class BoptestWarning(UserWarning):
    """A request succeeded with a BOPTEST warning (e.g. an input value clipped to its bounds)."""


@runtime_checkable
class Emulator(Protocol):
    """A BOPTEST test case: embedded emulator or remote test, behind the same methods.

    ``advance`` takes any subset of ``<name>_u`` / ``<name>_activate`` keys. Overrides are
    sticky until set to 0 or until the test is re-initialised; out-of-range ``_u`` values are
    clipped with a warning; unknown keys raise ``BoptestError(400, "Unexpected input
    variable: <key>.")``.
    """

    last_message: str

    def get_name(self) -> dict[str, str]: ...
    def get_version(self) -> dict[str, str]: ...
    def get_step(self) -> float: ...
    def set_step(self, step: float) -> dict[str, float]: ...
    def initialize(
        self, start_time: float, warmup_period: float, final_time: float | None = None
    ) -> dict[str, float]: ...
    def advance(self, u: Mapping[str, Any] | None = None) -> dict[str, float]: ...
    def get_inputs(self) -> dict[str, dict[str, Any]]: ...
    def get_measurements(self) -> dict[str, dict[str, Any]]: ...
    def get_forecast_points(self) -> dict[str, dict[str, Any]]: ...
    def get_forecast(
        self, point_names: Sequence[str], horizon: float, interval: float
    ) -> dict[str, list[float]]: ...
    def get_results(
        self, point_names: Sequence[str], start_time: float, final_time: float
    ) -> dict[str, list[float]]: ...
    def get_scenario(self) -> dict[str, Any]: ...
    def set_scenario(self, scenario: Mapping[str, Any]) -> dict[str, Any]: ...
    def get_kpis(self) -> dict[str, float | None]: ...
    def stop(self) -> None: ...
