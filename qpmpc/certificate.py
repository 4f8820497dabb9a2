r"""An independent certificate of a QP answer, computed from our own QP data.

A backend's "solved" is its own word, measured on its own (scaled, regularised, reformulated)
problem. :class:`Certifier` checks the returned primal ``x`` and dual ``y`` against the QP
``min ½xᵀPx + qᵀx  s.t.  l ≤ Ax ≤ u`` as we built it:

* **hard bounds, row by row**: ``viol_i = max(l_i - (Ax)_i, (Ax)_i - u_i, 0)`` must stay within
  ``K·(eps_abs + eps_rel·max(|(Ax)_i|, |l_i|, |u_i|))`` (finite sides only). A row-wise test,
  unlike a norm over all rows, cannot hide a broken input box behind a large dynamics row;
* **dual residual**: ``‖Px + q + Aᵀy‖∞ ≤ K·(eps_abs + eps_rel·max(‖Px‖∞, ‖Aᵀy‖∞, ‖q‖∞))``,
  with ``y`` first projected onto its cone (no multiplier on an absent side);
* **duality gap** ``xᵀPx + qᵀx + uᵀy₊ + lᵀy₋ = xᵀr + y₊ᵀ(u - Ax) + y₋ᵀ(l - Ax)`` (``r`` the dual
  residual vector): each of its two parts, which can cancel in the sum (OSQP on badly scaled
  units, measured), within ``½K·(eps_abs + eps_rel·max(1, min(|p|, |p + c|)))``
  (``p = ½xᵀPx + qᵀx``, ``c`` the QP's constant, so the test is relative to the MPC cost too;
  the same bound holds for ``Σ|y_i|·viol_i``, what the violations are worth in the objective;
  ``y₊ = max(y, 0)``, ``y₋ = min(y, 0)``, OSQP's sign convention), which bounds the
  suboptimality of ``x`` once the residuals are small.

Tolerances are floored at :data:`EPS_FLOOR` (1e-9). ``K`` (:data:`FACTOR`, 10) allows for the different norms
each solver stops on. The cost is a few matrix-vector products: dense (BLAS) for small or dense QPs, the CSR
kernels of scipy without their Python wrappers otherwise; the common case (all residuals below ``K·eps_abs``)
skips the row-wise scales; one product with ``[x; y; u; l; q]`` gives every residual. Measured in
``benchmarks/RESULTS.md``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from qpmpc.qp import QP

__all__ = ["EPS_FLOOR", "FACTOR", "Certificate", "Certifier"]

#: the certificate accepts residuals up to this multiple of the requested tolerances
FACTOR = 10.0

#: tolerances below this are certified at this level: residuals of a few 1e-9 are rounding noise
#: after the cancellations of a gap or a dynamics row (PIQP asked for 1e-10 returns gaps of 2e-9)
EPS_FLOOR = 1e-9

#: below this many entries (or above this density) the matrices are held dense
_DENSE_ENTRIES = 40_000
_DENSE_FILL = 0.25
_BIG = 1e300
_max, _min = np.maximum.reduce, np.minimum.reduce


class Certificate(NamedTuple):
    """Outcome of :meth:`Certifier.check`.

    Attributes
    ----------
    ok : bool
        Every test passed.
    primal_residual : float
        Largest bound violation ``max_i viol_i`` (absolute).
    dual_residual : float
        ``‖Px + q + Aᵀy‖∞`` with the projected ``y``.
    gap : float
        Duality gap ``xᵀPx + qᵀx + uᵀy₊ + lᵀy₋`` (absolute).
    reason : str
        Which test failed (empty when ``ok``).
    """

    ok: bool
    primal_residual: float
    dual_residual: float
    gap: float
    reason: str = ""


try:  # the CSR/CSC kernels behind ``matrix @ vector``, without the wrapper's checks (a few µs a call)
    from scipy.sparse._sparsetools import csc_matvec as _csc_matvec
    from scipy.sparse._sparsetools import csr_matvec as _csr_matvec
except ImportError:  # pragma: no cover - scipy moved it
    _csr_matvec = _csc_matvec = None


class _MatVec:
    """``M @ v`` for a fixed matrix: dense BLAS or the raw CSR kernel."""

    __slots__ = ("dense", "csr", "shape")

    dense: NDArray[np.float64] | None
    csr: tuple[int, int, NDArray[np.int32], NDArray[np.int32], NDArray[np.float64]] | None

    def __init__(self, M: sp.spmatrix) -> None:
        rows, cols = M.shape
        self.shape = (rows, cols)
        entries = rows * cols
        if entries <= _DENSE_ENTRIES or (entries and M.nnz >= _DENSE_FILL * entries) or _csr_matvec is None:
            self.dense = np.ascontiguousarray(M.toarray())
            self.csr = None
        else:
            self.dense = None
            c = sp.csr_matrix(M)
            c.sum_duplicates()
            self.csr = (rows, cols, c.indptr, c.indices, np.ascontiguousarray(c.data, dtype=np.float64))

    def __call__(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.dense is not None:
            return self.dense @ v
        if self.csr is None:  # not reached: __init__ sets one of ``dense`` and ``csr``
            raise RuntimeError("_MatVec holds neither a dense nor a CSR matrix")
        rows, cols, ip, ix, data = self.csr
        out = np.zeros(rows)
        _csr_matvec(rows, cols, ip, ix, data, v, out)
        return out


class _CSCProducts:
    """``A @ x`` and ``Aᵀ @ y`` straight from a CSC matrix's arrays (no conversion, nothing cached).

    For a QP whose ``A`` takes new values every solve (the linearisations of SQP): building the
    one stacked matrix of :meth:`Certifier._matrices` again for each would cost more than the solve.
    """

    __slots__ = ("A",)

    def __init__(self, A: sp.csc_matrix) -> None:
        self.A = A

    def ax(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        A = self.A
        if _csc_matvec is None:  # pragma: no cover - scipy moved it
            return np.asarray(A @ x, dtype=np.float64)
        out = np.zeros(A.shape[0])
        _csc_matvec(A.shape[0], A.shape[1], A.indptr, A.indices, A.data, x, out)
        return out

    def aty(self, y: NDArray[np.float64]) -> NDArray[np.float64]:
        A = self.A
        if _csr_matvec is None:  # pragma: no cover - scipy moved it
            return np.asarray(A.T @ y, dtype=np.float64)
        out = np.zeros(A.shape[1])
        _csr_matvec(A.shape[1], A.shape[0], A.indptr, A.indices, A.data, y, out)  # Aᵀ in CSR is A in CSC
        return out


class Certifier:
    """Check answers to the QPs of one sparsity pattern (matrices cached by identity).

    Parameters
    ----------
    eps_abs, eps_rel : float
        The requested tolerances (those of the solver's :class:`~qpmpc.options.SolverOptions`).
    factor : float
        Multiple of the tolerances accepted (default :data:`FACTOR`).

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> from qpmpc import QP
    >>> qp = QP(sp.csc_matrix(np.eye(1)), np.array([-2.0]), sp.csc_matrix(np.eye(1)), np.zeros(1), np.ones(1))
    >>> c = Certifier(1e-6, 1e-6)
    >>> c.check(qp, np.array([1.0]), np.array([1.0])).ok, c.check(qp, np.array([1.2]), np.array([0.8])).ok
    (True, False)
    """

    def __init__(self, eps_abs: float, eps_rel: float, factor: float = FACTOR) -> None:
        self.eps_abs, self.eps_rel = max(float(eps_abs), EPS_FLOOR), max(float(eps_rel), EPS_FLOOR)
        self.factor = float(factor)
        self._A_key: object = None
        self._P_key: object = None
        self._split: _CSCProducts | None = None
        self._A_shape: tuple[int, int] = (-1, -1)

    def _matrices(self, qp: QP) -> None:
        if qp.A is self._A_key and qp.P is self._P_key:
            return
        if self._A_key is not None and qp.A is not self._A_key and qp.P is self._P_key \
                and isinstance(qp.A, sp.csc_matrix) and qp.A.shape == self._A_shape:
            # new values of A (a new linearisation each solve): the products come from A's own
            # arrays instead of a rebuilt stacked matrix
            self._split = _CSCProducts(qp.A)
            self._A_key = qp.A
            return
        self._split = None
        A, P = qp.A, qp.full_P()
        n, m = qp.n, qp.m
        I_m, I_n = sp.identity(m, format="csr"), sp.identity(n, format="csr")
        # one product gives t = [Ax - u; l - Ax; -r; r] from w = [x; y; u; l; q], r = Px + Aᵀy + q:
        # every entry is ≤ 0 at an exact answer, so two reductions give both residuals
        K = sp.bmat([[A, None, -I_m, None, None], [-A, None, None, I_m, None], [-P, -A.T, None, None, -I_n],
                     [P, A.T, None, None, I_n]], format="csr")
        self._K = _MatVec(sp.csr_matrix(K, shape=(2 * m + 2 * n, 2 * n + 3 * m)))
        self._A = _MatVec(A)
        self._P = _MatVec(P)
        self._AT = _MatVec(A.T)
        self._A_key, self._P_key = qp.A, qp.P
        self._A_shape = (int(A.shape[0]), int(A.shape[1]))
        self._m = m

    def _pattern(self, qp: QP) -> None:
        """Which sides are absent (fixed for a solver: the builder keeps the finiteness pattern)."""
        lo, up = qp.lower, qp.upper
        fin_lo, fin_up = np.isfinite(lo), np.isfinite(up)
        self._fin = (fin_lo, fin_up)
        n, m = qp.n, qp.m
        # w = [x; y; u; l; q] is clipped into [wlo, whi]: a multiplier on an absent side is 0, and an
        # absent side becomes ±BIG (finite, so that 0·(u - Ax) stays 0 in the gap)
        inf_n = np.full(n, np.inf)
        big = np.full(m, _BIG)
        self._wlo = np.concatenate((-inf_n, np.where(fin_lo, -np.inf, 0.0), -big, -big, -inf_n))
        self._whi = np.concatenate((inf_n, np.where(fin_up, np.inf, 0.0), big, big, inf_n))

    def check(self, qp: QP, x: NDArray[np.float64], y: NDArray[np.float64]) -> Certificate:
        """Certify ``(x, y)`` for ``qp``.

        Parameters
        ----------
        qp : QP
            The QP as solved (after updates).
        x, y : ndarray
            Primal ``(n,)`` and dual ``(m,)`` vectors in OSQP's sign convention.

        Returns
        -------
        Certificate
        """
        self._matrices(qp)
        fin = self.__dict__.get("_fin")
        if fin is None or fin[0].shape != qp.lower.shape:
            self._pattern(qp)
        m, n = self._m, x.shape[0]
        w = np.concatenate((x, y, qp.upper, qp.lower, qp.q))
        np.minimum(np.maximum(w, self._wlo, out=w), self._whi, out=w)
        yc = w[n:n + m]
        split = self._split
        if split is None:
            t = self._K(w)
        else:  # the same t = [Ax - u; l - Ax; -r; r] in three products
            Ax = split.ax(w[:n])
            r = self._P(w[:n])
            r += split.aty(yc)
            r += w[n + 3 * m:]
            t = np.concatenate((Ax - w[n + m:n + 2 * m], w[n + 2 * m:n + 3 * m] - Ax, -r, r))
        m2 = 2 * m
        r_prim = max(float(_max(t[:m2])), 0.0) if m else 0.0
        r_dual = max(float(_max(t[m2:])), 0.0) if n else 0.0
        # gap = xᵀPx + qᵀx + uᵀy₊ + lᵀy₋ = -(y₊ᵀ(Ax - u) + (-y₋)ᵀ(l - Ax) + xᵀ(-r))
        # two parts that may cancel in the sum, so each is judged: xᵀr (stationarity weighted by x)
        # and the complementarity y₊ᵀ(u - Ax) + y₋ᵀ(l - Ax) ≥ 0
        W = np.maximum(np.concatenate((yc, -yc)), 0.0)
        comp = -float(W @ t[:m2]) if m else 0.0
        xr = -float(x @ t[m2:m2 + n]) if n else 0.0
        gap = xr + comp
        # what the bound violations cost in the objective, Σ|y_i|·viol_i: a violation tiny in absolute
        # terms matters on a row in small units with a large multiplier (outputs in units 1e-4, measured)
        pv = float(np.abs(yc) @ np.maximum(np.maximum(t[:m], t[m:m2]), 0.0)) if m else 0.0
        K, ea = self.factor, self.eps_abs
        if r_prim <= K * ea and r_dual <= K * ea and max(abs(xr), abs(comp), pv) <= 0.5 * K * ea:
            return Certificate(True, r_prim, r_dual, gap, "")
        return self._slow(qp, x, yc.copy(), r_prim, r_dual, gap, xr, comp, pv)

    def _slow(self, qp: QP, x: NDArray[np.float64], y: NDArray[np.float64], r_prim: float, r_dual: float,
              gap: float, xr: float, comp: float, pv: float) -> Certificate:
        """Run the scaled tests, for answers whose residuals exceed ``K·eps_abs``."""
        K, ea, er = self.factor, self.eps_abs, self.eps_rel
        if not (np.isfinite(r_prim) and np.isfinite(r_dual) and np.isfinite(gap)):
            return Certificate(False, r_prim, r_dual, gap, "residuals not finite (or a multiplier on an absent side)")
        lo, up = qp.lower, qp.upper
        split = self._split
        Ax = self._A(x) if split is None else split.ax(x)
        viol = np.maximum(np.maximum(lo - Ax, Ax - up), 0.0)
        if r_prim > K * ea:
            fin_lo, fin_up = self._fin
            bscale = np.maximum(np.where(fin_lo, np.abs(lo), 0.0), np.where(fin_up, np.abs(up), 0.0))
            tol = K * (ea + er * np.maximum(np.abs(Ax), bscale))
            if (viol > tol).any():
                i = int(np.argmax(viol - tol))
                return Certificate(False, r_prim, r_dual, gap,
                                   f"row {i} violates its bounds by {viol[i]:.3g} (tolerance {tol[i]:.3g})")
        Px = self._P(x)
        ATy = self._AT(y) if split is None else split.aty(y)
        if r_dual > K * ea:
            scale = max(float(np.abs(Px).max(initial=0.0)), float(np.abs(ATy).max(initial=0.0)),
                        float(np.abs(qp.q).max(initial=0.0)))
            if r_dual > K * (ea + er * scale):
                return Certificate(False, r_prim, r_dual, gap,
                                   f"dual residual {r_dual:.3g} above tolerance {K * (ea + er * scale):.3g}")
        Kg = 0.5 * K  # the gap bounds the suboptimality: a margin below the K·eps the answer is judged by
        worst = max(abs(xr), abs(comp), pv)
        if worst > Kg * ea:
            primal = 0.5 * float(x @ Px) + float(qp.q @ x)
            scale = max(1.0, min(abs(primal), abs(primal + qp.offset)))
            if worst > Kg * (ea + er * scale):
                return Certificate(False, r_prim, r_dual, gap,
                                   f"duality gap {gap:.3g} (xᵀr {xr:.3g}, complementarity {comp:.3g}, "
                                   f"multiplier-weighted violation {pv:.3g}) above "
                                   f"tolerance {Kg * (ea + er * scale):.3g}")
        return Certificate(True, r_prim, r_dual, gap, "")
