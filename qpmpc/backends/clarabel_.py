r"""Native Clarabel backend (interior point), set up once and updated in place.

Translation of ``l ≤ Az ≤ u`` to Clarabel's ``Ãz + s = b, s ∈ K``: equality rows go to the zero
cone, each finite upper side to a non-negative row ``a_iᵀz ≤ u_i``, each finite lower side to
``-a_iᵀz ≤ -l_i``. Infinite sides are dropped at setup, so presolve never removes rows and data
updates stay allowed.

Explicit zeros of ``P`` (the builder reserves whole ``R`` blocks) are dropped at setup: at
N = 96 they are 88 % of ``P``'s entries and cost about a third of the solve time (measured).

What it cannot update: the sparsity pattern, the cone structure (which rows are equalities and
which sides are finite: a change raises ``ProblemError``; build a new solver), and it has no
warm start (interior-point methods restart from their own central point).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from qpmpc.backends._rows import RowSelection, equality_rows
from qpmpc.backends.base import Backend, import_optional, nan_result
from qpmpc.errors import ProblemError
from qpmpc.options import native_settings
from qpmpc.qp import QP
from qpmpc.solution import QPResult, Status

if TYPE_CHECKING:
    import scipy.sparse as sp

__all__ = ["ClarabelBackend"]

_STATUS = {
    "Solved": Status.SOLVED,
    "AlmostSolved": Status.INACCURATE,
    "PrimalInfeasible": Status.INFEASIBLE,
    "AlmostPrimalInfeasible": Status.INFEASIBLE,
    "DualInfeasible": Status.ERROR,
    "AlmostDualInfeasible": Status.ERROR,
    "MaxIterations": Status.MAX_ITERATIONS,
    "MaxTime": Status.TIME_LIMIT,
    "NumericalError": Status.ERROR,
    "InsufficientProgress": Status.INACCURATE,
    "CallbackTerminated": Status.ERROR,
    "Unsolved": Status.ERROR,
}


def _drop_zeros(P: sp.csc_matrix) -> sp.csc_matrix:
    """``P`` without its explicit zeros, keeping CSC order (so values map by ``P.data[keep]``)."""
    import scipy.sparse as sp

    keep = P.data != 0.0
    cols = np.repeat(np.arange(P.shape[1]), np.diff(P.indptr))[keep]
    indptr = np.concatenate(([0], np.cumsum(np.bincount(cols, minlength=P.shape[1]))))
    return sp.csc_matrix((P.data[keep], P.indices[keep], indptr), shape=P.shape)


class _RowMap:
    """Clarabel's rows ``[A_eq; A_up; -A_lo]`` from ours, with the matching ``b`` and duals."""

    def __init__(self, qp: QP) -> None:
        lo, up = qp.lower, qp.upper
        eq = equality_rows(qp)
        self.eq = np.flatnonzero(eq)
        self.up = np.flatnonzero(~eq & np.isfinite(up))
        self.lo = np.flatnonzero(~eq & np.isfinite(lo))
        self.fin_lo = np.isfinite(lo) | eq
        self.fin_up = np.isfinite(up) | eq
        self._eq_mask = eq
        rows = np.concatenate((self.eq, self.up, self.lo))
        sign = np.concatenate((np.ones(self.eq.size + self.up.size), -np.ones(self.lo.size)))
        self.sel = RowSelection(qp.A, rows, sign)

    def b(self, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        if not (np.array_equal(np.isfinite(lower) | self._eq_mask, self.fin_lo)
                and np.array_equal(np.isfinite(upper) | self._eq_mask, self.fin_up)):
            bad = np.flatnonzero((np.isfinite(lower) != self.fin_lo) | (np.isfinite(upper) != self.fin_up))
            raise ProblemError(
                f"lower/upper: Clarabel cannot change which bounds are finite (row {int(bad[0])}); build a new solver"
            )
        return np.concatenate((lower[self.eq], upper[self.up], -lower[self.lo]))

    def dual(self, z: np.ndarray, m: int) -> np.ndarray:
        y = np.zeros(m)
        ne, nu = self.eq.size, self.up.size
        y[self.eq] = z[:ne]
        y[self.up] += z[ne:ne + nu]
        y[self.lo] -= z[ne + nu:]
        return y


class ClarabelBackend(Backend):
    """Clarabel (interior point) with in-place data updates (presolve off).

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> from qpmpc import QP
    >>> qp = QP(sp.csc_matrix(np.eye(1)), np.array([-2.0]), sp.csc_matrix(np.eye(1)), np.zeros(1), np.ones(1))
    >>> b = ClarabelBackend(); b.setup(qp); r = b.solve()
    >>> (r.status.value, round(float(r.x[0]), 4))
    ('solved', 1.0)
    """

    name = "clarabel"

    def _setup(self, qp: QP) -> None:
        clarabel = import_optional("clarabel", "clarabel")
        self._cl = clarabel
        names = frozenset(a for a in dir(clarabel.DefaultSettings()) if not a.startswith("_"))
        settings = clarabel.DefaultSettings()
        for k, v in native_settings("clarabel", self.options, names).items():
            if k == "max_iter" and v is None:
                continue
            if k == "time_limit" and v is None:
                continue
            setattr(settings, k, v)
        settings.presolve_enable = False
        settings.chordal_decomposition_enable = False
        self._rows = _RowMap(qp)
        cones = []
        if self._rows.eq.size:
            cones.append(clarabel.ZeroConeT(int(self._rows.eq.size)))
        if self._rows.up.size + self._rows.lo.size:
            cones.append(clarabel.NonnegativeConeT(int(self._rows.up.size + self._rows.lo.size)))
        # the builder reserves whole R blocks (dense pattern, mostly explicit zeros: 22,308 of 25,271
        # entries at N=96, nu=13); Clarabel factors them all. Only the non-zeros go in; a P update
        # that fills a dropped entry sets the solver up again.
        self._P_keep = np.flatnonzero(qp.P.data != 0.0)
        P = qp.P if self._P_keep.size == qp.P.nnz else _drop_zeros(qp.P)
        self._settings, self._cones = settings, cones
        self._solver = clarabel.DefaultSolver(P, qp.q, self._rows.sel.matrix(qp.A.data),
                                              self._rows.b(qp.lower, qp.upper), cones, settings)

    def _update(
        self,
        new: QP,
        *,
        q: NDArray[np.float64] | None,
        lower: NDArray[np.float64] | None,
        upper: NDArray[np.float64] | None,
        A_values: NDArray[np.float64] | None,
        P_values: NDArray[np.float64] | None,
    ) -> None:
        kw = {}
        if q is not None:
            kw["q"] = np.asarray(q, dtype=np.float64)
        if lower is not None or upper is not None:
            kw["b"] = self._rows.b(new.lower, new.upper)
        if A_values is not None:
            kw["A"] = self._rows.sel.values(np.asarray(A_values, dtype=np.float64))
        if P_values is not None:
            Pv = np.asarray(P_values, dtype=np.float64)
            if np.count_nonzero(Pv) != np.count_nonzero(Pv[self._P_keep]):
                self._setup(new)  # a new non-zero outside the loaded pattern: set up afresh
                return
            kw["P"] = Pv[self._P_keep] if self._P_keep.size != Pv.size else Pv
        if kw:
            if not self._solver.is_data_update_allowed():  # pragma: no cover - presolve is off
                raise ProblemError("Clarabel refused a data update (presolve or chordal decomposition active)")
            self._solver.update(**kw)

    def solve(self) -> QPResult:
        qp = self.qp
        t0 = time.perf_counter()
        try:
            r = self._solver.solve()
        except Exception as exc:  # noqa: BLE001
            return nan_result(
                Status.ERROR, qp.n, qp.m, solve_time_s=time.perf_counter() - t0, message=f"clarabel raised {exc!r}"
            )
        status = _STATUS.get(str(r.status), Status.ERROR)
        x = np.array(r.x)
        if not status.has_solution or not np.all(np.isfinite(x)):
            status = status if not status.has_solution else Status.ERROR
            return nan_result(
                status,
                qp.n,
                qp.m,
                iterations=int(r.iterations),
                solve_time_s=float(r.solve_time),
                message=str(r.status),
            )
        y = self._rows.dual(np.array(r.z), qp.m)
        return QPResult(status, x, y, float(r.obj_val) + qp.offset, int(r.iterations), float(r.solve_time),
                        float(r.r_prim), float(r.r_dual), str(r.status))
