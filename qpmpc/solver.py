"""MPCSolver: one MPC problem, one persistent backend, value updates every step."""

from __future__ import annotations

import time
from typing import Literal

import numpy as np

from qpmpc.arx import ARXModel
from qpmpc.backends import Backend, make_backend
from qpmpc.build import Form, QPBuilder
from qpmpc.errors import ProblemError, SolveFailed
from qpmpc.options import SolverOptions
from qpmpc.problem import MPCProblem, StepData
from qpmpc.solution import QPResult, Solution

__all__ = ["MPCSolver", "WarmStart"]

WarmStart = Literal["shift", "previous", "none"]


class MPCSolver:
    """Solve an :class:`MPCProblem` step after step with one persistent backend.

    The first :meth:`solve` builds the QP and sets the backend up; every later call writes
    only ``q, lower, upper`` (and the values of ``A``/``P`` when the step brings a new model),
    then warm-starts and solves.

    Parameters
    ----------
    problem : MPCProblem
    backend : str or Backend
        ``"osqp"`` (default), ``"clarabel"``, ``"piqp"``, ``"qpsolvers:<name>"``, or an instance.
    options : SolverOptions, optional
        Tolerances etc. (ignored when ``backend`` is an instance: it carries its own).
    form : {"sparse", "condensed"}
        QP form (outputs as variables, or eliminated).
    warm_start : {"shift", "previous", "none"}
        Warm start with the previous plan shifted by one stage (receding horizon), with the
        previous solution as is, or not at all. Only for backends that can warm start.
    raise_on_failure : bool
        Raise :class:`SolveFailed` when a solve returns no solution, instead of returning
        the failing :class:`Solution`.

    Examples
    --------
    >>> import numpy as np
    >>> from qpmpc import ARXModel, MPCProblem, StepData, MPCSolver
    >>> m = ARXModel(A=[[[0.9]]], B=[[[0.5]]], C=[[[0.1]]])
    >>> pb = MPCProblem(m, horizon=5, soft_outputs=(0,), c_u=1.0, u_min=0, u_max=5, y_lo=21, y_hi=24)
    >>> sol = MPCSolver(pb).solve(StepData([[20.0]], [[0.0]], np.zeros((5, 1))))
    >>> sol.status.value, sol.u.shape
    ('solved', (5, 1))
    """

    def __init__(
        self,
        problem: MPCProblem,
        backend: str | Backend = "osqp",
        *,
        options: SolverOptions | None = None,
        form: Form = "sparse",
        warm_start: WarmStart = "shift",
        raise_on_failure: bool = False,
    ) -> None:
        if warm_start not in ("shift", "previous", "none"):
            raise ProblemError(f"warm_start: expected 'shift', 'previous' or 'none', got {warm_start!r}")
        self.problem = problem
        self.builder = QPBuilder(problem, form)
        if isinstance(backend, Backend):
            self.backend = backend
        else:
            opts = options if options is not None else SolverOptions()
            if warm_start == "none" and opts.warm_start:
                from dataclasses import replace

                opts = replace(opts, warm_start=False)
            self.backend = make_backend(backend, opts)
        self.warm_start = warm_start
        self.raise_on_failure = raise_on_failure
        self._model: ARXModel = problem.model
        self._last: QPResult | None = None
        self._setup_time = 0.0
        self._is_setup = False
        self._stage_w = self.builder.layout.n // problem.horizon
        # rows are grouped stage by stage; the dual shifts by one stage when every stage has as many
        per_stage = sum(mask.sum(axis=1) for mask in self.builder._mask.values())  # noqa: SLF001 - same package
        self._stage_rows = int(per_stage[0]) if np.all(per_stage == per_stage[0]) else None
        # the shifted warm start as one gather each: stages 1..N-1, then the last stage again
        n, m, w = self.builder.layout.n, self.builder.layout.m, self._stage_w
        self._shift_x = np.r_[w:n, n - w:n]
        k = self._stage_rows
        self._shift_y = None if k is None else np.r_[k:m, m - k:m] if k else np.arange(m)
        self._can_warm = self.backend.supports_warm_start and self.backend.options.warm_start

    @property
    def backend_name(self) -> str:
        b = self.backend
        return f"qpsolvers:{b.solver}" if b.name == "qpsolvers" else b.name  # type: ignore[attr-defined]

    def solve(self, data: StepData, u_init: object = None) -> Solution:
        """Solve one step. Never raises on solver failure unless ``raise_on_failure``.

        ``u_init`` is accepted for the planner contract (:class:`qpmpc.plan.Planner`) and unused:
        a convex QP's solution does not depend on it (the warm start is the previous solution)."""
        t0 = time.perf_counter()
        v, model = self.builder.step_vectors(data)
        if not self._is_setup:
            qp = self.builder.build(data)
            ts = time.perf_counter()
            self.backend.setup(qp)
            self._setup_time = time.perf_counter() - ts
            self._is_setup = True
            self._model = model
            update_time = 0.0
        else:
            if model is self._model:
                self.backend.update(q=v.q, lower=v.lower, upper=v.upper, offset=v.offset)
            else:
                kw: dict[str, object] = {"q": v.q, "lower": v.lower, "upper": v.upper, "offset": v.offset,
                                         "A_values": self.builder.A_values(model)}
                if self.builder.P_depends_on_model:
                    kw["P_values"] = self.builder.P_values(model)
                self._model = model
                self.backend.update(**kw)  # type: ignore[arg-type]
            self._warm()
            update_time = time.perf_counter() - t0
        ts = time.perf_counter()
        res = self.backend.solve()
        solve_time = time.perf_counter() - ts
        if res.status.has_solution:
            self._last = res
            u, y, s = self.builder.split(res.x, v, model)
        else:
            N, pb = self.problem.horizon, self.problem
            u, y, s = np.full((N, pb.nu), np.nan), np.full((N, pb.ny), np.nan), np.full((N, pb.ns), np.nan)
        sol = Solution.of(res.status, res.objective, u, y, s, res.iterations, self._setup_time, update_time, solve_time,
                          res.primal_residual, res.dual_residual, self.backend_name, res.x, res.y, res.message)
        if self.raise_on_failure and not res.status.has_solution:
            raise SolveFailed(f"{self.backend_name}: solve ended with status {res.status.value} ({res.message})", sol)
        return sol

    def _warm(self) -> None:
        if self.warm_start != "shift" or not self._can_warm or self._last is None:
            return
        ys = None if self._shift_y is None else self._last.y[self._shift_y]
        self.backend.warm_start(self._last.x[self._shift_x], ys)
