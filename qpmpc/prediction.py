r"""A prediction-matrix model: ``Y = G U + ψ`` over the horizon (condensed form only).

This is how a surrogate whose state cannot be written as ARX lags (an LSTM's hidden state)
enters the QP: linearised at :math:`\bar U` with rollout :math:`\bar Y`,
:math:`Y \approx \bar Y + G (U - \bar U)`, i.e. ``G`` and ``ψ = Ȳ - G Ū``.
``G`` must be causal (``∂y[t+1]/∂u[k] = 0`` for ``k > t``), the pattern of the condensed QP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpmpc._validate import as_array
from qpmpc.errors import ProblemError

__all__ = ["Prediction"]


@dataclass(frozen=True, eq=False)
class Prediction:
    """Affine prediction ``y[1..N] = G·vec(u[0..N-1]) + ψ``.

    Parameters
    ----------
    G : array_like
        ``(N·ny, N·nu)``, row ``t·ny + i`` is ``∂y[t+1, i]/∂u``, column ``k·nu + j`` is ``u[k, j]``.
    psi : array_like
        ``(N, ny)`` free part.

    Examples
    --------
    >>> p = Prediction.linearized(G=np.eye(2), y_bar=[[1.0], [2.0]], u_bar=[[0.5], [0.5]])
    >>> p.psi.ravel().tolist(), p.horizon
    ([0.5, 1.5], 2)
    """

    G: NDArray[np.float64]
    psi: NDArray[np.float64]

    def __post_init__(self) -> None:
        psi = as_array("psi", self.psi, (None, None))
        N, ny = psi.shape
        G = as_array("G", self.G, (N * ny, None))
        if G.shape[1] % N:
            raise ProblemError(f"G: expected N·nu = {N}·nu columns, got {G.shape[1]}")
        nu = G.shape[1] // N
        blocks = G.reshape(N, ny, N, nu)
        later = np.triu(np.ones((N, N), bool), k=1)  # u[k] with k > t cannot move y[t+1]
        if np.any(blocks[:, :, :, :][later[:, None, :, None].repeat(ny, 1).repeat(nu, 3)] != 0):
            raise ProblemError("G: expected a causal prediction matrix (∂y[t+1]/∂u[k] = 0 for k > t)")
        object.__setattr__(self, "G", G)
        object.__setattr__(self, "psi", psi)

    @classmethod
    def linearized(cls, G: ArrayLike, y_bar: ArrayLike, u_bar: ArrayLike) -> Prediction:
        """From a linearisation at ``(Ū, Ȳ)``: ``ψ = Ȳ - G Ū``."""
        G = np.asarray(G, dtype=np.float64)
        y_bar = np.asarray(y_bar, dtype=np.float64)
        u_bar = np.asarray(u_bar, dtype=np.float64)
        return cls(G, y_bar - (G @ u_bar.ravel()).reshape(y_bar.shape))

    @property
    def horizon(self) -> int:
        return int(self.psi.shape[0])

    @property
    def ny(self) -> int:
        return int(self.psi.shape[1])

    @property
    def nu(self) -> int:
        return int(self.G.shape[1] // self.horizon)
