"""The closed loop's offset-free estimate: how far the comfort band moves (docs/design.md §6, step 2).

:class:`BandShift` holds one of two estimates, or none:

* ``offset_gain > 0``: the zone temperatures the last plan predicted minus the measured ones,
  filtered (``b ← b + g·(error − b)``, clipped to ±3 K), shift the comfort band;
* ``estimator``: a :class:`qpmpc.estimation.OffsetEstimator` filters the residual of the last
  one-step prediction and the band moves by minus its horizon response.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpmpc.errors import ProblemError
from qpmpc.loop.formulation import CaseFormulation

__all__ = ["BandShift"]


class BandShift:
    """The comfort-band shift of a closed loop, updated from each step's measurement.

    Parameters
    ----------
    formulation : CaseFormulation
    lags : (p, q, r)
        Lags of the prediction model (an estimator's model must have them).
    offset_gain : float
        Gain of the filtered shift in [0, 1] (0 = off).
    estimator : qpmpc.estimation.OffsetEstimator, optional
        Not combined with ``offset_gain``.

    Raises
    ------
    ProblemError
        ``estimator`` is not an ``OffsetEstimator``, its model does not match the formulation's
        signals and ``lags``, or it comes with ``offset_gain > 0``.
    """

    def __init__(self, formulation: CaseFormulation, lags: tuple[int, int, int], offset_gain: float,
                 estimator: Any = None) -> None:
        f = formulation
        if estimator is not None:
            from qpmpc.estimation import OffsetEstimator

            if not isinstance(estimator, OffsetEstimator):
                raise ProblemError(
                    f"estimator: expected a qpmpc.estimation.OffsetEstimator, got {type(estimator).__name__}")
            em = estimator.model
            if (em.ny, em.nu, em.nd) != (f.ny, f.nu, f.nd) or (em.p, em.q, em.r) != tuple(lags):
                raise ProblemError(f"estimator: expected a model with (ny, nu, nd) = {(f.ny, f.nu, f.nd)} and lags "
                                   f"{tuple(lags)}, got {(em.ny, em.nu, em.nd)} and {(em.p, em.q, em.r)}")
            if offset_gain > 0:
                raise ProblemError(
                    "offset_gain: expected 0 with an estimator (the estimator replaces the filtered shift)")
        self._f, self._gain, self._estimator = f, offset_gain, estimator
        self._comfort_idx = list(f.comfort_indices)
        self._bias = np.zeros(len(self._comfort_idx))
        #: The last plan's predicted ``y[1]`` in physical units (``None``: no plan).
        self.predicted: NDArray[np.float64] | None = None

    @property
    def has_estimator(self) -> bool:
        """Whether an estimator predicts each step (it needs :meth:`predict` after the advance)."""
        return self._estimator is not None

    def update(self, t: int, y_now: NDArray[np.float64]) -> None:
        """Take in step ``t``'s measurement ``y_now`` (physical units)."""
        if self._estimator is not None and t > 0:
            self._estimator.update(y_now)
        if self._gain > 0 and self.predicted is not None:
            idx = self._comfort_idx
            err = self.predicted[idx] - y_now[idx]
            if np.isfinite(err).all():
                self._bias = np.clip(self._bias + self._gain * (err - self._bias), -3.0, 3.0)

    def shift(self) -> NDArray[np.float64] | None:
        """Return the comfort-band shift over the horizon (``None``: no shift)."""
        shift = self._bias if self._gain > 0 else None
        if self._estimator is not None:
            shift = -self._estimator.response(self._f.horizon)[:, self._comfort_idx]
        return shift

    def predict(self, lags: tuple[NDArray[np.float64], ...], u: NDArray[np.float64], d0: NDArray[np.float64]) -> None:
        """Predict the next measurement from the lag arrays ``(y, u, d)``, the applied ``u`` and ``d0``."""
        if self._estimator is not None:
            self._estimator.predict(*lags, u, d0)
