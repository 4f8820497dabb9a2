r"""Any solver of ``qpsolvers`` by name, fed from our one QP form.

``l ≤ Az ≤ u`` becomes qpsolvers' ``Gz ≤ h`` (finite upper sides, and negated finite lower
sides) and ``A_eq z = b``. The stacked matrices are built once at setup and only their values
are rewritten; qpsolvers itself builds a new solver on every call (it has no update API), so
this backend is "persistent" only on our side. Warm start goes through ``initvals``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpmpc.backends._rows import RowSelection, equality_rows
from qpmpc.backends.base import Backend, import_optional, nan_result
from qpmpc.errors import BackendNotFound, OptionError, ProblemError
from qpmpc.options import TOLERANCE_TABLE, SolverOptions, native_settings
from qpmpc.qp import QP
from qpmpc.solution import QPResult, Status

__all__ = ["QpsolversBackend"]


#: solvers whose time limit qpsolvers passes through (and our table maps)
_TIME_LIMIT = frozenset({"osqp", "clarabel", "highs"})


def _osqp_names() -> frozenset[str]:
    from qpmpc.backends.osqp_ import OSQP_SETTINGS

    return OSQP_SETTINGS


def _clarabel_names() -> frozenset[str]:
    import clarabel

    return frozenset(a for a in dir(clarabel.DefaultSettings()) if not a.startswith("_"))


def _piqp_names() -> frozenset[str]:
    import piqp

    return frozenset(a for a in dir(piqp.SparseSolver().settings) if not a.startswith("_")) | {"backend"}


def _daqp_names() -> frozenset[str]:
    from qpmpc.backends.daqp_ import DAQP_SETTINGS

    return DAQP_SETTINGS


def _proxqp_names() -> frozenset[str]:
    import re

    import proxsuite

    head = (proxsuite.proxqp.sparse.solve.__doc__ or "").split("->", 1)[0]
    return frozenset(re.findall(r"(\w+):", head)) - {"H", "g", "A", "b", "C", "l", "u", "x", "y", "z"} | {"backend"}


def _highs_names() -> frozenset[str]:
    import highspy

    return frozenset(a for a in dir(highspy.Highs().getOptions()) if not a.startswith("_"))


def _scs_names() -> frozenset[str]:
    return frozenset({"max_iters", "eps_abs", "eps_rel", "eps_infeas", "alpha", "rho_x", "scale", "normalize",
                      "adaptive_scale", "acceleration_lookback", "acceleration_interval", "time_limit_secs",
                      "write_data_filename", "log_csv_filename", "warm_start"})


_NAMES = {"osqp": _osqp_names, "clarabel": _clarabel_names, "piqp": _piqp_names, "daqp": _daqp_names,
          "proxqp": _proxqp_names, "highs": _highs_names, "scs": _scs_names}


def _valid_names(solver: str) -> frozenset[str] | None:
    """Return the setting names ``solver`` accepts through qpsolvers (``None``: not known here)."""
    fn = _NAMES.get(solver)
    if fn is None:
        return None
    try:
        return fn()
    except Exception:  # noqa: BLE001 - a solver whose settings cannot be listed is treated as unknown
        return None


class QpsolversBackend(Backend):
    """Solve through ``qpsolvers.solve_problem(..., solver=<name>)``.

    Parameters
    ----------
    solver : str
        A name in ``qpsolvers.available_solvers`` (e.g. ``"piqp"``, ``"daqp"``, ``"proxqp"``).
    options : SolverOptions

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> from qpmpc import QP
    >>> qp = QP(sp.csc_matrix(np.eye(1)), np.array([-2.0]), sp.csc_matrix(np.eye(1)), np.zeros(1), np.ones(1))
    >>> b = QpsolversBackend("clarabel"); b.setup(qp); r = b.solve()
    >>> (r.status.value, round(float(r.x[0]), 4))
    ('solved', 1.0)
    """

    name = "qpsolvers"
    supports_warm_start = True

    def __init__(self, solver: str, options: SolverOptions | None = None) -> None:
        super().__init__(options)
        qpsolvers = import_optional("qpsolvers", "qpsolvers")
        if solver not in qpsolvers.available_solvers:
            raise BackendNotFound(
                f"solver: expected one of the installed qpsolvers backends {sorted(qpsolvers.available_solvers)}, "
                f"got {solver!r}; "
                'install more with: pip install "qpmpc-buildings[qpsolvers]"'
            )
        self.solver = solver
        self._qpsolvers = qpsolvers
        if self.options.time_limit_s is not None and solver not in _TIME_LIMIT:
            raise OptionError(f"time_limit_s: qpsolvers:{solver} cannot honour a time limit through qpsolvers "
                               f"(only {sorted(_TIME_LIMIT)} can); expected None, got {self.options.time_limit_s!r}")
        if self.options.max_iter is not None and solver not in TOLERANCE_TABLE:
            raise OptionError(f"max_iter: no iteration setting of qpsolvers:{solver} is known; expected None, "
                               f"got {self.options.max_iter!r}")
        valid = _valid_names(solver)
        if valid is not None:
            if solver in TOLERANCE_TABLE:
                native_settings(solver, self.options, valid)  # refuses options the solver cannot honour
            unknown = sorted(set(self.options.backend_options) - valid)
            if unknown:
                raise OptionError(f"backend_options: unknown qpsolvers:{solver} setting(s) {unknown}; "
                                   f"valid names: {sorted(valid)}")
        elif self.options.backend_options:
            raise OptionError(f"backend_options: the settings of qpsolvers:{solver} are not known here, so "
                               f"{sorted(self.options.backend_options)} cannot be checked; use a solver among "
                               f"{sorted(_NAMES)} or none")
        self._dense = solver not in qpsolvers.sparse_solvers
        self._x0: np.ndarray | None = None

    def _settings(self) -> dict[str, Any]:
        if self.solver in TOLERANCE_TABLE:
            out = native_settings(self.solver, self.options)
        else:
            out = dict(self.options.backend_options)
        for k in [k for k, v in out.items() if v is None]:
            del out[k]
        out.pop("warm_starting", None) if self.solver != "osqp" else None
        out.pop("verbose", None)
        return out

    def _setup(self, qp: QP) -> None:
        eq = equality_rows(qp)
        self._eq = np.flatnonzero(eq)
        self._up = np.flatnonzero(~eq & np.isfinite(qp.upper))
        self._lo = np.flatnonzero(~eq & np.isfinite(qp.lower))
        self._Gsel = RowSelection(qp.A, np.concatenate((self._up, self._lo)),
                                  np.concatenate((np.ones(self._up.size), -np.ones(self._lo.size))))
        self._Asel = RowSelection(qp.A, self._eq, np.ones(self._eq.size))
        self._fin = (np.isfinite(qp.lower), np.isfinite(qp.upper))
        self._P_full = qp.full_P()
        self._x0 = None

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
        if (lower is not None or upper is not None) and not (
            np.array_equal(np.isfinite(new.lower), self._fin[0])
            and np.array_equal(np.isfinite(new.upper), self._fin[1])
        ):
            raise ProblemError("lower/upper: the set of finite bounds changed since setup; build a new solver")
        if P_values is not None:
            self._P_full = new.full_P()

    def warm_start(self, x: NDArray[np.float64], y: NDArray[np.float64] | None = None) -> None:
        self._x0 = np.asarray(x, dtype=np.float64)

    def solve(self) -> QPResult:
        qp = self.qp
        G = self._Gsel.matrix(qp.A.data)
        h = np.concatenate((qp.upper[self._up], -qp.lower[self._lo]))
        A = self._Asel.matrix(qp.A.data) if self._eq.size else None
        b = qp.lower[self._eq] if self._eq.size else None
        P = self._P_full
        if self._dense:
            P, G = P.toarray(), G.toarray()
            A = A.toarray() if A is not None else None
        problem = self._qpsolvers.Problem(P, qp.q, G, h, A, b)
        t0 = time.perf_counter()
        try:
            sol = self._qpsolvers.solve_problem(
                problem, solver=self.solver, initvals=self._x0, verbose=self.options.verbose, **self._settings()
            )
        except Exception as exc:  # noqa: BLE001 - a solver failure is a status
            return nan_result(
                Status.ERROR, qp.n, qp.m, solve_time_s=time.perf_counter() - t0, message=f"{self.solver} raised {exc!r}"
            )
        dt = time.perf_counter() - t0
        if not sol.found or sol.x is None or not np.all(np.isfinite(sol.x)):
            return nan_result(Status.ERROR, qp.n, qp.m, solve_time_s=dt, message=f"{self.solver}: no solution found")
        x = np.asarray(sol.x, dtype=np.float64)
        y = np.zeros(qp.m)
        if sol.y is not None and self._eq.size:
            y[self._eq] = sol.y
        if sol.z is not None:
            z = np.asarray(sol.z)
            y[self._up] += z[: self._up.size]
            y[self._lo] -= z[self._up.size:]
        r_prim = float(sol.primal_residual()) if sol.x is not None else float("nan")
        r_dual = float(sol.dual_residual()) if sol.z is not None else float("nan")
        if self.options.warm_start:
            self._x0 = x
        return QPResult(
            Status.SOLVED,
            x,
            y,
            qp.objective(x),
            int(sol.extras.get("iter", 0) or 0) if isinstance(sol.extras, dict) else 0,
            dt,
            r_prim,
            r_dual,
            "found",
        )
