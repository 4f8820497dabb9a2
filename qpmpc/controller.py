"""Receding-horizon control with fallbacks (docs/design.md §6): a bad step never ends the loop."""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpmpc.errors import ProblemError
from qpmpc.plan import Plan, Planner
from qpmpc.problem import StepData

__all__ = ["MPCController", "Planner", "StepReport"]


@dataclass(frozen=True)
class StepReport:
    """What happened at one control step.

    ``source`` is ``"solution"`` (the plan just solved), ``"shifted"`` (the previous plan moved
    on by one step) or ``"safe"`` (the safe default input). ``wall_time_s`` is the whole step;
    ``linearize_time_s`` the surrogate linearisations (SQP; 0 for a linear QP, the gradient
    evaluations for GDM/SLSQP) and ``solve_time_s`` the QP update and solve time (NaN when not
    reported). ``y_next`` is the plan's prediction of the next output ``y[1]`` (problem units;
    ``None`` for a fallback), for offset estimation.
    """

    u: NDArray[np.float64]
    source: str
    status: str
    objective: float
    iterations: int
    wall_time_s: float
    message: str = ""
    linearize_time_s: float = float("nan")
    solve_time_s: float = float("nan")
    y_next: NDArray[np.float64] | None = None


@dataclass
class MPCController:
    """Apply the first input of each plan; on failure fall back and count it.

    A failed or inaccurate solve (by ``accept``), invalid step data, a NaN in the data, or an
    exception raised by the planner never raise out of :meth:`step`: the previous plan shifted by
    one step is applied while it lasts, then ``safe_input``.

    Parameters
    ----------
    solver : Planner
        QP (:class:`~qpmpc.solver.MPCSolver`), SQP or a baseline planner.
    safe_input : array_like
        ``(nu,)`` input applied when no plan is left (e.g. the baseline controller's choice).
    accept : tuple of str
        Statuses whose plan is applied (default: solved and inaccurate).

    Examples
    --------
    >>> import numpy as np
    >>> from qpmpc import ARXModel, MPCProblem, MPCSolver, StepData
    >>> m = ARXModel(A=[[[0.9]]], B=[[[0.5]]], C=[[[0.1]]])
    >>> pb = MPCProblem(m, horizon=5, soft_outputs=(0,), c_u=1.0, u_min=0, u_max=5, y_lo=21, y_hi=24)
    >>> ctl = MPCController(MPCSolver(pb), safe_input=[0.0])
    >>> rep = ctl.step(StepData([[20.0]], [[0.0]], np.zeros((5, 1))))
    >>> rep.source, ctl.fallbacks
    ('solution', 0)
    >>> ctl.step(StepData([[np.nan]], [[0.0]], np.zeros((5, 1)))).source
    'shifted'
    """

    solver: Planner
    safe_input: ArrayLike
    accept: tuple[str, ...] = ("solved", "inaccurate")
    fallbacks: int = 0
    sources: Counter[str] = field(default_factory=Counter)
    _plan: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        nu = self.solver.problem.nu
        safe = np.asarray(self.safe_input, dtype=np.float64)
        if safe.shape != (nu,) or not np.all(np.isfinite(safe)):
            raise ProblemError(f"safe_input: expected {nu} finite values, got {safe.tolist()}")
        self.safe_input = safe

    def step(self, data: StepData) -> StepReport:
        """Solve one step and return the input to apply with its provenance."""
        t0 = time.perf_counter()
        sol: Plan | None = None
        message = ""
        try:
            sol = self.solver.solve(data)
        except (ProblemError, ValueError, FloatingPointError) as exc:
            message = f"invalid step data: {exc}"
        except Exception as exc:  # noqa: BLE001 - a planner's crash is one bad step, never the end of the loop
            message = f"planner raised {type(exc).__name__}: {exc}"
        if sol is not None and sol.status.value in self.accept and sol.status.has_solution:
            self._plan = sol.u
            tm = sol.timings
            self.sources["solution"] += 1
            return StepReport(u=np.array(sol.u[0], dtype=np.float64), source="solution", status=sol.status.value,
                              objective=sol.objective, iterations=sol.iterations, wall_time_s=time.perf_counter() - t0,
                              message="", linearize_time_s=tm.linearize_s, solve_time_s=tm.qp_s,
                              y_next=np.array(sol.y[0], dtype=np.float64))
        if sol is not None:
            message = f"solver status {sol.status.value}: {sol.message}"
        rep = self.fallback(message, t0)
        if sol is None:
            return rep
        tm = sol.timings
        return StepReport(u=rep.u, source=rep.source, status=sol.status.value, objective=sol.objective,
                          iterations=sol.iterations, wall_time_s=rep.wall_time_s, message=message,
                          linearize_time_s=tm.linearize_s, solve_time_s=tm.qp_s)

    def fallback(self, message: str = "", t0: float | None = None) -> StepReport:
        """Apply the fallback without solving (the step's data could not be assembled)."""
        t0 = time.perf_counter() if t0 is None else t0
        self.fallbacks += 1
        if self._plan is not None and len(self._plan) > 1:
            self._plan = self._plan[1:]
            u, source = self._plan[0], "shifted"
        else:
            self._plan = None
            u, source = np.asarray(self.safe_input), "safe"
        self.sources[source] += 1
        return StepReport(u=np.array(u, dtype=np.float64), source=source, status="error", objective=float("nan"),
                          iterations=0, wall_time_s=time.perf_counter() - t0, message=message)

