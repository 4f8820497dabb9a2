"""cvxpy reference: the same MPC problem written directly in cvxpy from the problem object.

It does not use our QP matrices, so agreement with it checks the builder as well as the
backends. Data enter through ``cvxpy.Parameter`` s, so the problem compiles once; a new model
in the step data (LTV, SQP) triggers a rebuild.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from qpmpc.arx import ARXModel
from qpmpc.backends.base import import_optional
from qpmpc.errors import ProblemError, SolveFailed
from qpmpc.options import SolverOptions, native_settings
from qpmpc.problem import MPCProblem, ResolvedStep, StepData
from qpmpc.solution import Solution, Status

__all__ = ["CvxpyReference"]


def _factor(M: np.ndarray) -> np.ndarray:
    """``L`` with ``LᵀL = M`` for a PSD ``M`` (rows with zero weight dropped)."""
    w, V = np.linalg.eigh(M)
    keep = w > 1e-14 * max(1.0, float(w.max(initial=0.0)))
    return (V[:, keep] * np.sqrt(w[keep])).T


class CvxpyReference:
    """Independent cvxpy formulation of an :class:`MPCProblem`.

    Parameters
    ----------
    problem : MPCProblem
    solver : str
        cvxpy solver name, e.g. ``"CLARABEL"`` or ``"OSQP"``.
    options : SolverOptions
        Mapped to the solver's settings with the same table as our backends.

    Examples
    --------
    >>> import numpy as np
    >>> from qpmpc import ARXModel, MPCProblem, StepData
    >>> m = ARXModel(A=[[[0.9]]], B=[[[0.5]]], C=[[[0.1]]])
    >>> pb = MPCProblem(m, horizon=5, soft_outputs=(0,), c_u=1.0, u_min=0, u_max=5, y_lo=21, y_hi=24)
    >>> ref = CvxpyReference(pb)
    >>> ref.solve(StepData([[20.0]], [[0.0]], np.zeros((5, 1)))).status.value
    'solved'
    """

    def __init__(self, problem: MPCProblem, solver: str = "CLARABEL", options: SolverOptions | None = None,
                 *, raise_on_failure: bool = False) -> None:
        self.cp = import_optional("cvxpy", "cvxpy")
        if solver not in self.cp.installed_solvers():
            raise ProblemError(
                f"solver: expected one of cvxpy's installed solvers {self.cp.installed_solvers()}, got {solver!r}"
            )
        self.problem = problem
        self.solver = solver
        self.options = SolverOptions(eps_abs=1e-8, eps_rel=1e-8) if options is None else options
        self.raise_on_failure = raise_on_failure
        self._model: ARXModel | None = None
        self._settings = self._solver_settings()

    def _solver_settings(self) -> dict[str, Any]:
        name = self.solver.lower()
        out = (
            native_settings(name, self.options)
            if name in ("osqp", "clarabel", "scs", "ecos", "piqp", "proxqp", "highs")
            else dict(self.options.backend_options)
        )
        out = {k: v for k, v in out.items() if v is not None}
        out.pop("verbose", None)
        if name == "osqp":
            out.setdefault("polishing", False)
        return out

    def _compile(self, model: ARXModel) -> None:
        cp, pb = self.cp, self.problem
        N, nu, ny, ns, nd = pb.horizon, pb.nu, pb.ny, pb.ns, pb.nd
        p, q, r = model.p, model.q, model.r
        nup = max(q - 1, 1)
        u = cp.Variable((N, nu), name="u")
        y = cp.Variable((N, ny), name="y")
        s = cp.Variable((N, ns), name="s", nonneg=True) if ns else None
        P: dict[str, Any] = {
            "y_past": cp.Parameter((p, ny)), "u_past": cp.Parameter((nup, nu)),
            "d_all": cp.Parameter((r - 1 + N, nd)) if nd else None,
            "c_u": cp.Parameter((N, nu)), "c_y": cp.Parameter((N, ny)),
        }
        cons = []
        for t in range(N):
            A, B, C, e = model.at(t)
            rhs = e
            for i in range(p):
                ys = t - i
                rhs = rhs + A[i] @ (y[ys - 1] if ys >= 1 else P["y_past"][p - 1 + ys])
            for j in range(q):
                us = t - j
                rhs = rhs + B[j] @ (u[us] if us >= 0 else P["u_past"][nup + us])
            if nd:
                for k in range(r):
                    rhs = rhs + C[k] @ P["d_all"][r - 1 + t - k]
            cons.append(y[t] == rhs)
        obj = cp.sum(cp.multiply(P["c_u"], u)) + cp.sum(cp.multiply(P["c_y"], y))
        prev = cp.vstack([P["u_past"][nup - 1:nup], u[:-1]]) if N > 1 else P["u_past"][nup - 1:nup]
        du = u - prev
        R = np.asarray(pb.R)
        if np.any(R):
            obj = obj + cp.sum_squares(du @ _factor(R).T)
        if pb.Q is not None:
            P["y_ref"] = cp.Parameter((N, ny))
            for t in range(N):
                L = _factor(pb.Q[t])
                if L.size:
                    obj = obj + cp.sum_squares(L @ (y[t] - P["y_ref"][t]))
        fin = np.isfinite
        masks = {"u_min": fin(pb.u_min), "u_max": fin(pb.u_max), "y_lo": fin(pb.y_lo), "y_hi": fin(pb.y_hi)}
        for name, mask, expr, sense in (("u_min", masks["u_min"], u, ">="), ("u_max", masks["u_max"], u, "<=")):
            if mask.any():
                P[name] = cp.Parameter((N, nu))
                ti, ii = np.nonzero(mask)
                cons.append(expr[ti, ii] >= P[name][ti, ii] if sense == ">=" else expr[ti, ii] <= P[name][ti, ii])
        if s is not None:  # ns > 0
            P["gamma"] = cp.Parameter((N, ns), nonneg=True)
            obj = obj + cp.sum(cp.multiply(P["gamma"], s)) + 0.5 * cp.sum(cp.multiply(pb.rho, cp.square(s)))
            ysoft = y[:, list(pb.soft_outputs)]
            for name, sense in (("y_lo", ">="), ("y_hi", "<=")):
                mask = masks[name]
                if mask.any():
                    P[name] = cp.Parameter((N, ns))
                    ti, ki = np.nonzero(mask)
                    if sense == ">=":
                        cons.append(ysoft[ti, ki] + s[ti, ki] >= P[name][ti, ki])
                    else:
                        cons.append(ysoft[ti, ki] - s[ti, ki] <= P[name][ti, ki])
        if pb.du_min is not None and pb.du_max is not None:  # set together
            for bound, sense in ((pb.du_min, ">="), (pb.du_max, "<=")):
                mask = fin(bound)
                if mask.any():
                    ti, ii = np.nonzero(mask)
                    cons.append(du[ti, ii] >= bound[ti, ii] if sense == ">=" else du[ti, ii] <= bound[ti, ii])
        if pb.y_min is not None and pb.y_max is not None:  # set together
            for bound, sense in ((pb.y_min, ">="), (pb.y_max, "<=")):
                mask = fin(bound)
                if mask.any():
                    ti, ji = np.nonzero(mask)
                    cons.append(y[ti, ji] >= bound[ti, ji] if sense == ">=" else y[ti, ji] <= bound[ti, ji])
        self._vars = (u, y, s)
        self._params = P
        self._prob = cp.Problem(cp.Minimize(obj), cons)
        self._model = model

    def solve(self, data: StepData | ResolvedStep) -> Solution:
        """Solve one step with cvxpy; the status is mapped as for our backends."""
        cp, pb = self.cp, self.problem
        st = data if isinstance(data, ResolvedStep) else ResolvedStep.from_data(pb, data)
        t0 = time.perf_counter()
        setup = 0.0
        if self._model is not st.model:
            if not isinstance(st.model, ARXModel):
                raise ProblemError(f"model: the cvxpy reference expects an ARXModel, got {type(st.model).__name__}")
            self._compile(st.model)
            setup = time.perf_counter() - t0
        P = self._params
        P["y_past"].value = st.y_past
        P["u_past"].value = st.u_past
        if P["d_all"] is not None:
            P["d_all"].value = np.concatenate((st.d_past, st.d))
        P["c_u"].value = st.c_u
        P["c_y"].value = st.c_y
        for name in ("u_min", "u_max", "y_lo", "y_hi"):
            if name in P:
                P[name].value = np.where(np.isfinite(getattr(st, name)), getattr(st, name), 0.0)
        if "gamma" in P:
            P["gamma"].value = st.gamma
        if "y_ref" in P:
            P["y_ref"].value = st.y_ref
        ts = time.perf_counter()
        message = ""
        try:
            self._prob.solve(
                solver=self.solver, warm_start=self.options.warm_start, verbose=self.options.verbose, **self._settings
            )
            cv_status = self._prob.status
        except cp.error.SolverError as exc:
            cv_status, message = "solver_error", str(exc)
        solve_time = time.perf_counter() - ts
        status = {
            cp.OPTIMAL: Status.SOLVED, cp.OPTIMAL_INACCURATE: Status.INACCURATE, cp.INFEASIBLE: Status.INFEASIBLE,
            cp.INFEASIBLE_INACCURATE: Status.INFEASIBLE, cp.USER_LIMIT: Status.MAX_ITERATIONS,
        }.get(cv_status, Status.ERROR)
        N = pb.horizon
        u, y, s = self._vars
        if status.has_solution and u.value is not None:
            uu, yy = np.array(u.value), np.array(y.value)
            ss = np.array(s.value) if s is not None else np.zeros((N, 0))
            obj = float(self._prob.value)
        else:
            uu, yy, ss = np.full((N, pb.nu), np.nan), np.full((N, pb.ny), np.nan), np.full((N, pb.ns), np.nan)
            obj = float("nan")
        stats = self._prob.solver_stats
        iters = int(stats.num_iters) if stats is not None and stats.num_iters is not None else 0
        sol = Solution(
            status,
            obj,
            uu,
            yy,
            ss,
            iters,
            setup,
            time.perf_counter() - t0 - solve_time - setup,
            solve_time,
            float("nan"),
            float("nan"),
            f"cvxpy:{self.solver}",
            np.zeros(0),
            np.zeros(0),
            message or str(cv_status),
        )
        if self.raise_on_failure and not status.has_solution:
            raise SolveFailed(f"cvxpy/{self.solver}: status {cv_status}", sol)
        return sol
