"""The closed loop's forecast source and request retries (docs/design.md §6, step 3).

:class:`ForecastSource` asks the emulator for the formulation's forecast points each step; a
request lost to a connection error reuses the previous forecast shifted by one step.
:func:`retry` repeats a request lost to a connection error with exponential backoff.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpmpc.loop.formulation import CaseFormulation

__all__ = ["PLOT_POINTS", "ForecastSource", "retry"]

#: Forecast and weather points recorded for the plots (when the case has them).
PLOT_POINTS = ("TDryBul", "HGloHor")


def retry(call: Callable[[], Any], faults: Counter[str], key: str, retries: int, wait_s: float) -> Any:
    """Call, retrying on connection errors (``OSError``, incl. requests' and our client's)."""
    for attempt in range(retries + 1):
        try:
            return call()
        except OSError:
            faults[key] += 1
            if attempt == retries:
                raise
            time.sleep(wait_s * 2**attempt)
    raise AssertionError("unreachable")  # pragma: no cover


class ForecastSource:
    """Forecasts of a formulation's points (and the plot points) over its horizon, one per step.

    Parameters
    ----------
    emulator : cases.Emulator
        Anything with ``get_forecast(points, horizon_s, interval_s)``.
    formulation : CaseFormulation
    faults, messages : Counter, list
        Where the source counts its faults (``forecast_connection_error``, ``forecast_reused``) and
        writes its messages.
    retries, retry_wait_s : int, float
        Retries (exponential backoff) of a request lost to a connection error.
    """

    def __init__(self, emulator: Any, formulation: CaseFormulation, faults: Counter[str], messages: list[str],
                 retries: int, retry_wait_s: float) -> None:
        f = formulation
        self._emulator, self._f = emulator, f
        self._faults, self._messages = faults, messages
        self._retries, self._wait_s = retries, retry_wait_s
        self.points = list(f.forecast_points) + [n for n in PLOT_POINTS if n not in f.forecast_points]
        self._has_clock = bool(f.clock_disturbances)
        #: The forecast of the last step (``None`` before the first).
        self.last: dict[str, NDArray[np.float64]] | None = None

    def get(self, t: int, t0_s: float) -> dict[str, NDArray[np.float64]]:
        """Return the forecast for step ``t`` starting at ``t0_s`` (the previous one shifted if lost).

        Raises
        ------
        OSError
            The request failed after its retries and there is no previous forecast to shift.
        """
        f = self._f
        try:
            fc_raw = retry(lambda: self._emulator.get_forecast(self.points, f.forecast_horizon_s, f.step_s),
                           self._faults, "forecast_connection_error", self._retries, self._wait_s)
            fc = {k: np.asarray(v, dtype=np.float64) for k, v in fc_raw.items()}
            if self._has_clock and "time" not in fc:
                fc["time"] = t0_s + f.step_s * np.arange(f.horizon + 1)
        except OSError as exc:
            if self.last is None:
                raise
            self._faults["forecast_reused"] += 1
            self._messages.append(f"step {t}: forecast lost ({exc}); previous forecast shifted")
            # values repeat the last one; the time axis moves on (the clock signals stay exact)
            fc = {k: np.concatenate([v[1:], v[-1:] + f.step_s if k == "time" else v[-1:]])
                  for k, v in self.last.items()}
        self.last = fc
        return fc
