r"""Sequential quadratic programming for nonlinear surrogates (docs/design.md §4).

At the iterate :math:`\bar U` with rollout :math:`\bar Y = F(\bar U)` the surrogate is
linearised along the trajectory into an LTV-ARX model (exact at :math:`(\bar U, \bar Y)`),
which keeps the QP's sparsity: only the values of ``A`` change. A model whose state is not ARX
lags (an LSTM) is linearised instead into a :class:`~qpmpc.prediction.Prediction`
:math:`Y \approx \bar Y + G (U - \bar U)` for the condensed QP form. The QP (persistent backend,
warm-started) gives a candidate plan; a backtracking line search on the true objective
(nonlinear rollout, exact L1 comfort penalty ``γ·max(y_lo-y, y-y_hi, 0) + ½ρ·(·)²``) globalises
it, optionally inside a trust region ``|U - Ū| ≤ Δ``. One iteration per control step is the
real-time-iteration mode (:func:`rti_options`: one linearisation and one QP per control step).

The surrogate enters through the numpy-only :class:`Linearizable` protocol, so qpmpc never
imports torch.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from qpmpc.arx import ARXModel
from qpmpc.errors import ProblemError
from qpmpc.options import SolverOptions
from qpmpc.plan import PlanResult, Timings
from qpmpc.prediction import Prediction
from qpmpc.problem import MPCProblem, ResolvedStep, StepData
from qpmpc.solution import Status
from qpmpc.solver import MPCSolver

__all__ = ["ARXLinearizable", "Linearizable", "SQPOptions", "SQPSolver", "mpc_objective", "rti_options"]


@runtime_checkable
class Linearizable(Protocol):
    r"""A prediction model that qpmpc can roll out and linearise (numpy in, numpy out).

    ``y_past (p, ny)``, ``u_past (max(q-1,1), nu)``, ``d_past (r-1, nd)`` are chronological
    histories as in :class:`~qpmpc.problem.StepData`; ``u (N, nu)``, ``d (N, nd)``.

    Optional members a planner uses when present:

    * ``rollout_vjp(y_past, u_past, d_past, u, d, gy) -> (N, nu)``, the vector-Jacobian product
      :math:`(\partial\,\mathrm{vec}\,Y / \partial\,\mathrm{vec}\,U)^\top g_y` of the rollout
      (the GDM/SLSQP gradient, :func:`qpmpc.baselines.objective_gradient`);
    * ``form``, ``"sparse"`` or ``"condensed"``: the QP form its linearisation needs (a model whose
      ``linearize`` returns a :class:`~qpmpc.prediction.Prediction` says ``"condensed"``);
      :class:`SQPSolver` uses it when no ``form`` is given.
    """

    def rollout(self, y_past: NDArray[np.float64], u_past: NDArray[np.float64], d_past: NDArray[np.float64],
                u: NDArray[np.float64], d: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return the outputs ``y[1..N]`` ``(N, ny)``."""
        ...

    def linearize(self, y_past: NDArray[np.float64], u_past: NDArray[np.float64], d_past: NDArray[np.float64],
                  u: NDArray[np.float64], d: NDArray[np.float64]) -> ARXModel | Prediction:
        """Linearise exactly (value and first derivatives) along the rollout of ``u``.

        Return an LTV-ARX model with horizon ``N`` (sparse or condensed QP form), or a
        :class:`~qpmpc.prediction.Prediction` ``Y ≈ Ȳ + G (U - Ū)`` (condensed form only).
        """
        ...


@dataclass(frozen=True)
class ARXLinearizable:
    """A linear ARX model seen as a :class:`Linearizable` (its linearisation is itself)."""

    model: ARXModel

    def rollout(self, y_past: NDArray[np.float64], u_past: NDArray[np.float64], d_past: NDArray[np.float64],
                u: NDArray[np.float64], d: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.model.simulate(y_past, u_past, d_past, u, d)

    def linearize(self, y_past: NDArray[np.float64], u_past: NDArray[np.float64], d_past: NDArray[np.float64],
                  u: NDArray[np.float64], d: NDArray[np.float64]) -> ARXModel:
        return self.model.as_ltv(np.asarray(u).shape[0])


@dataclass(frozen=True)
class SQPOptions:
    """SQP settings.

    Parameters
    ----------
    max_iter : int
        Iteration cap (1 = real-time iteration).
    tol_step : float
        Stop when ``max |ΔU| ≤ tol_step`` (input units; keep it above the QP tolerance).
    tol_decrease : float
        Stop when the objective decreases by less than ``tol_decrease · |J|`` (relative: MPC objectives
        in currency per step can be far below 1).
    line_search : bool
        Backtracking on the true objective (halving ``α`` down to ``min_alpha``).
    min_alpha : float
    trust_radius : float or None
        Bound ``|U - Ū| ≤ Δ`` added to the QP's input box, ``Δ = trust_radius`` (``None``: no trust
        region).
    trust_relative : bool
        ``Δ`` per input is ``trust_radius`` times the input's range ``u_max - u_min`` (inputs of
        different units, e.g. a temperature in K and a fan speed in [0, 1]); an input without a
        finite range keeps ``trust_radius`` in its own units.
    trust_adapt : bool
        Adapt ``Δ`` within one solve: double it (up to 8× the start) after a full step that
        reached the boundary, halve it (down to 1/64) when the line search had to cut the step,
        and retry a rejected step with a halved ``Δ`` instead of stopping.
    first_max_iter : int or None
        Iteration cap of a cold solve (no ``u_init`` and no previous plan), e.g. a converged start
        for the real-time iteration (:func:`rti_options`); ``None``: ``max_iter``.
    """

    max_iter: int = 10
    tol_step: float = 1e-4
    tol_decrease: float = 1e-7
    line_search: bool = True
    min_alpha: float = 1.0 / 64
    trust_radius: float | None = None
    trust_relative: bool = False
    trust_adapt: bool = False
    first_max_iter: int | None = None

    def __post_init__(self) -> None:
        for name in ("max_iter", "first_max_iter"):
            v = getattr(self, name)
            if name == "first_max_iter" and v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ProblemError(f"{name}: expected a positive integer, got {v!r}")
        for name in ("tol_step", "tol_decrease", "min_alpha"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or v < 0:
                raise ProblemError(f"{name}: expected a non-negative number, got {v!r}")
        tr = self.trust_radius
        if tr is not None and not (isinstance(tr, (int, float)) and tr > 0):
            raise ProblemError(f"trust_radius: expected a positive number or None, got {self.trust_radius!r}")


def rti_options(qps: int = 1, *, safeguard: bool = True, first_max_iter: int | None = 10) -> SQPOptions:
    r"""Build the real-time-iteration (RTI) mode of :class:`SQPSolver`: one linearisation, one QP a step.

    At control step ``k`` the previous plan :math:`U_{k-1}` is shifted by one stage (its last input
    repeated), :math:`\bar U = (u_{k-1}[1], \dots, u_{k-1}[N-1], u_{k-1}[N-1])`, clipped to the box.
    The surrogate is linearised once along its rollout :math:`\bar Y = F(\bar U)` (an LTV-ARX model,
    exact in value and first derivatives at :math:`(\bar U, \bar Y)`, or the prediction
    :math:`Y \approx \bar Y + G (U - \bar U)` of an LSTM), and the QP of DESIGN §3 on that model is
    solved once; its plan :math:`U^+` is the step's plan,

    .. math::  U_k = U^+ = \arg\min_U\; J_{QP}(U;\, \bar U),

    one Newton-type step of the SQP from the shifted plan (Diehl et al., 2005). As the plan moves
    on by one stage per step, the iterations of SQP are spread over the control steps: the
    linearisation point of step ``k+1`` is the (shifted) result of step ``k``'s QP. The QP keeps
    its structure between steps (persistent backend, same sparsity pattern, values-only update,
    warm start from the previous QP solution shifted by one stage), so a step costs one rollout,
    one reverse pass of the surrogate (its linearisation), one QP update and solve, and one rollout
    of :math:`U^+` for the true objective.

    Parameters
    ----------
    qps : int
        QPs per step (``2``: a second linearisation at :math:`U^+` and a second QP).
    safeguard : bool
        Accept the step :math:`\bar U + \alpha (U^+ - \bar U)` with the first :math:`\alpha \in
        \{1, \tfrac12, \tfrac14\}` whose true objective :math:`J(U, F(U))` is below that of
        :math:`\bar U` (one rollout per try, usually one); when none is, the step's plan is
        :math:`\bar U`. ``False``: always the full step (the textbook RTI, no extra rollout beyond
        the one that gives the plan's outputs and objective).

    Returns
    -------
    SQPOptions

    Examples
    --------
    >>> rti_options().max_iter, rti_options(2).max_iter, rti_options(safeguard=False).line_search
    (1, 2, False)
    """
    if isinstance(qps, bool) or qps not in (1, 2):
        raise ProblemError(f"qps: expected 1 or 2 QPs per real-time iteration, got {qps!r}")
    return SQPOptions(max_iter=qps, tol_step=0.0, tol_decrease=0.0, line_search=bool(safeguard), min_alpha=0.25,
                      first_max_iter=first_max_iter)


def _qp_problem(problem: MPCProblem, opt: SQPOptions) -> MPCProblem:
    """Return the problem the QP backend is built on: with a trust region, every input box finite.

    The trust region makes each iteration's box ``max(u_min, Ū-Δ) ≤ u ≤ min(u_max, Ū+Δ)`` finite, so
    the QP needs those rows even where the problem has no bound; the placeholder values here are
    never used (every iteration passes its own box).
    """
    if opt.trust_radius is None:
        return problem
    lo, hi = problem.u_min, problem.u_max
    flo, fhi = np.isfinite(lo), np.isfinite(hi)
    if flo.all() and fhi.all():
        return problem
    lo_ = np.where(flo, lo, np.where(fhi, hi, 0.0) - 1.0)
    hi_ = np.where(fhi, hi, np.where(flo, lo, 0.0) + 1.0)
    return replace(problem, u_min=lo_, u_max=hi_)


def mpc_objective(problem: MPCProblem, st: ResolvedStep, u: NDArray[np.float64], y: NDArray[np.float64]) -> float:
    """Evaluate the MPC objective of docs/design.md §3 at ``(u, y)``.

    The slacks are the optimal ones, ``s = max(y_lo-y, y-y_hi, 0)``.

    Hard output bounds, if any, enter as an L1 penalty with weight ``1e3·max(1, max γ)`` (they
    are hard in each QP, but a line-search point of a nonlinear model may violate them).
    """
    pb = problem
    prev = np.vstack([st.u_past[-1:], u[:-1]])
    du = u - prev
    J = float(np.sum(st.c_u * u) + np.sum(st.c_y * y) + np.einsum("ti,ij,tj->", du, pb.R, du))
    if pb.Q is not None:
        dev = y - st.y_ref  # type: ignore[operator]
        J += float(np.einsum("ti,tij,tj->", dev, pb.Q, dev))
    if pb.ns:
        ys = y[:, list(pb.soft_outputs)]
        with np.errstate(invalid="ignore"):
            s = np.maximum(np.maximum(st.y_lo - ys, ys - st.y_hi), 0.0)
        s = np.where(np.isfinite(s), s, 0.0)  # NaN or +inf (an unbounded side): no penalty
        J += float(np.sum(st.gamma * s) + 0.5 * np.sum(pb.rho * s**2))
    if pb.y_min is not None and pb.y_max is not None:  # validation sets both or neither
        w = 1e3 * max(1.0, float(np.max(pb.gamma, initial=0.0)))
        J += w * float(np.sum(np.maximum(pb.y_min - y, 0.0) + np.maximum(y - pb.y_max, 0.0)))
    return J


class SQPSolver:
    """SQP-MPC with a persistent QP backend.

    Parameters
    ----------
    problem : MPCProblem
        Sizes, lags, weights and bounds; its model fixes the lag structure. Built with
        ``dense_coefficients=True`` (or an LTV model) so that every linearisation fits the
        QP's sparsity pattern.
    model : Linearizable
        The nonlinear surrogate; its ``linearize`` returns an LTV-ARX model or, in the condensed
        form only, a :class:`~qpmpc.prediction.Prediction`.
    backend, options
        As for :class:`~qpmpc.solver.MPCSolver`.
    form : {"sparse", "condensed"}, optional
        QP form; default: the model's ``form`` attribute when it has one, else ``"sparse"``.
    sqp : SQPOptions

    Notes
    -----
    Within one :meth:`solve` the QP of iteration ``k+1`` is warm-started from the solution of
    iteration ``k``; the first iteration of a solve from the previous solve's last QP solution
    shifted by one stage (receding horizon). With a trust region every input gets a finite box in
    the QP (``max(u_min, Ū-Δ) ≤ u ≤ min(u_max, Ū+Δ)``), so inputs without bounds in the problem
    are boxed too.

    Examples
    --------
    >>> import numpy as np
    >>> from qpmpc import ARXModel, MPCProblem, StepData
    >>> m = ARXModel(A=[[[0.9]]], B=[[[0.5]]], C=[[[0.1]]])
    >>> pb = MPCProblem(m, horizon=5, soft_outputs=(0,), c_u=1.0, R=[[0.01]], u_min=0, u_max=5,
    ...                 y_lo=21, y_hi=24, dense_coefficients=True)
    >>> res = SQPSolver(pb, ARXLinearizable(m)).solve(StepData([[20.0]], [[0.0]], np.zeros((5, 1))))
    >>> res.status.value, res.message.startswith("converged"), res.objectives[0] > res.objective
    ('solved', True, True)
    """

    def __init__(self, problem: MPCProblem, model: Linearizable, backend: str = "osqp", *,
                 options: SolverOptions | None = None, form: str | None = None, sqp: SQPOptions | None = None) -> None:
        if not isinstance(problem, MPCProblem):
            raise ProblemError(f"problem: expected an MPCProblem, got {type(problem).__name__}")
        if not isinstance(model, Linearizable):
            raise ProblemError("model: expected an object with rollout() and linearize() (Linearizable), "
                               f"got {type(model).__name__}")
        if not problem.dense_coefficients:
            raise ProblemError("problem: expected dense_coefficients=True so that every linearisation "
                               "fits the QP pattern")
        if sqp is not None and not isinstance(sqp, SQPOptions):
            raise ProblemError(f"sqp: expected an SQPOptions, got {type(sqp).__name__}")
        model_form = getattr(model, "form", None)
        if form is None:
            form = model_form if model_form in ("sparse", "condensed") else "sparse"
        if form not in ("sparse", "condensed"):
            raise ProblemError(f"form: expected 'sparse' or 'condensed', got {form!r}")
        if model_form == "condensed" and form != "condensed":
            raise ProblemError(f"form: expected 'condensed' for a model whose linearisation is a Prediction "
                               f"(model.form = 'condensed'), got {form!r}")
        self.problem = problem
        self.model = model
        self.form = form
        self.sqp = SQPOptions() if sqp is None else sqp
        self._qp_args = (backend, options)
        self.qp = MPCSolver(_qp_problem(problem, self.sqp), backend, options=options, form=form)  # type: ignore[arg-type]
        self._last: NDArray[np.float64] | None = None

    def _initial(self, st: ResolvedStep, u_init: NDArray[np.float64] | None) -> NDArray[np.float64]:
        pb = self.problem
        if u_init is not None:
            u = np.asarray(u_init, dtype=np.float64)
            if u.shape != (pb.horizon, pb.nu):
                raise ProblemError(f"u_init: expected shape ({pb.horizon}, {pb.nu}), got {u.shape}")
        elif self._last is not None:
            u = np.vstack([self._last[1:], self._last[-1:]])  # shifted previous plan
        else:
            u = np.repeat(st.u_past[-1:], pb.horizon, axis=0)
        lo = np.where(np.isfinite(st.u_min), st.u_min, -np.inf)
        hi = np.where(np.isfinite(st.u_max), st.u_max, np.inf)
        return np.clip(u, lo, hi)

    def solve(self, data: StepData, u_init: NDArray[np.float64] | None = None) -> PlanResult:
        """Run SQP from ``u_init`` (default: the previous plan shifted by one step).

        Returns a :class:`~qpmpc.plan.PlanResult`: the plan, its rollout and true objective, the
        objective after every accepted iterate, and the time in linearisations, QPs and in all.
        """
        t_start = time.perf_counter()
        pb, opt = self.problem, self.sqp
        st = ResolvedStep.from_data(pb, data)
        if opt.trust_radius is not None and self.qp.problem is pb and _qp_problem(pb, opt) is not pb:
            # a trust region set after construction: the QP needs a row for every input box
            backend, options = self._qp_args
            self.qp = MPCSolver(_qp_problem(pb, opt), backend, options=options, form=self.form)  # type: ignore[arg-type]
        cold = u_init is None and self._last is None
        u = self._initial(st, u_init)
        max_iter = opt.first_max_iter if cold and opt.first_max_iter is not None else opt.max_iter
        args = (st.y_past, st.u_past, st.d_past)
        y = self.model.rollout(*args, u, st.d)
        J = mpc_objective(pb, st, u, y)
        history = [J]
        t_lin = t_qp = 0.0
        status, message, it = Status.SOLVED, "iteration cap reached", 0
        radius = None
        if opt.trust_radius is not None:
            span = st.u_max - st.u_min
            radius0 = np.where(np.isfinite(span), opt.trust_radius * span, opt.trust_radius) if opt.trust_relative \
                else np.full_like(u, opt.trust_radius)
            radius = radius0.copy()
        for it in range(1, max_iter + 1):
            t0 = time.perf_counter()
            lin = self.model.linearize(*args, u, st.d)
            t_lin += time.perf_counter() - t0
            if not isinstance(lin, (ARXModel, Prediction)):
                raise ProblemError(f"model.linearize: expected an ARXModel or a Prediction, got {type(lin).__name__}")
            step = replace(data, model=lin)
            if radius is not None:
                step = replace(step, u_min=np.maximum(st.u_min, u - radius), u_max=np.minimum(st.u_max, u + radius))
            # iteration 1: the last QP solution shifted by a stage; later: the previous iterate's
            self.qp.warm_start = "shift" if it == 1 else "previous"
            t0 = time.perf_counter()
            sol = self.qp.solve(step)
            t_qp += time.perf_counter() - t0
            if not sol.status.has_solution:
                # a failure after progress keeps the improved plan, flagged as inaccurate
                status = Status.INACCURATE if len(history) > 1 else sol.status
                message = f"QP {sol.status.value} at iteration {it}: {sol.message}"
                break
            # hard input boxes hold exactly for the plan (solvers meet them only to tolerance)
            du = np.clip(sol.u, st.u_min, st.u_max) - u
            if float(np.max(np.abs(du), initial=0.0)) <= opt.tol_step:
                message = "converged: step below tol_step"
                break
            alpha, accepted = 1.0, False
            while True:
                u_try = u + alpha * du
                y_try = self.model.rollout(*args, u_try, st.d)
                J_try = mpc_objective(pb, st, u_try, y_try)
                if J_try < J or not opt.line_search:
                    accepted = True
                    break
                alpha *= 0.5
                if alpha < opt.min_alpha:
                    break
            if opt.trust_adapt and radius is not None:
                if not accepted or alpha < 1.0:
                    if not accepted and np.all(radius <= radius0 / 64 * (1 + 1e-12)):
                        message = "converged: no decrease within the smallest trust region"
                        break
                    radius = np.maximum(radius / 2, radius0 / 64)
                    if not accepted:
                        continue
                elif np.any((radius > 0) & (np.abs(du) >= 0.99 * radius)):
                    radius = np.minimum(radius * 2, radius0 * 8)
            if not accepted:
                message = "converged: no decrease along the QP step"
                break
            decrease = J - J_try
            u, y, J = u_try, y_try, J_try
            history.append(J)
            if decrease <= opt.tol_decrease * max(abs(J), 1e-300):
                message = "converged: objective decrease below tol_decrease"
                break
        self._last = u
        timings = Timings(linearize_s=t_lin, qp_s=t_qp, total_s=time.perf_counter() - t_start)
        return PlanResult(status=status, u=u, y=y, objective=J, iterations=it, timings=timings, message=message,
                          objectives=tuple(history))
