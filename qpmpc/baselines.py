r"""The paper's baselines on the same objective: GDM (projected Adam) and SciPy SLSQP (docs/design.md §5).

Both minimise the MPC objective of docs/design.md §3 over the inputs ``U`` with the outputs given by
the nonlinear rollout ``Y = F(U)`` and the comfort penalty in ReLU form
(:func:`qpmpc.sqp.mpc_objective`), input boxes as bounds. The gradient is

.. math::  \nabla_U J = \partial_U J + (\partial Y/\partial U)^\top \partial_Y J,

with the vector-Jacobian product from the model's ``rollout_vjp`` when it has one (a torch
surrogate: one backward pass), else from its linearisation (``G`` of a
:class:`~qpmpc.prediction.Prediction` or of the LTV-ARX chain).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np
from numpy.typing import NDArray

from qpmpc.arx import ARXModel
from qpmpc.build import prediction_matrix
from qpmpc.errors import ProblemError
from qpmpc.plan import PlanResult, Timings
from qpmpc.prediction import Prediction
from qpmpc.problem import MPCProblem, ResolvedStep, StepData
from qpmpc.solution import Status
from qpmpc.sqp import Linearizable, mpc_objective

__all__ = [
    "GDM_PAPER",
    "GDMOptions",
    "GDMSolver",
    "SLSQPOptions",
    "SLSQPSolver",
    "SLSQP_CONVERGED",
    "objective_gradient",
    "solve_gdm",
    "solve_slsqp",
]


@dataclass(frozen=True)
class GDMOptions:
    """Projected Adam: ``iterations`` updates of step ``lr`` (input units), clamped to the box."""

    iterations: int = 100
    lr: float = 0.01
    betas: tuple[float, float] = (0.9, 0.999)
    eps: float = 1e-8

    def __post_init__(self) -> None:
        if isinstance(self.iterations, bool) or not isinstance(self.iterations, int) or self.iterations < 1:
            raise ProblemError(f"iterations: expected a positive integer, got {self.iterations!r}")
        if not self.lr > 0:
            raise ProblemError(f"lr: expected a positive step size, got {self.lr!r}")


@dataclass(frozen=True)
class SLSQPOptions:
    r"""``scipy.optimize.minimize(method="SLSQP")`` settings.

    Parameters
    ----------
    maxiter : int
        Iteration cap.
    ftol : float
        SciPy's stopping tolerance on the change of the minimised function (absolute).
    relative : bool
        Minimise :math:`J / \max(|J(U_0)|, 10^{-12})` instead of :math:`J` (same minimiser), so that
        ``ftol`` is relative to the objective at the start: MPC objectives in currency per step can
        be about ``1e-3``, where an absolute ``ftol = 1e-6`` stops SLSQP after one to three
        iterations far from its optimum.
    """

    maxiter: int = 100
    ftol: float = 1e-6
    relative: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.maxiter, bool) or not isinstance(self.maxiter, int) or self.maxiter < 1:
            raise ProblemError(f"maxiter: expected a positive integer, got {self.maxiter!r}")
        if not (isinstance(self.ftol, (int, float)) and self.ftol > 0):
            raise ProblemError(f"ftol: expected a positive number, got {self.ftol!r}")


#: GDM with the paper's stopping rule: 100 projected Adam iterations (also the default).
GDM_PAPER = GDMOptions(iterations=100)
#: SLSQP run to convergence: ``ftol`` relative to the objective at the start, a higher cap.
SLSQP_CONVERGED = SLSQPOptions(maxiter=300, ftol=1e-9, relative=True)


def _dJ(
    problem: MPCProblem, st: ResolvedStep, u: NDArray[np.float64], y: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Partial derivatives of :func:`mpc_objective` in ``u`` and ``y`` (ReLU subgradient 0 at the kink)."""
    pb = problem
    prev = np.vstack([st.u_past[-1:], u[:-1]])
    du = u - prev
    gu = st.c_u + 2.0 * du @ pb.R
    gu[:-1] -= 2.0 * du[1:] @ pb.R
    gy = st.c_y.copy()
    if pb.Q is not None:
        gy += 2.0 * np.einsum("tij,tj->ti", pb.Q, y - st.y_ref)  # type: ignore[operator]
    if pb.ns:
        soft = list(pb.soft_outputs)
        ys = y[:, soft]
        with np.errstate(invalid="ignore"):
            below, above = st.y_lo - ys, ys - st.y_hi
        s = np.maximum(np.maximum(below, above), 0.0)
        w = st.gamma + pb.rho * s
        sign = np.where(s > 0, np.where(below >= above, -1.0, 1.0), 0.0)
        for k, j in enumerate(soft):
            gy[:, j] += w[:, k] * sign[:, k]
    if pb.y_min is not None and pb.y_max is not None:  # set together
        wh = 1e3 * max(1.0, float(np.max(pb.gamma, initial=0.0)))
        gy += wh * (np.where(y > pb.y_max, 1.0, 0.0) - np.where(y < pb.y_min, 1.0, 0.0))
    return gu, gy


def objective_gradient(problem: MPCProblem, model: Linearizable, st: ResolvedStep,
                       u: NDArray[np.float64]) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """Objective, its gradient in ``U`` ``(N, nu)`` and the rollout ``Y``."""
    args = (st.y_past, st.u_past, st.d_past)
    y = model.rollout(*args, u, st.d)
    J = mpc_objective(problem, st, u, y)
    gu, gy = _dJ(problem, st, u, y)
    vjp = getattr(model, "rollout_vjp", None)
    if vjp is not None:
        gv = np.asarray(vjp(*args, u, st.d, gy), dtype=np.float64)
        if gv.size != u.size:
            raise ProblemError(f"model.rollout_vjp: expected an array of shape {u.shape} (N, nu), got shape {gv.shape}")
        gu = gu + gv.reshape(u.shape)
    else:
        lin = model.linearize(*args, u, st.d)
        if isinstance(lin, Prediction):
            G = lin.G
        elif isinstance(lin, ARXModel):
            G = prediction_matrix(lin, problem.horizon)
        else:
            raise ProblemError(f"model.linearize: expected an ARXModel or a Prediction, got {type(lin).__name__}")
        gu = gu + (G.T @ gy.ravel()).reshape(u.shape)
    return J, gu, y


def _start(problem: MPCProblem, st: ResolvedStep, u_init: NDArray[np.float64] | None) -> NDArray[np.float64]:
    if u_init is None:
        u = np.repeat(st.u_past[-1:], problem.horizon, axis=0)
    else:
        u = np.asarray(u_init, dtype=np.float64)
        if u.shape != (problem.horizon, problem.nu):
            raise ProblemError(f"u_init: expected shape ({problem.horizon}, {problem.nu}), got {u.shape}")
    return np.clip(u, st.u_min, st.u_max)


def solve_gdm(problem: MPCProblem, model: Linearizable, data: StepData, u_init: NDArray[np.float64] | None = None,
              options: GDMOptions | None = None) -> PlanResult:
    """GDM baseline: projected Adam on ``U`` for a fixed number of iterations.

    Examples
    --------
    >>> import numpy as np
    >>> from qpmpc import ARXModel, MPCProblem, StepData
    >>> from qpmpc.sqp import ARXLinearizable
    >>> m = ARXModel(A=[[[0.9]]], B=[[[0.5]]], C=[[[0.1]]])
    >>> pb = MPCProblem(m, horizon=5, soft_outputs=(0,), c_u=1.0, u_min=0, u_max=5, y_lo=21, y_hi=24)
    >>> r = solve_gdm(pb, ARXLinearizable(m), StepData([[20.0]], [[0.0]], np.zeros((5, 1))))
    >>> r.iterations, r.objectives[-1] < r.objectives[0]
    (100, True)
    """
    opt = GDMOptions() if options is None else options
    t0 = time.perf_counter()
    st = ResolvedStep.from_data(problem, data)
    u = _start(problem, st, u_init)
    m1 = np.zeros_like(u)
    m2 = np.zeros_like(u)
    b1, b2 = opt.betas
    history = []
    best_J, best_u = np.inf, u
    best_y: NDArray[np.float64] | None = None
    t_grad = 0.0
    for k in range(1, opt.iterations + 1):
        tg = time.perf_counter()
        J, g, y = objective_gradient(problem, model, st, u)
        t_grad += time.perf_counter() - tg
        history.append(J)
        if J < best_J:
            best_J, best_u, best_y = J, u, y
        m1 = b1 * m1 + (1 - b1) * g
        m2 = b2 * m2 + (1 - b2) * g * g
        step = opt.lr * (m1 / (1 - b1**k)) / (np.sqrt(m2 / (1 - b2**k)) + opt.eps)
        u = np.clip(u - step, st.u_min, st.u_max)
    y = model.rollout(st.y_past, st.u_past, st.d_past, u, st.d)
    J = mpc_objective(problem, st, u, y)
    history.append(J)
    if best_y is not None and best_J < J:  # report the best iterate seen (best_y is set once best_J < inf)
        J, u, y = best_J, best_u, best_y
    status = Status.SOLVED if np.isfinite(J) else Status.ERROR
    timings = Timings(linearize_s=t_grad, qp_s=0.0, total_s=time.perf_counter() - t0)
    return PlanResult(status=status, u=u, y=y, objective=float(J), iterations=opt.iterations, timings=timings,
                      message=f"{opt.iterations} projected Adam iterations", objectives=tuple(history))


def solve_slsqp(problem: MPCProblem, model: Linearizable, data: StepData, u_init: NDArray[np.float64] | None = None,
                options: SLSQPOptions | None = None) -> PlanResult:
    """SLSQP baseline: ``scipy.optimize.minimize(method="SLSQP")`` with the exact gradient and box bounds.

    Examples
    --------
    >>> import numpy as np
    >>> from qpmpc import ARXModel, MPCProblem, StepData
    >>> from qpmpc.sqp import ARXLinearizable
    >>> m = ARXModel(A=[[[0.9]]], B=[[[0.5]]], C=[[[0.1]]])
    >>> pb = MPCProblem(m, horizon=5, soft_outputs=(0,), c_u=1.0, u_min=0, u_max=5, y_lo=21, y_hi=24)
    >>> solve_slsqp(pb, ARXLinearizable(m), StepData([[20.0]], [[0.0]], np.zeros((5, 1)))).status.value
    'solved'
    """
    from scipy.optimize import minimize

    opt = SLSQPOptions() if options is None else options
    t0 = time.perf_counter()
    st = ResolvedStep.from_data(problem, data)
    u0 = _start(problem, st, u_init)
    shape = u0.shape
    history: list[float] = []
    t_grad = [0.0]
    scale = [1.0]

    def fun(x: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        tg = time.perf_counter()
        J, g, _ = objective_gradient(problem, model, st, x.reshape(shape))
        t_grad[0] += time.perf_counter() - tg
        history.append(J)
        return J / scale[0], g.ravel() / scale[0]

    if opt.relative:
        J0 = mpc_objective(problem, st, u0, model.rollout(st.y_past, st.u_past, st.d_past, u0, st.d))
        scale[0] = max(abs(J0), 1e-12) if np.isfinite(J0) else 1.0

    lo, hi = st.u_min.ravel(), st.u_max.ravel()
    bounds = [
        (None if not np.isfinite(a) else a, None if not np.isfinite(b) else b) for a, b in zip(lo, hi, strict=True)
    ]
    res = minimize(
        fun, u0.ravel(), jac=True, method="SLSQP", bounds=bounds, options={"maxiter": opt.maxiter, "ftol": opt.ftol}
    )
    u = np.clip(res.x.reshape(shape), st.u_min, st.u_max)
    y = model.rollout(st.y_past, st.u_past, st.d_past, u, st.d)
    J = mpc_objective(problem, st, u, y)
    status = Status.SOLVED if res.success else Status.MAX_ITERATIONS if res.status == 9 else Status.INACCURATE
    timings = Timings(linearize_s=t_grad[0], qp_s=0.0, total_s=time.perf_counter() - t0)
    return PlanResult(status=status, u=u, y=y, objective=float(J), iterations=int(res.nit), timings=timings,
                      message=str(res.message), objectives=tuple(history))


_Options = TypeVar("_Options", GDMOptions, SLSQPOptions)


class _Baseline(Generic[_Options]):
    """A baseline as a planner with ``solve(data, u_init=None)`` (the interface of SQPSolver).

    The warm start is the previous plan shifted by one step.
    """

    _solve: Callable[[MPCProblem, Linearizable, StepData, NDArray[np.float64] | None, _Options | None], PlanResult]

    def __init__(self, problem: MPCProblem, model: Linearizable, options: _Options | None = None) -> None:
        if not isinstance(model, Linearizable):
            raise ProblemError(
                f"model: expected an object with rollout() and linearize() (Linearizable), got {type(model).__name__}"
            )
        self.problem = problem
        self.model = model
        self.options: _Options | None = options
        self._last: NDArray[np.float64] | None = None

    def solve(self, data: StepData, u_init: NDArray[np.float64] | None = None) -> PlanResult:
        if u_init is None and self._last is not None:
            u_init = np.vstack([self._last[1:], self._last[-1:]])
        res = self._solve(self.problem, self.model, data, u_init, self.options)
        self._last = res.u
        return res


class GDMSolver(_Baseline[GDMOptions]):
    """:func:`solve_gdm` as a planner (options: :class:`GDMOptions`)."""

    _solve = staticmethod(solve_gdm)


class SLSQPSolver(_Baseline[SLSQPOptions]):
    """:func:`solve_slsqp` as a planner (options: :class:`SLSQPOptions`)."""

    _solve = staticmethod(solve_slsqp)
