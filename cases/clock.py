r"""Derived disturbances: the time of day, computed from the simulation time.

BOPTEST's forecast points carry weather, gains, occupancy, prices and comfort bounds, but not
the clock, and the cases' own controllers switch modes at fixed hours (multizone: warm-up /
pre-cool 05:30-06:00, occupied 06:00-19:00). A surrogate that sees the time of day can learn
those switches. The clock is known in advance like a forecast, so it is offered as two more
disturbance names, derived from the absolute simulation time ``t`` (s since 1 January 00:00,
BOPTEST's ``time``) of each step's start:

.. math::

    \mathrm{tod\_sin}(t) = \sin\!\Big(2\pi\,\frac{t \bmod 86400}{86400}\Big), \qquad
    \mathrm{tod\_cos}(t) = \cos\!\Big(2\pi\,\frac{t \bmod 86400}{86400}\Big)

(unit ``"1"``): 00:00 gives ``(0, 1)``, 06:00 ``(1, 0)``, 12:00 ``(0, -1)``, 18:00 ``(-1, 0)``.

They are never requested from an emulator: data generation
(:func:`surrogates.generate_dataset`), :func:`surrogates.with_time_of_day` and the closed loop
(:meth:`qpmpc.loop.CaseFormulation.step_data`) compute them with :func:`clock_values`.

Example
-------
>>> from cases.clock import TIME_OF_DAY, clock_values
>>> TIME_OF_DAY
('tod_sin', 'tod_cos')
>>> (clock_values(TIME_OF_DAY, [0.0, 6 * 3600.0, 86400.0 + 12 * 3600.0]).round(12) + 0.0).tolist()
[[0.0, 1.0], [1.0, 0.0], [0.0, -1.0]]
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cases.specs import CaseSpec, PointSpec

__all__ = [
    "CLOCK_SIGNALS",
    "DAY_S",
    "TIME_OF_DAY",
    "clock_values",
    "disturbance_points",
    "is_clock_signal",
    "split_names",
]

#: Seconds per day, the period of the time-of-day signals.
DAY_S = 86400.0

#: The time-of-day disturbance names, in the order :func:`surrogates.with_time_of_day` appends them.
TIME_OF_DAY: tuple[str, ...] = ("tod_sin", "tod_cos")

#: Every derived clock signal: name -> unit and description (like a BOPTEST forecast point).
CLOCK_SIGNALS: Mapping[str, PointSpec] = MappingProxyType({
    "tod_sin": PointSpec("tod_sin", "1", "Time of day, sin(2*pi*(t mod 86400)/86400) of the step's start time t (s)"),
    "tod_cos": PointSpec("tod_cos", "1", "Time of day, cos(2*pi*(t mod 86400)/86400) of the step's start time t (s)"),
})

_FUNCTIONS = {"tod_sin": np.sin, "tod_cos": np.cos}


def is_clock_signal(name: str) -> bool:
    """Whether ``name`` is a derived clock signal (computed from time, not a forecast point)."""
    return name in CLOCK_SIGNALS


def clock_values(names: Sequence[str], time_s: ArrayLike) -> NDArray[np.float64]:
    r"""Values of the clock signals ``names`` at the times ``time_s``.

    Parameters
    ----------
    names : sequence of str
        Clock signal names (:data:`CLOCK_SIGNALS`), in the column order wanted.
    time_s : array_like
        Absolute simulation times (s since 1 January 00:00), any shape ``S``; for a disturbance
        ``d[t]`` the start time of step ``t``.

    Returns
    -------
    ndarray
        Shape ``S + (len(names),)``: ``sin`` / ``cos`` of
        :math:`2\pi (t \bmod 86400) / 86400`.

    Raises
    ------
    ValueError
        For a name that is not a clock signal, or non-finite times.
    """
    names = [names] if isinstance(names, str) else list(names)
    bad = [n for n in names if n not in CLOCK_SIGNALS]
    if bad:
        raise ValueError(f"names: expected clock signals {list(CLOCK_SIGNALS)}, received unknown {bad}")
    t = np.asarray(time_s, dtype=np.float64)
    if not np.isfinite(t).all():
        raise ValueError(f"time_s: expected finite times (s), received {t[~np.isfinite(t)][:3].tolist()}")
    phase = 2.0 * np.pi * (t % DAY_S) / DAY_S
    out = np.empty(t.shape + (len(names),))
    for j, n in enumerate(names):
        out[..., j] = _FUNCTIONS[n](phase)
    return out


def disturbance_points(spec: CaseSpec) -> Mapping[str, PointSpec]:
    """Return every name a model of ``spec``'s case may take as a disturbance.

    These are the case's forecast points (BOPTEST order) followed by the derived clock signals.
    """
    return MappingProxyType({**dict(spec.forecast_points), **dict(CLOCK_SIGNALS)})


def split_names(names: Iterable[str]) -> tuple[list[str], list[str]]:
    """``(forecast point names, clock signal names)`` of ``names``, each in the given order."""
    names = list(names)
    return [n for n in names if n not in CLOCK_SIGNALS], [n for n in names if n in CLOCK_SIGNALS]
