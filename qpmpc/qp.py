r"""The one QP form every backend receives.

.. math::

    \min_z \; \tfrac12 z^\top P z + q^\top z + r
    \quad \text{s.t.} \quad l \le A z \le u

``P`` is the upper triangle in CSC, ``A`` is CSC, infinite entries of ``l``/``u`` mark absent
sides. ``equality`` marks rows that are structurally equalities (``l == u`` always), so that a
backend with cones (Clarabel) can place them in the zero cone once and for all.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from qpmpc.errors import ProblemError

__all__ = ["QP", "kkt_residuals"]


@dataclass(frozen=True, eq=False)
class QP:
    """A convex QP ``min ½zᵀPz + qᵀz + offset  s.t.  lower ≤ Az ≤ upper``.

    Parameters
    ----------
    P : scipy.sparse.csc_matrix
        ``(n, n)`` upper triangle of the Hessian (PSD).
    q : ndarray
        ``(n,)`` linear cost.
    A : scipy.sparse.csc_matrix
        ``(m, n)`` constraint matrix.
    lower, upper : ndarray
        ``(m,)`` bounds; ``-inf``/``+inf`` where a side is absent.
    equality : ndarray of bool
        ``(m,)`` rows that are equalities by structure.
    offset : float
        Constant of the objective, so that :meth:`objective` equals the modelled cost.

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> qp = QP(sp.csc_matrix(np.eye(2)), np.array([1.0, -1.0]), sp.csc_matrix(np.eye(2)),
    ...         np.zeros(2), np.ones(2))
    >>> qp.n, qp.m
    (2, 2)
    """

    P: sp.csc_matrix
    q: NDArray[np.float64]
    A: sp.csc_matrix
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    equality: NDArray[np.bool_] | None = None
    offset: float = 0.0

    def __post_init__(self) -> None:
        n = self.q.shape[0]
        if not sp.issparse(self.P) or self.P.format != "csc" or self.P.shape != (n, n):
            raise ProblemError(
                f"P: expected a CSC matrix of shape ({n}, {n}), "
                f"got {type(self.P).__name__} {getattr(self.P, 'shape', None)}"
            )
        if sp.tril(self.P, k=-1).nnz:
            raise ProblemError(
                "P: expected the upper triangle only, got entries below the diagonal (use scipy.sparse.triu)"
            )
        if not sp.issparse(self.A) or self.A.format != "csc" or self.A.shape[1] != n:
            raise ProblemError(
                f"A: expected a CSC matrix with {n} columns, "
                f"got {type(self.A).__name__} {getattr(self.A, 'shape', None)}"
            )
        m = self.A.shape[0]
        for name in ("lower", "upper"):
            v = getattr(self, name)
            if v.shape != (m,):
                raise ProblemError(f"{name}: expected shape ({m},), got {v.shape}")
            if np.isnan(v).any():
                raise ProblemError(f"{name}: expected numbers or ±inf, got NaN")
        if (self.lower > self.upper).any():
            i = int(np.argmax(self.lower > self.upper))
            raise ProblemError(
                f"lower/upper: expected lower <= upper, got lower[{i}]={self.lower[i]} > upper[{i}]={self.upper[i]}"
            )
        if self.equality is not None:
            if self.equality.shape != (m,):
                raise ProblemError(f"equality: expected shape ({m},), got {self.equality.shape}")
            bad = self.equality & (self.lower != self.upper)
            if bad.any():
                i = int(np.argmax(bad))
                raise ProblemError(
                    f"equality: row {i} is marked equality but lower={self.lower[i]} != upper={self.upper[i]}"
                )

    @classmethod
    def unchecked(cls, P: sp.csc_matrix, q: NDArray[np.float64], A: sp.csc_matrix, lower: NDArray[np.float64],
                  upper: NDArray[np.float64], equality: NDArray[np.bool_] | None = None, offset: float = 0.0) -> QP:
        """Construct without validation (for internal hot paths whose inputs are already checked)."""
        obj = object.__new__(cls)
        for k, v in (
            ("P", P),
            ("q", q),
            ("A", A),
            ("lower", lower),
            ("upper", upper),
            ("equality", equality),
            ("offset", offset),
        ):
            object.__setattr__(obj, k, v)
        return obj

    @property
    def n(self) -> int:
        """Number of variables."""
        return int(self.q.shape[0])

    @property
    def m(self) -> int:
        """Number of constraint rows."""
        return int(self.A.shape[0])

    def objective(self, z: NDArray[np.float64]) -> float:
        """Objective value ``½zᵀPz + qᵀz + offset``.

        P is stored as upper triangle ``U``: ``½zᵀPz = zᵀUz - ½ Σ U_ii z_i²``.
        """
        diag = self.__dict__.get("_diag")
        if diag is None:
            diag = self.P.diagonal()
            object.__setattr__(self, "_diag", diag)
        return float(z @ (self.P @ z) - 0.5 * (diag * z) @ z + self.q @ z + self.offset)

    def full_P(self) -> sp.csc_matrix:
        """Return the symmetric Hessian (both triangles)."""
        return (self.P + sp.triu(self.P, k=1).T).tocsc()

    def with_vectors(
        self,
        q: NDArray[np.float64] | None = None,
        lower: NDArray[np.float64] | None = None,
        upper: NDArray[np.float64] | None = None,
        A_values: NDArray[np.float64] | None = None,
        offset: float | None = None,
    ) -> QP:
        """Return a copy with new vectors (and new values of ``A`` on the same pattern)."""
        A = self.A
        if A_values is not None:
            A = sp.csc_matrix((A_values, A.indices, A.indptr), shape=A.shape)
        return QP.unchecked(
            self.P,
            self.q if q is None else q,
            A,
            self.lower if lower is None else lower,
            self.upper if upper is None else upper,
            self.equality,
            self.offset if offset is None else offset,
        )


def kkt_residuals(qp: QP, x: NDArray[np.float64], y: NDArray[np.float64]) -> tuple[float, float]:
    """Primal and dual residuals (∞-norms) of ``(x, y)`` in OSQP's sign convention.

    Primal: distance of ``Ax`` to ``[l, u]``; dual: ``‖Px + q + Aᵀy‖∞`` with ``y`` ≥ 0 on active
    upper bounds and ≤ 0 on active lower bounds.
    """
    Ax = qp.A @ x
    r_prim = float(np.max(np.maximum(qp.lower - Ax, 0.0) + np.maximum(Ax - qp.upper, 0.0), initial=0.0))
    Px = qp.full_P() @ x
    r_dual = float(np.max(np.abs(Px + qp.q + qp.A.T @ y), initial=0.0))
    return r_prim, r_dual
