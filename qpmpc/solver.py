"""MPCSolver: one MPC problem, one persistent backend, value updates every step."""

from __future__ import annotations

import time
from typing import Literal, cast

import numpy as np
from numpy.typing import NDArray

from qpmpc.arx import ARXModel
from qpmpc.backends import Backend, make_backend
from qpmpc.backends._base_scaled import ScaledBackend, scaled_seam
from qpmpc.build import Form, QPBuilder
from qpmpc.certificate import Certifier
from qpmpc.errors import ProblemError, QPMPCError, SolveFailed
from qpmpc.options import SolverOptions
from qpmpc.prediction import Prediction
from qpmpc.problem import MPCProblem, ResolvedStep, StepData
from qpmpc.solution import QPResult, Solution, Status

__all__ = ["MPCSolver", "WarmStart"]

WarmStart = Literal["shift", "previous", "none"]
NAN = float("nan")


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
    certify : bool
        Check every answer the backend calls solved against our own QP data
        (:mod:`qpmpc.certificate`: bound violation row by row, dual residual, duality gap, at
        10× the requested ``eps_abs``/``eps_rel``, the gap's parts at 5×). A failing answer of a
        backend that can continue (OSQP: from its iterate at a tenth of the tolerances) is
        refined once; one that still fails is returned as ``inaccurate`` with the reason in
        ``message``. On by default; its cost is in ``benchmarks/RESULTS.md``.
    scale : bool, optional
        Hand the backend the row- and column-scaled QP (:mod:`qpmpc.build.scaling`, Ruiz
        equilibration fixed at setup); answers, duals and the certificate stay in the user's units.
        Default: on for ``"osqp"`` (its convergence depends on the units, measured in
        ``benchmarks/RESULTS.md``), off for the other backends and for a backend instance.

    A solver that raises, or refuses a setup or an update (extreme data it cannot take),
    gives a ``Solution`` with status ``error`` and NaN arrays: never the previous step's plan.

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
        certify: bool = True,
        scale: bool | None = None,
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
        self.backend = scaled_seam(self.backend, backend if isinstance(backend, str) else None, scale)
        self.backend.bind(self.builder.layout)  # structure-exploiting backends read the stages
        self.warm_start = warm_start
        self.raise_on_failure = raise_on_failure
        self._model: ARXModel | Prediction = problem.model
        self._last: QPResult | None = None
        self._setup_time = 0.0
        self._is_setup = False
        self._stage_w = self.builder.layout.n // problem.horizon
        # rows are grouped stage by stage; the dual shifts by one stage when every stage has as many
        masks = self.builder._mask.values()  # noqa: SLF001 - same package
        per_stage = cast("NDArray[np.int_]", sum(mask.sum(axis=1) for mask in masks))  # the masks are never empty
        self._stage_rows = int(per_stage[0]) if np.all(per_stage == per_stage[0]) else None
        # the shifted warm start as one gather each: stages 1..N-1, then the last stage again
        n, m, w = self.builder.layout.n, self.builder.layout.m, self._stage_w
        self._shift_x = np.r_[w:n, n - w:n]
        k = self._stage_rows
        self._shift_y = None if k is None else np.r_[k:m, m - k:m] if k else np.arange(m)
        self._can_warm = self.backend.supports_warm_start and self.backend.options.warm_start
        if not isinstance(certify, bool):
            raise ProblemError(f"certify: expected True or False, got {certify!r}")
        o = self.backend.options
        self.certifier = Certifier(o.eps_abs, o.eps_rel) if certify else None
        self._no_Q = problem.Q is None

    @property
    def backend_name(self) -> str:
        b = self.backend.inner if isinstance(self.backend, ScaledBackend) else self.backend
        return f"qpsolvers:{b.solver}" if b.name == "qpsolvers" else b.name  # type: ignore[attr-defined]

    def solve(self, data: StepData, u_init: object = None) -> Solution:
        """Solve one step. Never raises on solver failure unless ``raise_on_failure``.

        ``u_init`` is accepted for the planner contract (:class:`qpmpc.plan.Planner`) and unused:
        a convex QP's solution does not depend on it (the warm start is the previous solution).
        """
        t0 = time.perf_counter()
        if self._no_Q and getattr(data, "y_ref", None) is not None:
            ResolvedStep.from_data(self.problem, data)  # raises: a reference without Q would be ignored
        v, model = self.builder.step_vectors(data)
        update_time = 0.0
        try:
            if not self._is_setup:
                qp = self.builder.build(data)
                ts = time.perf_counter()
                self.backend.setup(qp)
                self._setup_time = time.perf_counter() - ts
                self._is_setup = True
                self._model = model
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
        except QPMPCError:
            raise  # our own validation (bad data, unknown options): the caller's error, not a status
        except Exception as exc:  # noqa: BLE001 - a solver refusing our data is a status, not a stale plan
            self._last = None
            self._is_setup = False  # the solver's data are now unknown: the next step sets it up afresh
            return self._failed(Status.ERROR, f"{self.backend_name} refused the data: {exc!r}", update_time)
        ts = time.perf_counter()
        res = self.backend.solve()
        solve_time = time.perf_counter() - ts
        status, message, r_prim, r_dual, gap = res.status, res.message, res.primal_residual, res.dual_residual, NAN
        iters = res.iterations
        if status.has_solution:
            if self.certifier is not None:
                cert = self.certifier.check(self.backend.qp, res.x, res.y)
                if not cert.ok and status is Status.SOLVED:
                    ts = time.perf_counter()
                    again = self.backend.refine()
                    solve_time += time.perf_counter() - ts
                    if again is not None:
                        iters += again.iterations
                    if again is not None and again.status is Status.SOLVED:
                        cert2 = self.certifier.check(self.backend.qp, again.x, again.y)
                        if cert2.ok:
                            res, cert, message = again, cert2, f"{again.message} (refined at tolerances / 10)"
                    if not cert.ok:
                        status, message = Status.INACCURATE, f"{message}; certificate: {cert.reason}"
                r_prim, r_dual, gap = cert.primal_residual, cert.dual_residual, cert.gap
            self._last = res
            u, y, s = self.builder.split(res.x, v, model)
        else:
            self._last = None
            N, pb = self.problem.horizon, self.problem
            u, y, s = np.full((N, pb.nu), np.nan), np.full((N, pb.ny), np.nan), np.full((N, pb.ns), np.nan)
        sol = Solution.of(status, res.objective, u, y, s, iters, self._setup_time, update_time, solve_time,
                          r_prim, r_dual, self.backend_name, res.x, res.y, message, gap)
        if self.raise_on_failure and not status.has_solution:
            raise SolveFailed(f"{self.backend_name}: solve ended with status {status.value} ({message})", sol)
        return sol

    def _failed(self, status: Status, message: str, update_time: float) -> Solution:
        N, pb, lay = self.problem.horizon, self.problem, self.builder.layout
        sol = Solution.of(status, NAN, np.full((N, pb.nu), np.nan), np.full((N, pb.ny), np.nan),
                          np.full((N, pb.ns), np.nan), 0, self._setup_time, update_time, 0.0, NAN, NAN,
                          self.backend_name, np.full(lay.n, np.nan), np.full(lay.m, np.nan), message, NAN)
        if self.raise_on_failure:
            raise SolveFailed(f"{self.backend_name}: solve ended with status {status.value} ({message})", sol)
        return sol

    def _warm(self) -> None:
        if self.warm_start != "shift" or not self._can_warm or self._last is None:
            return
        ys = None if self._shift_y is None else self._last.y[self._shift_y]
        self.backend.warm_start(self._last.x[self._shift_x], ys)
