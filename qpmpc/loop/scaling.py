r"""Output scaling of the QP: ``y' = s ⊙ y`` (e.g. powers in kW instead of W).

Solvers, first-order ones above all, converge far better when the variables are of similar
magnitude. A diagonal change of output units leaves the MPC problem the same:

.. math::

    A'_i = S A_i S^{-1},\quad B'_j = S B_j,\quad C'_k = S C_k,\quad e' = S e,\quad
    c'_y = S^{-1} c_y,\quad G' = (I_N \otimes S)\, G,\quad \psi' = S \psi

with ``S = diag(s)``; bounds on a scaled output scale with it.

Example
-------
>>> import numpy as np
>>> from qpmpc import ARXModel
>>> m = ARXModel(A=[[[0.9, 0.0], [0.0, 0.5]]], B=[[[1.0], [1000.0]]], C=[[[0.0], [0.0]]])
>>> scale_arx(m, np.array([1.0, 1e-3])).B[0].ravel().tolist()
[1.0, 1.0]
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpmpc.arx import ARXModel
from qpmpc.errors import ProblemError
from qpmpc.prediction import Prediction

__all__ = ["ScaledModel", "scale_arx"]


def scale_arx(model: ARXModel, s: NDArray[np.float64]) -> ARXModel:
    """Return the ARX model of ``y' = s ⊙ y`` (LTI or LTV)."""
    if model.e is None:  # not reached: ARXModel.__post_init__ fills ``e`` with zeros
        raise ProblemError("model.e: expected the validated offset array of an ARXModel, got None")
    ratio = s[:, None] / s[None, :]
    return ARXModel(model.A * ratio, model.B * s[:, None], model.C * s[:, None], model.e * s)


class ScaledModel:
    """A :class:`~qpmpc.sqp.Linearizable` model seen in scaled outputs ``y' = s ⊙ y``.

    ``rollout``, ``linearize`` (ARX or :class:`~qpmpc.prediction.Prediction`), ``rollout_vjp`` and
    ``arx_skeleton`` of the wrapped model, translated; ``form`` is passed through.
    """

    def __init__(self, inner: Any, scale: NDArray[np.float64]) -> None:
        self.inner = inner
        self.scale = np.asarray(scale, dtype=np.float64)
        self.form = getattr(inner, "form", "sparse")
        if hasattr(inner, "rollout_vjp"):
            self.rollout_vjp = self._rollout_vjp

    def rollout(self, y_past: NDArray[np.float64], u_past: NDArray[np.float64], d_past: NDArray[np.float64],
                u: NDArray[np.float64], d: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.inner.rollout(y_past / self.scale, u_past, d_past, u, d) * self.scale

    def linearize(self, y_past: NDArray[np.float64], u_past: NDArray[np.float64], d_past: NDArray[np.float64],
                  u: NDArray[np.float64], d: NDArray[np.float64]) -> ARXModel | Prediction:
        lin = self.inner.linearize(y_past / self.scale, u_past, d_past, u, d)
        if isinstance(lin, Prediction):
            N = lin.psi.shape[0]
            rows = np.tile(self.scale, N)
            return Prediction(lin.G * rows[:, None], lin.psi * self.scale)
        return scale_arx(lin, self.scale)

    def _rollout_vjp(self, y_past: NDArray[np.float64], u_past: NDArray[np.float64], d_past: NDArray[np.float64],
                     u: NDArray[np.float64], d: NDArray[np.float64], gy: ArrayLike) -> NDArray[np.float64]:
        return self.inner.rollout_vjp(y_past / self.scale, u_past, d_past, u, d, np.asarray(gy) * self.scale)

    def arx_skeleton(self) -> ARXModel:
        return scale_arx(self.inner.arx_skeleton(), self.scale)
