"""Native OSQP backend: set up once, ``update`` vectors and matrix values, warm start."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from qpmpc.backends.base import Backend, all_finite, import_optional, nan_result
from qpmpc.errors import OptionError
from qpmpc.options import native_settings
from qpmpc.qp import QP
from qpmpc.solution import QPResult, Status

__all__ = ["OSQPBackend", "OSQPUpdateRefused"]

_STATUS = {
    "solved": Status.SOLVED,
    "solved inaccurate": Status.INACCURATE,
    "primal infeasible": Status.INFEASIBLE,
    "primal infeasible inaccurate": Status.INFEASIBLE,
    "dual infeasible": Status.ERROR,
    "dual infeasible inaccurate": Status.ERROR,
    "maximum iterations reached": Status.MAX_ITERATIONS,
    "run time limit reached": Status.TIME_LIMIT,
    "problem non convex": Status.ERROR,
    "interrupted": Status.ERROR,
    "unsolved": Status.ERROR,
}

#: settings of OSQP 1.x accepted in ``backend_options``
OSQP_SETTINGS = frozenset({
    "adaptive_rho", "adaptive_rho_fraction", "adaptive_rho_interval", "adaptive_rho_tolerance", "alpha",
    "check_dualgap", "check_termination", "delta", "eps_abs", "eps_dual_inf", "eps_prim_inf", "eps_rel",
    "max_iter", "polish_refine_iter", "polishing", "rho", "scaled_termination", "scaling", "sigma",
    "time_limit", "verbose", "warm_starting",
})


class OSQPUpdateRefused(RuntimeError):
    """OSQP rejected new data (its update returned a non-zero code): the loaded data are stale."""


class OSQPBackend(Backend):
    """OSQP 1.x (ADMM). Updates: ``q, l, u`` and the values of ``P``/``A``; warm start x and y.

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> from qpmpc import QP, SolverOptions
    >>> qp = QP(sp.csc_matrix(np.eye(1)), np.array([-2.0]), sp.csc_matrix(np.eye(1)), np.zeros(1), np.ones(1))
    >>> b = OSQPBackend(SolverOptions(eps_abs=1e-8, eps_rel=1e-8)); b.setup(qp)
    >>> r = b.solve(); (r.status.value, round(float(r.x[0]), 6))
    ('solved', 1.0)
    """

    name = "osqp"
    supports_warm_start = True

    def _setup(self, qp: QP) -> None:
        osqp = import_optional("osqp", "osqp")
        settings = native_settings("osqp", self.options, OSQP_SETTINGS)
        if self.options.time_limit_s is None:
            settings.pop("time_limit", None)
        if self.options.max_iter is None:
            settings.pop("max_iter", None)
        for k, v in self.options.backend_options.items():
            if isinstance(v, str) or not isinstance(v, (bool, int, float, np.integer, np.floating)):
                raise OptionError(f"backend_options[{k!r}]: expected a number or a bool for OSQP, got {v!r}")
        self._solver = osqp.OSQP()
        self._solver.setup(qp.P, qp.q, qp.A, qp.lower, qp.upper, **settings)
        # OSQP 1.x's Python wrapper rebuilds an info namespace and re-imports a constant on
        # every call (about 30 µs, measured); its extension object offers the same calls
        # without that overhead. Fall back to the public API if the layout ever changes.
        ext = getattr(self._solver, "_solver", None)
        needed = ("update_data_vec", "update_data_mat", "solve", "warm_start")
        self._ext = ext if ext is not None and all(hasattr(ext, a) for a in needed) else None
        self._inf = float(osqp.constant("OSQP_INFTY")) if self._ext is not None else np.inf
        self._lbuf, self._ubuf = np.empty(qp.m), np.empty(qp.m)  # clipped bounds handed to OSQP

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
        ext = self._ext
        if ext is not None:
            inf = self._inf
            if q is not None or lower is not None or upper is not None:
                rc = ext.update_data_vec(q=q, l=None if lower is None else np.maximum(lower, -inf, out=self._lbuf),
                                         u=None if upper is None else np.minimum(upper, inf, out=self._ubuf))
                if rc:
                    raise OSQPUpdateRefused(f"osqp refused the new vectors q/l/u (exit code {rc})")
            if A_values is not None or P_values is not None:
                rc = ext.update_data_mat(P_x=P_values, P_i=None, A_x=A_values, A_i=None)
                if rc:
                    raise OSQPUpdateRefused(f"osqp refused the new matrix values P/A (exit code {rc})")
            return
        kw = {}
        if q is not None:
            kw["q"] = q
        if lower is not None:
            kw["l"] = lower
        if upper is not None:
            kw["u"] = upper
        if A_values is not None:
            kw["Ax"] = A_values
        if P_values is not None:
            kw["Px"] = P_values
        if kw:
            rc = self._solver.update(**kw)  # the public wrapper drops the code (None); the certificate still checks
            if rc:
                raise OSQPUpdateRefused(f"osqp refused the update of {sorted(kw)} (exit code {rc})")

    def warm_start(self, x: NDArray[np.float64], y: NDArray[np.float64] | None = None) -> None:
        if self._ext is not None:
            self._ext.warm_start(x, y)
        elif y is None:
            self._solver.warm_start(x=x)
        else:
            self._solver.warm_start(x=x, y=y)

    def refine(self) -> QPResult | None:
        """Continue from the current iterate at a tenth of the tolerances, then restore them.

        ADMM's "solved" is judged on global norms; our certificate judges each row.
        """
        st = self._solver.settings
        ea, er = float(st.eps_abs), float(st.eps_rel)
        self._solver.update_settings(eps_abs=ea / 10.0, eps_rel=er / 10.0)
        try:
            return self.solve()
        finally:
            self._solver.update_settings(eps_abs=ea, eps_rel=er)

    def solve(self) -> QPResult:
        qp = self.qp
        try:
            if self._ext is not None:
                self._ext.solve()
                info, sol = self._ext.info, self._ext.solution
                x, y = sol.x, sol.y  # fresh arrays on every access (the extension copies out)
            else:
                r = self._solver.solve(raise_error=False)
                info, x, y = r.info, r.x, r.y
                x, y = (None if x is None else np.array(x)), (None if y is None else np.array(y))
        except Exception as exc:  # noqa: BLE001 - a solver failure is a status
            return nan_result(Status.ERROR, qp.n, qp.m, message=f"osqp raised {exc!r}")
        name = str(info.status)
        status = _STATUS.get(name, Status.ERROR)
        t = float(info.solve_time + info.update_time + getattr(info, "polish_time", 0.0))
        if not status.has_solution or x is None or not all_finite(x):
            status = status if not status.has_solution else Status.ERROR
            return nan_result(status, qp.n, qp.m, iterations=int(info.iter), solve_time_s=t, message=name)
        return QPResult.of(status, x, y, float(info.obj_val) + qp.offset, int(info.iter), t,
                        float(info.prim_res), float(info.dual_res), name)

