r"""Units at the seam: the backend solves a row- and column-scaled QP, answers come back in the user's units.

A building QP mixes quantities of very different sizes: temperatures in K next to valve positions in
[0, 1], outputs in W or in MW, comfort penalties of 1e3 on slacks without curvature. A first-order
solver (OSQP) stops on tolerances relative to the largest entries and converges at a rate set by the
conditioning, so the units the user picks decide whether it returns a certified answer (measured:
``benchmarks/RESULTS.md``). The backend is therefore handed

.. math::

    \hat P = E P E, \quad \hat q = E q, \quad \hat A = D A E, \quad \hat l = D l, \quad \hat u = D u
    \qquad (z = E \hat z, \; y = D \hat y)

with ``D`` and ``E`` positive diagonals from a Ruiz equilibration of the KKT matrix ``[P Aᵀ; A 0]``
in which a column without curvature (a slack, an output without tracking: no entry of ``P``)
counts its linear cost ``|q_j|`` as its size; without that, a slack penalised by 1e3 keeps a column
1e3 times larger than the rest and OSQP stalls (the ``units`` family of the property test). The
scales are fixed at setup from the matrices and the first step's ``q``, so the sparsity and the
finite sides never change and an update is one elementwise product per vector; the answer maps
back with ``z = E ẑ``, ``y = D ŷ``, so the certificate and the caller see the user's QP only.
The objective is not scaled (``c = 1``): the backend's dual tolerance keeps its meaning.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from qpmpc.qp import QP

__all__ = ["ITERATIONS", "SeamScaling"]

#: Ruiz iterations (OSQP's own default is 10; a few more settle the KKT norms to within 1 %)
ITERATIONS = 15
#: the range each diagonal entry is kept in (as OSQP does)
_MIN_SCALE, _MAX_SCALE = 1e-4, 1e4


def _col_max(M: sp.csc_matrix) -> NDArray[np.float64]:
    """Largest absolute value of each column (0 for an empty column)."""
    out = np.zeros(M.shape[1])
    nz = np.flatnonzero(np.diff(M.indptr))
    if nz.size:
        out[nz] = np.maximum.reduceat(np.abs(M.data), M.indptr[nz])
    return out


def _inv_sqrt(norm: NDArray[np.float64]) -> NDArray[np.float64]:
    """``1/√norm`` with the norm clipped to the allowed range; 1 for an empty (zero) row or column."""
    return 1.0 / np.sqrt(np.clip(np.where(norm > 0.0, norm, 1.0), _MIN_SCALE, _MAX_SCALE))


@dataclass(frozen=True, eq=False)
class SeamScaling:
    """The row and column scales of one solver's QPs (see the module docstring).

    Attributes
    ----------
    D : ndarray
        ``(m,)`` row scales (positive).
    E : ndarray
        ``(n,)`` column scales (positive).

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> from qpmpc import QP
    >>> qp = QP(sp.csc_matrix(np.diag([1e4, 1.0])), np.zeros(2), sp.csc_matrix(np.diag([1e2, 1.0])),
    ...         np.zeros(2), np.ones(2))
    >>> s = SeamScaling.of(qp)
    >>> hat = s.qp(qp)
    >>> np.round(hat.P.diagonal(), 3).tolist(), np.round(hat.A.diagonal(), 3).tolist()
    ([1.0, 1.0], [1.0, 1.0])
    """

    D: NDArray[np.float64]
    E: NDArray[np.float64]
    _A_mult: NDArray[np.float64]
    _P_mult: NDArray[np.float64]

    @classmethod
    def of(cls, qp: QP, iterations: int = ITERATIONS) -> SeamScaling:
        """Equilibrate ``qp``'s KKT matrix (Ruiz) and fix the scales for its pattern.

        Parameters
        ----------
        qp : QP
            The first QP: its matrices, and its ``q`` for the columns without curvature.
        iterations : int
            Ruiz iterations.

        Returns
        -------
        SeamScaling
        """
        n, m = qp.n, qp.m
        Pf = qp.full_P()
        A, At = qp.A, qp.A.T.tocsc()
        D, E = np.ones(m), np.ones(n)
        p_col = np.repeat(np.arange(n), np.diff(Pf.indptr))
        a_col = np.repeat(np.arange(n), np.diff(A.indptr))
        at_col = np.repeat(np.arange(m), np.diff(At.indptr))
        Pd, Ad, Atd = np.abs(Pf.data), np.abs(A.data), np.abs(At.data)
        flat = _col_max(Pf) == 0.0  # no curvature: the linear cost is the column's size
        q_abs = np.abs(qp.q)
        for _ in range(iterations):
            col = np.maximum(_col_max(sp.csc_matrix((Pd * E[Pf.indices] * E[p_col], Pf.indices, Pf.indptr),
                                                    shape=Pf.shape)),
                             _col_max(sp.csc_matrix((Ad * D[A.indices] * E[a_col], A.indices, A.indptr),
                                                    shape=A.shape)))
            col = np.where(flat, np.maximum(col, q_abs * E), col)
            row = _col_max(sp.csc_matrix((Atd * E[At.indices] * D[at_col], At.indices, At.indptr), shape=At.shape))
            E = np.clip(E * _inv_sqrt(col), _MIN_SCALE, _MAX_SCALE)
            D = np.clip(D * _inv_sqrt(row), _MIN_SCALE, _MAX_SCALE)
        P = qp.P
        P_mult = E[P.indices] * E[np.repeat(np.arange(n), np.diff(P.indptr))]
        return cls(D, E, D[A.indices] * E[a_col], P_mult)

    # --- the user's QP → the backend's -------------------------------------------------------------
    def A_values(self, A_data: NDArray[np.float64]) -> NDArray[np.float64]:
        """Values of ``D A E`` on ``A``'s pattern (CSC order)."""
        return A_data * self._A_mult

    def P_values(self, P_data: NDArray[np.float64]) -> NDArray[np.float64]:
        """Values of ``E P E`` on ``P``'s pattern (upper triangle, CSC order)."""
        return P_data * self._P_mult

    def q(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """``E q``."""
        return self.E * q

    def bound(self, b: NDArray[np.float64]) -> NDArray[np.float64]:
        """``D b`` (±inf stay ±inf)."""
        return self.D * b

    def qp(self, qp: QP) -> QP:
        """Return the backend's QP for ``qp`` (same patterns, equality rows, finite sides and offset)."""
        P = sp.csc_matrix((self.P_values(qp.P.data), qp.P.indices, qp.P.indptr), shape=qp.P.shape)
        A = sp.csc_matrix((self.A_values(qp.A.data), qp.A.indices, qp.A.indptr), shape=qp.A.shape)
        return QP.unchecked(P, self.q(qp.q), A, self.bound(qp.lower), self.bound(qp.upper), qp.equality, qp.offset)

    # --- answers: the backend's → the user's, and warm starts the other way ---------------------------
    def x_out(self, x_hat: NDArray[np.float64]) -> NDArray[np.float64]:
        """``z = E ẑ``."""
        return self.E * x_hat

    def y_out(self, y_hat: NDArray[np.float64]) -> NDArray[np.float64]:
        """``y = D ŷ``."""
        return self.D * y_hat

    def x_in(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``ẑ = z / E``."""
        return x / self.E

    def y_in(self, y: NDArray[np.float64]) -> NDArray[np.float64]:
        """``ŷ = y / D``."""
        return y / self.D
