"""Native PIQP backend (proximal interior point), set up once and updated in place.

``l ≤ Az ≤ u`` maps to PIQP's ``A_eq z = b`` (equality rows) and ``h_l ≤ G z ≤ h_u`` (all other
rows, infinite sides allowed). Updates: vectors and the values of ``P``, ``A``, ``G`` on the same
pattern. No warm start in PIQP's Python interface. ``backend_options`` may set
``kkt_solver`` by name (e.g. ``"sparse_multistage"``).
"""

from __future__ import annotations

import time

import numpy as np

from qpmpc.backends._rows import RowSelection, equality_rows
from qpmpc.backends.base import Backend, import_optional, nan_result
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
        self._in = np.flatnonzero(~eq)
        self._A = RowSelection(qp.A, self._eq, np.ones(self._eq.size))
        self._G = RowSelection(qp.A, self._in, np.ones(self._in.size))
        args = self._args(qp, full=True)
        self._solver.setup(**args)

    def _args(self, qp: QP, *, full: bool, A_values: bool = False) -> dict[str, object]:
        out: dict[str, object] = {"c": qp.q}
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

    def _update(self, new: QP, *, q, lower, upper, A_values, P_values) -> None:  # type: ignore[no-untyped-def]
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
            return nan_result(Status.ERROR, qp.n, qp.m, solve_time_s=time.perf_counter() - t0, message=f"piqp raised {exc!r}")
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
        return QPResult(status, x, y, qp.objective(x), int(info.iter), dt,
                        float(info.primal_res), float(info.dual_res), st.name)
