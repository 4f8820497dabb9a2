r"""Offset-free estimation: a Kalman filter on a disturbance augmentation of an ARX model.

A prediction model is never exact: a zone model misses a heat gain, a sensor reads high, a
linearisation drifts. Without correction the MPC then settles with an offset from its comfort
band. The standard remedy (Muske & Badgwell 2002, Pannocchia & Rawlings 2003) augments the model
with an integrating disturbance and estimates it from the measurements. For an ARX model

.. math::

    y[t+1] = \sum_i A_i y[t-i] + \sum_j B_j u[t-j] + \sum_k C_k d[t-k] + e + S\,\delta[t],
    \qquad \delta[t+1] = \delta[t] + w[t]

with ``S`` selecting the disturbed outputs. The ARX's state (its lag history) is measured, so
the augmented state is ``δ`` alone and the filter is a Kalman filter on the random walk ``δ``
observed through the one-step residual ``r[t] = y[t] - ŷ[t | t-1] = S δ + v``
(:class:`KalmanFilter`, generic; :class:`OffsetEstimator`, the ARX augmentation).

Using the estimate
------------------
Over the horizon the disturbance is held constant, and the model's prediction moves by the
free response of the ARX to ``δ̂`` injected at every step (:meth:`OffsetEstimator.response`,
independent of the inputs because the model is linear). The predicted *plant* output is
``y_model + Δy``, so a bound ``lo ≤ y ≤ hi`` on the plant is ``lo − Δy ≤ y_model ≤ hi − Δy``
on the model: the QP keeps its matrices and only its bounds move. For a constant disturbance
and a stable model this removes the steady-state offset exactly (tested against a plant with a
known offset and a known unmeasured step disturbance, ``tests/qpmpc/test_estimation.py``).

Example
-------
>>> import numpy as np
>>> from qpmpc import ARXModel
>>> m = ARXModel(A=[[[0.8]]], B=[[[0.5]]], C=np.zeros((1, 1, 0)))
>>> est = OffsetEstimator(m, noise_ratio=1e3)
>>> for _ in range(40):  # the plant has an extra constant +0.3 per step
...     y = est.predict([[20.0]], [[1.0]], np.zeros((0, 0)), [1.0], np.zeros(0)) + 0.3
...     _ = est.update(y)
>>> round(float(est.delta[0]), 3), est.response(3)[:, 0].round(3).tolist()
(0.3, [0.3, 0.54, 0.732])
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpmpc.arx import ARXModel
from qpmpc.errors import ProblemError

__all__ = ["KalmanFilter", "OffsetEstimator"]


def _matrix(name: str, v: ArrayLike, shape: tuple[int, int]) -> NDArray[np.float64]:
    a = np.asarray(v, dtype=np.float64)
    if a.ndim == 0:
        a = a * np.eye(shape[0]) if shape[0] == shape[1] else np.full(shape, float(a))
    if a.shape != shape or not np.isfinite(a).all():
        raise ProblemError(f"{name}: expected a finite {shape} matrix, got shape {a.shape}")
    return a


class KalmanFilter:
    """Linear Kalman filter ``x[t+1] = F x[t] + g[t] + w``, ``z[t] = H x[t] + v``.

    Parameters
    ----------
    F : array_like
        ``(n, n)`` transition.
    H : array_like
        ``(m, n)`` measurement matrix.
    Q, R : array_like
        Process ``(n, n)`` and measurement ``(m, m)`` noise covariances (scalars: multiples of I).
    x0 : array_like, optional
        Initial estimate (default zero).
    P0 : array_like, optional
        Initial covariance (default ``Q·1e2``, an uninformed start).
    """

    def __init__(self, F: ArrayLike, H: ArrayLike, Q: ArrayLike, R: ArrayLike, x0: ArrayLike | None = None,
                 P0: ArrayLike | None = None) -> None:
        Fm = np.asarray(F, dtype=np.float64)
        if Fm.ndim != 2 or Fm.shape[0] != Fm.shape[1]:
            raise ProblemError(f"F: expected a square matrix, got shape {Fm.shape}")
        n = Fm.shape[0]
        Hm = np.asarray(H, dtype=np.float64)
        if Hm.ndim != 2 or Hm.shape[1] != n:
            raise ProblemError(f"H: expected an (m, {n}) matrix, got shape {Hm.shape}")
        m = Hm.shape[0]
        self.F, self.H = _matrix("F", Fm, (n, n)), _matrix("H", Hm, (m, n))
        self.Q, self.R = _matrix("Q", Q, (n, n)), _matrix("R", R, (m, m))
        for name, a in (("Q", self.Q), ("R", self.R)):
            if np.linalg.eigvalsh(0.5 * (a + a.T)).min() < -1e-12:
                raise ProblemError(f"{name}: expected a positive semidefinite covariance")
        self.x = np.zeros(n) if x0 is None else np.asarray(x0, dtype=np.float64).reshape(n).copy()
        self.P = 1e2 * self.Q.copy() if P0 is None else _matrix("P0", P0, (n, n)).copy()

    def predict(self, g: ArrayLike | None = None) -> NDArray[np.float64]:
        """Time update ``x ← F x + g``, ``P ← F P Fᵀ + Q``; returns the predicted state."""
        self.x = self.F @ self.x + (0.0 if g is None else np.asarray(g, dtype=np.float64))
        self.P = self.F @ self.P @ self.F.T + self.Q
        return self.x

    def update(self, z: ArrayLike, mask: ArrayLike | None = None) -> NDArray[np.float64]:
        """Update with the measurement ``z``; entries that are NaN (or ``mask`` False) are skipped.

        Returns the innovation (NaN where skipped).
        """
        zz = np.asarray(z, dtype=np.float64).reshape(-1)
        if zz.shape != (self.H.shape[0],):
            raise ProblemError(f"z: expected {self.H.shape[0]} measurements, got {zz.shape}")
        ok = np.isfinite(zz) if mask is None else (np.asarray(mask, dtype=bool) & np.isfinite(zz))
        innov = np.full(zz.shape, np.nan)
        if not ok.any():
            return innov
        H, R = self.H[ok], self.R[np.ix_(ok, ok)]
        nu = zz[ok] - H @ self.x
        S = H @ self.P @ H.T + R
        K = np.linalg.solve(S.T, H @ self.P.T).T
        self.x = self.x + K @ nu
        ImKH = np.eye(self.x.size) - K @ H
        self.P = ImKH @ self.P @ ImKH.T + K @ R @ K.T  # Joseph form: stays symmetric PSD
        innov[ok] = nu
        return innov

    @property
    def gain(self) -> NDArray[np.float64]:
        """The gain of the next :meth:`predict` + :meth:`update` cycle (all measurements)."""
        P = self.F @ self.P @ self.F.T + self.Q
        S = self.H @ P @ self.H.T + self.R
        return cast("NDArray[np.float64]", np.linalg.solve(S.T, self.H @ P.T).T)  # float64 operands


class OffsetEstimator:
    """Integrating-disturbance estimator of an ARX model (module docstring).

    Parameters
    ----------
    model : ARXModel
        The prediction model (LTI; an LTV model's first step is used for the response).
    outputs : sequence of int, optional
        Outputs with a disturbance (default all).
    noise_ratio : float
        ``Q/R`` of each disturbance's random walk against its measurement noise: the larger, the
        faster ``δ̂`` follows the residual: the steady-state gain is ``K = P/(P+1)`` with
        ``P = (ρ + √(ρ² + 4ρ))/2``, e.g. ``ρ = 0.1`` gives ``K ≈ 0.27``, ``ρ → ∞`` gives ``K → 1``.
    gain : float, optional
        A fixed gain in ``(0, 1]`` instead (a steady-state filter ``δ̂ ← δ̂ + K (r − δ̂)``).
    limit : float
        ``|δ̂|`` is clipped to this (units of the outputs) so that one bad measurement cannot
        move the bounds far.
    """

    def __init__(self, model: ARXModel, outputs: Sequence[int] | None = None, *, noise_ratio: float = 0.1,
                 gain: float | None = None, limit: float = math.inf) -> None:
        if not isinstance(model, ARXModel):
            raise ProblemError(f"model: expected a qpmpc.ARXModel, got {type(model).__name__}")
        idx = list(range(model.ny)) if outputs is None else [int(i) for i in outputs]
        if not idx or any(i < 0 or i >= model.ny for i in idx) or len(set(idx)) != len(idx):
            raise ProblemError(f"outputs: expected distinct indices in [0, {model.ny}), got {outputs!r}")
        if not (isinstance(noise_ratio, (int, float)) and math.isfinite(noise_ratio) and noise_ratio > 0):
            raise ProblemError(f"noise_ratio: expected a positive finite number, got {noise_ratio!r}")
        if gain is not None and not (isinstance(gain, (int, float)) and 0.0 < gain <= 1.0):
            raise ProblemError(f"gain: expected a number in (0, 1], got {gain!r}")
        if not (isinstance(limit, (int, float)) and limit > 0):
            raise ProblemError(f"limit: expected a positive number, got {limit!r}")
        self.model = model
        self.outputs = tuple(idx)
        self.fixed_gain = None if gain is None else float(gain)
        self.limit = float(limit)
        n = len(idx)
        self.filter = KalmanFilter(np.eye(n), np.eye(n), float(noise_ratio), 1.0)
        self._pending: NDArray[np.float64] | None = None
        self._A = model.at(0)[0] if model.time_varying else model.A

    @property
    def delta(self) -> NDArray[np.float64]:
        """``(ny,)`` the disturbance estimate (zero on outputs without one)."""
        out = np.zeros(self.model.ny)
        out[list(self.outputs)] = np.clip(self.filter.x, -self.limit, self.limit)
        return out

    def predict(self, y_past: ArrayLike, u_past: ArrayLike, d_past: ArrayLike, u: ArrayLike, d: ArrayLike
                ) -> NDArray[np.float64]:
        """Predict ``ŷ[t+1 | t]`` with the model (without ``δ̂``), kept for the next :meth:`update`.

        The one-step prediction for the applied input ``u (nu,)`` and disturbance ``d (nd,)`` from
        the histories (as :meth:`ARXModel.simulate`). A non-finite entry anywhere leaves nothing
        pending.
        """
        try:
            y1 = self.model.simulate(y_past, u_past, d_past, np.reshape(u, (1, -1)), np.reshape(d, (1, -1)))[0]
        except (ValueError, ProblemError):
            y1 = np.full(self.model.ny, np.nan)
        self._pending = y1 if np.isfinite(y1).all() else None
        return y1

    def update(self, y: ArrayLike) -> NDArray[np.float64]:
        """Filter the residual of the measurement ``y (ny,)`` against the pending prediction.

        Returns :attr:`delta` (unchanged when no prediction is pending or ``y`` is not finite).
        """
        yy = np.asarray(y, dtype=np.float64).reshape(-1)
        if yy.shape != (self.model.ny,):
            raise ProblemError(f"y: expected {self.model.ny} measured outputs, got shape {yy.shape}")
        if self._pending is None:
            return self.delta
        r = (yy - self._pending)[list(self.outputs)]
        self._pending = None
        if self.fixed_gain is not None:
            ok = np.isfinite(r)
            self.filter.x = np.where(
                ok, self.filter.x + self.fixed_gain * (np.where(ok, r, 0.0) - self.filter.x), self.filter.x
            )
        else:
            self.filter.predict()
            self.filter.update(r)
        self.filter.x = np.clip(self.filter.x, -self.limit, self.limit)
        return self.delta

    def response(self, horizon: int) -> NDArray[np.float64]:
        """``(N, ny)`` shift ``Δy[1..N]`` of the model's prediction by the constant ``δ̂``.

        The free response of the output lags to ``δ̂`` added at every step (inputs do not enter).
        """
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ProblemError(f"horizon: expected a positive integer, got {horizon!r}")
        A = self._A
        p, ny = A.shape[0], A.shape[1]
        hist = [np.zeros(ny) for _ in range(p)]
        delta = self.delta
        out = np.empty((int(horizon), ny))
        for t in range(int(horizon)):
            y = delta.copy()
            for i in range(p):
                y += A[i] @ hist[-1 - i]
            hist.append(y)
            out[t] = y
        return out
