"""Native DAQP backend (dual active set, dense), set up once, updated, warm-started.

DAQP solves ``min ½xᵀHx + fᵀx s.t. blower ≤ Ax ≤ bupper`` with dense matrices; equality rows
are marked with sense 5. It suits small QPs, especially the condensed form (outputs
eliminated, ``H`` positive definite when ``R ≻ 0`` and ``ρ > 0``). After ``update`` DAQP
starts from the previous active set, which is its warm start. A singular ``H`` (``R`` absent
or rank-deficient, sparse form without tracking) is handled by DAQP's own proximal default
(``eps_prox = -1e-6``: proximal iterations only where needed). An earlier ``eps_prox = -1.0``
returned suboptimal "solved" answers (up to 226× the optimal cost) and false infeasibility
verdicts on such problems; set ``backend_options={"eps_prox": ...}`` only with care.
``time_limit_s`` maps to DAQP's ``time_limit`` (exit flag -7).
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from qpmpc.backends._rows import equality_rows
from qpmpc.backends.base import Backend, all_finite, import_optional, nan_result
from qpmpc.options import native_settings
from qpmpc.qp import QP
from qpmpc.solution import QPResult, Status

__all__ = ["DAQPBackend"]

_BIG = 1e30
DAQP_SETTINGS = frozenset({"primal_tol", "dual_tol", "zero_tol", "pivot_tol", "progress_tol", "cycle_tol", "iter_limit",
                           "fval_bound", "eps_prox", "eta_prox", "rho_soft", "rel_subopt", "abs_subopt", "sing_tol",
                           "refactor_tol", "eq_reduction", "presolve", "time_limit", "w_soft"})


class DAQPBackend(Backend):
    """DAQP (dense dual active-set).

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> from qpmpc import QP
    >>> qp = QP(sp.csc_matrix(np.eye(1)), np.array([-2.0]), sp.csc_matrix(np.eye(1)), np.zeros(1), np.ones(1))
    >>> b = DAQPBackend(); b.setup(qp); r = b.solve()
    >>> (r.status.value, round(float(r.x[0]), 6))
    ('solved', 1.0)
    """

    name = "daqp"
    supports_warm_start = False  # the active set carries over by itself

    def _setup(self, qp: QP) -> None:
        daqp = import_optional("daqp", "daqp")
        self._model = daqp.Model()
        eq = equality_rows(qp)
        self._sense = np.where(eq, 5, 0).astype(np.int32)
        H = qp.full_P().toarray()
        A = qp.A.toarray()
        st = native_settings("daqp", self.options, DAQP_SETTINGS)
        self._model.setup(H, qp.q.copy(), A, np.minimum(qp.upper, _BIG), np.maximum(qp.lower, -_BIG), self._sense)
        settings = dict(self._model.settings)
        settings.update({k: v for k, v in st.items() if v is not None})
        self._model.settings = settings
        self._H, self._A = H, A
        # DAQP's own copies of the vectors, rewritten in place at each update
        self._fbuf, self._lbuf, self._ubuf = np.empty(qp.n), np.empty(qp.m), np.empty(qp.m)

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
        kw: dict[str, object] = {}
        if q is not None:
            np.copyto(self._fbuf, new.q)
            kw["f"] = self._fbuf
        if upper is not None:
            kw["bupper"] = np.minimum(new.upper, _BIG, out=self._ubuf)
        if lower is not None:
            kw["blower"] = np.maximum(new.lower, -_BIG, out=self._lbuf)
        if A_values is not None:
            self._A = new.A.toarray()
            kw["A"] = self._A
        if P_values is not None:
            self._H = new.full_P().toarray()
            kw["H"] = self._H
        if kw:
            self._model.update(**kw)

    def solve(self) -> QPResult:
        qp = self.qp
        t0 = time.perf_counter()
        try:
            x, fval, flag, info = self._model.solve()
        except Exception as exc:  # noqa: BLE001
            return nan_result(
                Status.ERROR, qp.n, qp.m, solve_time_s=time.perf_counter() - t0, message=f"daqp raised {exc!r}"
            )
        dt = time.perf_counter() - t0
        if flag in (1, 2):
            status = Status.SOLVED
        elif flag == -1:
            status = Status.INFEASIBLE
        elif flag == -4:
            status = Status.MAX_ITERATIONS
        elif flag == -7:
            status = Status.TIME_LIMIT
        else:
            status = Status.ERROR
        x = np.array(x, dtype=np.float64)
        if not status.has_solution or not all_finite(x):
            status = status if not status.has_solution else Status.ERROR
            return nan_result(
                status,
                qp.n,
                qp.m,
                iterations=int(info.get("iterations", 0)),
                solve_time_s=dt,
                message=f"exitflag {flag}",
            )
        y = np.array(info["lam"], dtype=np.float64) if "lam" in info else np.zeros(qp.m)
        # ½xᵀHx + qᵀx + offset with the dense H already at hand (DAQP's fval may include its
        # proximal term)
        obj = float(x @ (0.5 * (self._H @ x) + qp.q)) + qp.offset
        return QPResult.of(
            status, x, y, obj, int(info.get("iterations", 0)), dt, float("nan"), float("nan"), f"exitflag {flag}"
        )
