r"""An independent certificate of a QP answer, computed from our own QP data.

A backend's "solved" is its own word, measured on its own (scaled, regularised, reformulated)
problem. :class:`Certifier` checks the returned primal ``x`` and dual ``y`` against the QP
``min ½xᵀPx + qᵀx  s.t.  l ≤ Ax ≤ u`` as we built it:

* **hard bounds, row by row**: ``viol_i = max(l_i - (Ax)_i, (Ax)_i - u_i, 0)`` must stay within
  ``K·(eps_abs + eps_rel·max(|(Ax)_i|, |b_i|))``, ``b_i`` the side it breaks. A row-wise test,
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
each solver stops on.

Cost. The common case (every residual below ``K·eps_abs``, each part of the gap below ``½K·(eps_abs + eps_rel)``)
is one CSR product ``M·[x; y; u; l; q]`` and four reductions: ``M`` is built once per sparsity pattern, stores
only the finite sides (so the absent sides' ±inf are never read) and no explicit zeros, and takes new values
of ``A``/``P`` (an LTV step) by one gather; a multiplier on an absent side is a row of the same product.
Only an answer the common case does not accept runs the full row-wise tests (with ``y`` projected onto its
cone). Measured in ``benchmarks/RESULTS.md``.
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
_max_at = np.maximum.reduceat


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


try:  # the CSR kernel behind ``csr_matrix @ vector``, without the wrapper's checks (a few µs a call)
    from scipy.sparse._sparsetools import csr_matvec as _csr_matvec
except ImportError:  # pragma: no cover - scipy moved it
    _csr_matvec = None


class _MatVec:
    """``M @ v`` for a fixed matrix: dense BLAS or the raw CSR kernel."""

    __slots__ = ("csr", "dense", "shape")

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
        if _csr_matvec is None:  # pragma: no cover - scipy moved its kernel
            return sp.csr_matrix((data, ix, ip), shape=(rows, cols)) @ v
        out = np.zeros(rows)
        _csr_matvec(rows, cols, ip, ix, data, v, out)
        return out


_CSR = tuple[int, int, NDArray[np.int32], NDArray[np.int32], NDArray[np.float64]]
#: the common case's matrix (CSR: rows, cols, indptr, indices, data), its row counts k and kd, n, the cuts
_Fast = tuple[int, int, NDArray[np.int32], NDArray[np.int32], NDArray[np.float64], int, int, int, NDArray[np.intp]]


def _csr_pattern(rows: NDArray[np.int64], cols: NDArray[np.int64], shape: tuple[int, int]) -> _CSR:
    """Return a CSR matrix with non-zeros at ``(rows, cols)`` (sorted by row, then column), values zero.

    Only stored entries multiply a vector in the CSR product, so the vector may hold ±inf where no
    entry reads it (a dense product would make them ``0·inf = nan``).
    """
    nr, nc = shape
    indptr = np.concatenate(([0], np.cumsum(np.bincount(rows, minlength=nr)))).astype(np.int32)
    return nr, nc, indptr, cols.astype(np.int32), np.zeros(rows.size)


def _same_pattern(M: sp.spmatrix, old: object) -> bool:
    """``M`` has the sparsity pattern of ``old`` (the same index arrays, or equal ones)."""
    if not isinstance(old, sp.spmatrix | sp.sparray) or M.shape != old.shape or M.nnz != old.nnz:
        return False
    if M.indices is old.indices and M.indptr is old.indptr:
        return True
    return bool(np.array_equal(M.indptr, old.indptr) and np.array_equal(M.indices, old.indices))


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
        self._fast: _Fast | None = None
        # the common case's thresholds: bounds and dual residual at K·eps_abs, each part of the gap at
        # ½K·(eps_abs + eps_rel) (its tolerance with the objective's scale at its floor, 1)
        self._tol_fast = (self.factor * self.eps_abs, 0.5 * self.factor * (self.eps_abs + self.eps_rel))
        self._fast_A: object = None
        self._fast_P: object = None

    def _matrices(self, qp: QP) -> None:
        if qp.A is self._A_key and qp.P is self._P_key:
            return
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
            The QP as solved (after updates). The Certifier assumes one sparsity pattern and one
            pattern of finite sides for all the QPs it checks (the builder guarantees both); new
            values of ``A``/``P`` on the same pattern are taken up without rebuilding anything.
        x, y : ndarray
            Primal ``(n,)`` and dual ``(m,)`` vectors in OSQP's sign convention.

        Returns
        -------
        Certificate
        """
        fast = self._fast
        if fast is None or qp.A is not self._fast_A or qp.P is not self._fast_P:
            fast = self._fast_setup(qp)
        rows, cols, ip, ix, data, k, kd, n, cuts = fast
        # t = [Ax - u (finite u); l - Ax (finite l); -r; r; cone violations of y; y (finite u); -y (finite l)]
        # (r = Px + Aᵀy + q); the CSR product never reads an absent side's ±inf (no stored entry there)
        w = np.concatenate((x, y, qp.upper, qp.lower, qp.q))
        t = np.zeros(rows)
        if _csr_matvec is not None:
            _csr_matvec(rows, cols, ip, ix, data, w, t)
        else:  # pragma: no cover - scipy moved its kernel
            t = sp.csr_matrix((data, ix, ip), shape=(rows, cols)) @ w
        # the largest bound violation, dual residual and (where y has absent sides) cone violation
        red = _max_at(t[:kd], cuts) if k else np.concatenate(((0.0,), _max_at(t[:kd], cuts[1:] - k)))
        r_prim, r_dual = red[0], red[1]
        cone = red[2] if red.size > 2 else -np.inf
        Y = np.maximum(t[kd:], 0.0)  # y₊ on the finite upper sides, -y₋ on the finite lower sides
        e = t[:k]
        comp = -float(Y @ e)  # y₊ᵀ(u - Ax) + y₋ᵀ(l - Ax)
        xr = float(x @ t[k + n:k + 2 * n])
        tp, tg = self._tol_fast
        pv = None
        if r_prim <= tp and r_dual <= tp and cone <= tp and -tg <= xr <= tg and -tg <= comp <= tg:
            # what the violations cost, Σ|y_i|·viol_i ≤ r_prim·ΣY: the exact sum only where the bound fails
            if r_prim <= 0.0 or r_prim * float(Y.sum()) <= tg:
                return Certificate(True, max(float(r_prim), 0.0), max(float(r_dual), 0.0), xr + comp, "")
            pv = float(Y @ np.maximum(e, 0.0))
            if pv <= tg:
                return Certificate(True, float(r_prim), max(float(r_dual), 0.0), xr + comp, "")
        if cone > 0.0:  # a multiplier on an absent side: every test again with y projected onto its cone
            return self._full_check(qp, x, y)
        # y is in its cone: the values above are those of the full tests, which only add the scales
        self._matrices(qp)
        if pv is None:
            pv = float(Y @ np.maximum(e, 0.0)) if k else 0.0
        return self._slow(qp, x, y, max(float(r_prim), 0.0), max(float(r_dual), 0.0), xr + comp, xr, comp, pv)

    def _fast_setup(self, qp: QP) -> _Fast:
        """One matrix for every residual of the common case; its values follow ``A``/``P`` on their patterns.

        ``t = M w`` with ``w = [x; y; u; l; q]``; no entry of ``M`` multiplies an absent side's ±inf.
        """
        A, P = qp.A, qp.P
        n, m = qp.n, qp.m
        same = (self._fast is not None and self._fast_shape == (n, m, A.nnz, P.nnz)
                and _same_pattern(A, self._fast_A) and _same_pattern(P, self._fast_P))
        if same:  # an entry left out as an explicit zero that is now a value: build again
            za, zp = self._fast_zeros
            same = not (A.data[za].any() or P.data[zp].any())
        if not same:
            self._fast_build(qp)
        src = self._fast_src
        vals = np.concatenate((A.data, P.data, (1.0,)))[src[0]] * src[1]
        nr, nc, ip, ix, data = self._fast_csr
        data[:] = vals
        self._fast_A, self._fast_P = A, P
        fast = (nr, nc, ip, ix, data, self._fast_k, self._fast_kd, n, self._fast_cuts)
        self._fast = fast
        return fast

    def _fast_build(self, qp: QP) -> None:
        A, P = qp.A, qp.P
        n, m = qp.n, qp.m
        fu, fl = np.flatnonzero(np.isfinite(qp.upper)), np.flatnonzero(np.isfinite(qp.lower))
        nu_, nl_ = fu.size, fl.size
        # columns of M: x (n), y (m), u (m), l (m), q (n); rows of M: see check()
        cy, cu, cl, cq = n, n + m, n + 2 * m, n + 3 * m
        ncol = cq + n
        one = A.nnz + P.nnz  # index of the constant 1 in [A.data; P.data; 1]
        # explicit zeros are left out (the builder reserves whole blocks of P, mostly zeros); a later value
        # in one of them rebuilds M (_fast_setup)
        nz_a, nz_p = A.data != 0.0, P.data != 0.0
        self._fast_zeros = (np.flatnonzero(~nz_a), np.flatnonzero(~nz_p))
        a_col = np.repeat(np.arange(n), np.diff(A.indptr))[nz_a]
        a_row, a_k = A.indices[nz_a], np.flatnonzero(nz_a)
        p_col = np.repeat(np.arange(n), np.diff(P.indptr))[nz_p]
        p_row, p_k = P.indices[nz_p], A.nnz + np.flatnonzero(nz_p)
        off = p_row != p_col
        # the symmetric P: the upper triangle and its mirror (below the diagonal)
        ps_row, ps_col, ps_k = np.concatenate((p_row, p_col[off])), np.concatenate((p_col, p_row[off])), \
            np.concatenate((p_k, p_k[off]))
        inv_u, inv_l = np.full(m, -1), np.full(m, -1)
        inv_u[fu], inv_l[fl] = np.arange(nu_), np.arange(nl_)
        rows: list[NDArray[np.int64]] = []
        cols: list[NDArray[np.int64]] = []
        srcs: list[NDArray[np.int64]] = []
        signs: list[NDArray[np.float64]] = []

        def add(r: NDArray[np.int64], c: NDArray[np.int64], k: NDArray[np.int64], sgn: float) -> None:
            """Entries ``M[r, c] = sgn·[A.data; P.data; 1][k]``."""
            rows.append(np.asarray(r, dtype=np.int64))
            cols.append(np.asarray(c, dtype=np.int64))
            srcs.append(np.asarray(k, dtype=np.int64))
            signs.append(np.full(np.shape(k), sgn))

        # block 1: Ax - u on finite-upper rows (rows 0..nu_-1), l - Ax on finite-lower rows (nu_..nu_+nl_-1)
        sel = inv_u[a_row] >= 0
        add(inv_u[a_row[sel]], a_col[sel], a_k[sel], 1.0)
        add(np.arange(nu_), cu + fu, np.full(nu_, one), -1.0)
        sel = inv_l[a_row] >= 0
        add(nu_ + inv_l[a_row[sel]], a_col[sel], a_k[sel], -1.0)
        add(nu_ + np.arange(nl_), cl + fl, np.full(nl_, one), 1.0)
        k = nu_ + nl_
        # block 2: -r then r, r = Px + Aᵀy + q
        for base, sgn in ((k, -1.0), (k + n, 1.0)):
            add(base + ps_row, ps_col, ps_k, sgn)
            add(base + a_col, cy + a_row, a_k, sgn)
            add(base + np.arange(n), cq + np.arange(n), np.full(n, one), sgn)
        # block 3: a multiplier on an absent side (y > 0 without u, y < 0 without l) is a dual violation
        no_u, no_l = np.flatnonzero(~np.isfinite(qp.upper)), np.flatnonzero(~np.isfinite(qp.lower))
        base = k + 2 * n
        add(base + np.arange(no_u.size), cy + no_u, np.full(no_u.size, one), 1.0)
        add(base + no_u.size + np.arange(no_l.size), cy + no_l, np.full(no_l.size, one), -1.0)
        kd = base + no_u.size + no_l.size
        # block 4: y on finite-upper rows, -y on finite-lower rows (aligned with block 1)
        add(kd + np.arange(nu_), cy + fu, np.full(nu_, one), 1.0)
        add(kd + nu_ + np.arange(nl_), cy + fl, np.full(nl_, one), -1.0)
        nrow = kd + k
        r, c = np.concatenate(rows).astype(np.int64), np.concatenate(cols).astype(np.int64)
        order = np.lexsort((c, r))
        self._fast_src = (np.concatenate(srcs)[order].astype(np.intp), np.concatenate(signs)[order])
        self._fast_csr = _csr_pattern(r[order], c[order], (nrow, ncol))
        self._fast_k, self._fast_kd = k, kd
        # segments of t[:kd] for one reduction: bounds, dual residual, cone (when y has absent sides)
        cuts = [0, k, k + 2 * n] if kd > k + 2 * n else [0, k]
        self._fast_cuts = np.array(cuts, dtype=np.intp)
        self._fast_shape = (n, m, A.nnz, P.nnz)
        self._pattern(qp)

    def _full_check(self, qp: QP, x: NDArray[np.float64], y: NDArray[np.float64]) -> Certificate:
        """Every test, with ``y`` projected onto its cone (answers the common case did not accept)."""
        self._matrices(qp)
        fin = self.__dict__.get("_fin")
        if fin is None or fin[0].shape != qp.lower.shape:
            self._pattern(qp)
        m, n = self._m, x.shape[0]
        w = np.concatenate((x, y, qp.upper, qp.lower, qp.q))
        np.minimum(np.maximum(w, self._wlo, out=w), self._whi, out=w)
        t = self._K(w)
        yc = w[n:n + m]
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
        Ax = self._A(x)
        viol = np.maximum(np.maximum(lo - Ax, Ax - up), 0.0)
        if r_prim > K * ea:
            # each side judged at its own size: a far lower bound must not widen the tolerance of the upper
            # one (a row in [-0.82, 0.198] broken by 1.4e-5 at its upper side, measured)
            fin_lo, fin_up = self._fin
            aAx = np.abs(Ax)
            tol = np.where(Ax > up, K * (ea + er * np.maximum(aAx, np.where(fin_up, np.abs(up), 0.0))),
                           K * (ea + er * np.maximum(aAx, np.where(fin_lo, np.abs(lo), 0.0))))
            if (viol > tol).any():
                i = int(np.argmax(viol - tol))
                return Certificate(False, r_prim, r_dual, gap,
                                   f"row {i} violates its bounds by {viol[i]:.3g} (tolerance {tol[i]:.3g})")
        Px = self._P(x)
        ATy = self._AT(y)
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
