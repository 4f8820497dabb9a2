"""Native PIQP backend (proximal interior point), set up once and updated in place.

``l ≤ Az ≤ u`` maps to PIQP's ``A_eq z = b`` (equality rows), ``x_l ≤ z ≤ x_u`` (rows with a
single coefficient 1, at most one per variable: input boxes and slack signs, which PIQP treats
more cheaply than general rows) and ``h_l ≤ G z ≤ h_u`` (all other rows, infinite sides
allowed). Updates: vectors and the values of ``P``, ``A``, ``G`` on the same pattern. No warm
start in PIQP's Python interface. ``backend_options`` may set ``kkt_solver`` by name (e.g.
``"sparse_multistage"``).
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from qpmpc.backends._rows import RowSelection, equality_rows
from qpmpc.backends.base import Backend, import_optional, nan_result
from qpmpc.errors import ProblemError
from qpmpc.options import native_settings
from qpmpc.qp import QP
from qpmpc.solution import QPResult, Status

__all__ = ["PIQPBackend"]

_STATUS = {
    "PIQP_SOLVED": Status.SOLVED,
    "PIQP_PRIMAL_INFEASIBLE": Status.INFEASIBLE,
    "PIQP_DUAL_INFEASIBLE": Status.ERROR,
    "PIQP_MAX_ITER_REACHED": Status.MAX_ITERATIONS,
    "PIQP_NUMERICS": Status.ERROR,
    "PIQP_UNSOLVED": Status.ERROR,
    "PIQP_INVALID_SETTINGS": Status.ERROR,
}


class PIQPBackend(Backend):
    """PIQP sparse solver.

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> from qpmpc import QP
    >>> qp = QP(sp.csc_matrix(np.eye(1)), np.array([-2.0]), sp.csc_matrix(np.eye(1)), np.zeros(1), np.ones(1))
    >>> b = PIQPBackend(); b.setup(qp); r = b.solve()
    >>> (r.status.value, round(float(r.x[0]), 4))
    ('solved', 1.0)
    """

    name = "piqp"

    def _setup(self, qp: QP) -> None:
        piqp = import_optional("piqp", "piqp")
        self._solver = piqp.SparseSolver()
        st = self._solver.settings
        names = frozenset(a for a in dir(st) if not a.startswith("_"))
        for k, v in native_settings("piqp", self.options, names).items():
            if v is None:
                continue
            if k == "kkt_solver" and isinstance(v, str):
                v = getattr(piqp.KKTSolver, v)
            setattr(st, k, v)
        eq = equality_rows(qp)
        self._eq = np.flatnonzero(eq)
        Ar = qp.A.tocsr()
        counts = np.diff(Ar.indptr)
        single = (~eq) & (counts == 1)
        first = Ar.indptr[:-1]
        cand = np.flatnonzero(single)
        cand = cand[Ar.data[first[cand]] == 1.0]
        cols = Ar.indices[first[cand]]
        _, pick = np.unique(cols, return_index=True)  # at most one box row per variable
        self._box_rows = cand[pick]
        self._box_cols = cols[pick]
        self._box_nz = np.sort(self._csc_positions(qp, self._box_rows, self._box_cols))
        is_box = np.zeros(qp.m, bool)
        is_box[self._box_rows] = True
        self._in = np.flatnonzero(~eq & ~is_box)
        self._A = RowSelection(qp.A, self._eq, np.ones(self._eq.size))
        self._G = RowSelection(qp.A, self._in, np.ones(self._in.size))
        args = self._args(qp, full=True)
        self._solver.setup(**args)

    @staticmethod
    def _csc_positions(qp: QP, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Positions in ``A.data`` (CSC order) of the entries ``(rows[k], cols[k])``."""
        pos = np.empty(rows.size, np.int64)
        A = qp.A
        for k, (r, c) in enumerate(zip(rows, cols)):
            lo, hi = A.indptr[c], A.indptr[c + 1]
            pos[k] = lo + int(np.flatnonzero(A.indices[lo:hi] == r)[0])
        return pos

    def _args(self, qp: QP, *, full: bool, A_values: bool = False) -> dict[str, object]:
        out: dict[str, object] = {"c": qp.q}
        x_l = np.full(qp.n, -np.inf)
        x_u = np.full(qp.n, np.inf)
        x_l[self._box_cols] = qp.lower[self._box_rows]
        x_u[self._box_cols] = qp.upper[self._box_rows]
        out["x_l"], out["x_u"] = x_l, x_u
        if self._eq.size:
            out["b"] = qp.lower[self._eq]
            if full or A_values:
                out["A"] = self._A.matrix(qp.A.data)
        if self._in.size:
            out["h_l"] = qp.lower[self._in]
            out["h_u"] = qp.upper[self._in]
            if full or A_values:
                out["G"] = self._G.matrix(qp.A.data)
        if full:
            out["P"] = qp.P
        return out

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
        if A_values is not None and not np.all(np.asarray(A_values)[self._box_nz] == 1.0):
            raise ProblemError("A_values: a coefficient of a bound row changed from 1; build a new PIQP solver")
        args = self._args(new, full=False, A_values=A_values is not None)
        if P_values is not None:
            args["P"] = new.P
        self._solver.update(**args)

    def solve(self) -> QPResult:
        qp = self.qp
        t0 = time.perf_counter()
        try:
            st = self._solver.solve()
        except Exception as exc:  # noqa: BLE001
            return nan_result(
                Status.ERROR, qp.n, qp.m, solve_time_s=time.perf_counter() - t0, message=f"piqp raised {exc!r}"
            )
        dt = time.perf_counter() - t0  # PIQP reports run_time only with compute_timings on
        res = self._solver.result
        info = res.info
        status = _STATUS.get(st.name, Status.ERROR)
        x = np.array(res.x)
        if not status.has_solution or not np.all(np.isfinite(x)):
            status = status if not status.has_solution else Status.ERROR
            return nan_result(status, qp.n, qp.m, iterations=int(info.iter), solve_time_s=dt, message=st.name)
        y = np.zeros(qp.m)
        y[self._eq] = np.array(res.y)
        y[self._in] = np.array(res.z_u) - np.array(res.z_l)
        y[self._box_rows] = (np.array(res.z_bu) - np.array(res.z_bl))[self._box_cols]
        return QPResult(status, x, y, qp.objective(x), int(info.iter), dt,
                        float(info.primal_res), float(info.dual_res), st.name)
