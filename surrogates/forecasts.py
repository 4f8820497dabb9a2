"""Forecast helpers of data generation: which points an emulator is asked for, and their arrays."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from surrogates.errors import SurrogateError


def _forecast_names(names: Sequence[str]) -> list[str]:
    """Return the forecast points among ``names`` (what an emulator is asked for): all but the clock signals."""
    from cases.clock import split_names

    return split_names(names)[0]


def _forecast_arrays(fc: Mapping[str, Any], dists: Sequence[str], extra: Sequence[str], start_s: NDArray[np.float64]
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return ``(T, nd)`` disturbances and ``(T, ne)`` extra points of one trajectory.

    They come from its forecast ``fc``; clock signals among ``dists`` from the step start times
    ``start_s (T,)``.
    """
    from cases.clock import clock_values, is_clock_signal

    T = len(start_s)
    short = {n: len(fc[n]) for n in [*dists, *extra] if not is_clock_signal(n) and len(fc[n]) < T}
    if short:
        raise SurrogateError(f"forecast: expected {T} values of each point (one per step), received {short}")
    d = np.empty((T, len(dists)))
    for j, n in enumerate(dists):
        d[:, j] = clock_values([n], start_s)[:, 0] if is_clock_signal(n) else np.asarray(fc[n][:T], dtype=np.float64)
    e = np.array([fc[n][:T] for n in extra], dtype=np.float64).T.reshape(T, len(extra))
    return d, e
