"""Planner factory: one name per solver of the benchmark (docs/design.md §4–§6).

``qp-<backend>``
    :class:`~qpmpc.solver.MPCSolver` on the problem's own (linear ARX) model.
``sqp-<backend>``
    :class:`~qpmpc.sqp.SQPSolver` on a nonlinear :class:`~qpmpc.sqp.Linearizable` model
    (its ``form`` attribute, if any, picks the QP form: ``condensed`` for prediction-matrix
    linearisations such as an LSTM's).
``rti-<backend>``, ``rti2-<backend>``
    The same :class:`~qpmpc.sqp.SQPSolver` in its real-time-iteration mode
    (:func:`~qpmpc.sqp.rti_options`): one linearisation at the shifted previous plan and one QP
    per step (``rti2``: a second linearisation and QP at the first QP's plan).
``gdm``, ``slsqp``
    The paper's baselines (:mod:`qpmpc.baselines`) on the same model.

``<backend>`` is any name :func:`qpmpc.backends.make_backend` takes (``osqp``, ``clarabel``,
``piqp``, ``daqp``, ``qpsolvers:<name>``).

Example
-------
>>> import numpy as np
>>> from qpmpc import ARXModel, MPCProblem
>>> from qpmpc.loop.planners import make_planner
>>> m = ARXModel(A=[[[0.9]]], B=[[[0.5]]], C=[[[0.1]]])
>>> pb = MPCProblem(m, horizon=5, soft_outputs=(0,), c_u=1.0, u_min=0, u_max=5, y_lo=21, y_hi=24)
>>> type(make_planner("qp-osqp", pb)).__name__, type(make_planner("gdm", pb)).__name__
('MPCSolver', 'GDMSolver')
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from qpmpc.errors import ProblemError
from qpmpc.options import SolverOptions
from qpmpc.problem import MPCProblem
from qpmpc.sqp import ARXLinearizable, Linearizable, SQPOptions, rti_options

__all__ = ["PAPER_SOLVERS", "QP_SOLVERS", "RTI_SOLVERS", "SQP_SOLVERS", "make_planner"]

QP_SOLVERS = ("qp-osqp", "qp-clarabel")
SQP_SOLVERS = ("sqp-osqp", "sqp-clarabel")
RTI_SOLVERS = ("rti-osqp", "rti-clarabel", "rti2-osqp", "rti2-clarabel")
PAPER_SOLVERS = ("gdm", "slsqp")

#: Tolerances of the closed-loop QPs: tight enough that QP, SQP and the baselines can be compared
#: to 1e-6 relative on objectives of about 1e-3 (currency per step). OSQP (first order) converges
#: slowly on these LP-like QPs (linear energy costs, small quadratic terms): moderate tolerances,
#: then solution polishing.
LOOP_OPTIONS = SolverOptions(eps_abs=1e-10, eps_rel=1e-9, max_iter=200)
OSQP_LOOP_OPTIONS = SolverOptions(eps_abs=1e-5, eps_rel=1e-5, max_iter=100000, backend_options={"polishing": True})
#: Clarabel in the closed loop: :data:`LOOP_OPTIONS` without iterative refinement of the KKT solves, which
#: took a large share of Clarabel's time on the multizone QPs at the same iteration count and objective
#: (benchmarks/RESULTS_planners.md); Clarabel's stopping test is on the
#: unregularised residuals, so a ``Solved`` status still meets the tolerances.
CLARABEL_LOOP_OPTIONS = replace(LOOP_OPTIONS, backend_options={"iterative_refinement_enable": False})
#: SQP in the closed loop: a few iterations from the shifted plan (the warm start is good). An
#: adaptive trust region (``trust_radius=0.05, trust_relative=True, trust_adapt=True``) helps the
#: multizone SQP per step but made 14-day bestest_air runs far worse (benchmarks/RESULTS_closed_loop.md).
LOOP_SQP = SQPOptions(max_iter=6, tol_decrease=1e-6)


def loop_sqp(trust_radius: float = 0.0, max_iter: int = LOOP_SQP.max_iter) -> SQPOptions:
    """Return :data:`LOOP_SQP` with an iteration cap and, optionally, an adaptive trust region.

    When ``trust_radius > 0`` the trust region is that fraction of each input range (the one place
    the loop's SQP settings are made).

    >>> loop_sqp(0.05, max_iter=3).trust_relative, loop_sqp().trust_radius is None
    (True, True)
    """
    base = replace(LOOP_SQP, max_iter=max_iter)
    if not trust_radius:
        return base
    return replace(base, trust_radius=trust_radius, trust_relative=True, trust_adapt=True)


def make_planner(name: str, problem: MPCProblem, model: Linearizable | None = None, *,
                 options: SolverOptions | None = None, sqp: SQPOptions | None = None,
                 baseline_options: Any = None) -> Any:
    """Return a planner (``problem`` + ``solve(data)``) by benchmark name.

    Parameters
    ----------
    name : str
        ``qp-<backend>``, ``sqp-<backend>``, ``rti-<backend>``, ``rti2-<backend>``, ``gdm`` or ``slsqp``.
    problem : MPCProblem
        For ``qp-*`` its model is the prediction model; for the others it fixes sizes, lags,
        weights and bounds (``dense_coefficients=True`` for SQP with an LTV linearisation).
    model : Linearizable, optional
        Nonlinear model for ``sqp-*``, ``rti-*``, ``gdm`` and ``slsqp`` (default: the problem's ARX model).
    options : SolverOptions, optional
        QP tolerances (default :data:`OSQP_LOOP_OPTIONS` for OSQP, :data:`CLARABEL_LOOP_OPTIONS` for Clarabel,
        else :data:`LOOP_OPTIONS`).
    sqp : SQPOptions, optional
        Default :data:`LOOP_SQP` for ``sqp-*``. ``rti-*`` and ``rti2-*`` run :func:`~qpmpc.sqp.rti_options`
        (one or two QPs) and take only the trust region (``trust_radius``, ``trust_relative``,
        ``trust_adapt``) from ``sqp``.
    baseline_options : GDMOptions or SLSQPOptions, optional
    """
    if not isinstance(name, str):
        raise ProblemError(f"name: expected a planner name such as 'qp-osqp', got {type(name).__name__}")
    backend = name.split("-", 1)[1] if "-" in name else ""
    defaults = {"osqp": OSQP_LOOP_OPTIONS, "clarabel": CLARABEL_LOOP_OPTIONS}
    opts = defaults.get(backend, LOOP_OPTIONS) if options is None else options
    lin = ARXLinearizable(problem.model) if model is None else model
    if name.startswith("qp-"):
        if model is not None:
            raise ProblemError("model: a qp-* planner solves the problem's own linear model; "
                               "pass model only for sqp-*, gdm, slsqp")
        from qpmpc.solver import MPCSolver

        return MPCSolver(problem, name[3:], options=opts)
    if name.startswith(("sqp-", "rti-", "rti2-")):
        from qpmpc.sqp import SQPSolver

        form = getattr(lin, "form", "sparse")
        pb = problem if problem.dense_coefficients else replace(problem, dense_coefficients=True)
        if name.startswith("sqp-"):
            opt = LOOP_SQP if sqp is None else sqp
        else:  # an RTI is its one or two QPs: of ``sqp`` only the trust region applies
            opt = rti_options(2 if name.startswith("rti2-") else 1)
            if sqp is not None:
                opt = replace(opt, trust_radius=sqp.trust_radius, trust_relative=sqp.trust_relative,
                              trust_adapt=sqp.trust_adapt)
        return SQPSolver(pb, lin, backend, options=opts, form=form, sqp=opt)
    if name in PAPER_SOLVERS:
        from qpmpc.baselines import GDMSolver, SLSQPSolver

        cls = GDMSolver if name == "gdm" else SLSQPSolver
        return cls(problem, lin, baseline_options)
    raise ProblemError(f"name: expected 'qp-<backend>', 'sqp-<backend>', 'rti-<backend>', 'rti2-<backend>', 'gdm' or "
                       f"'slsqp', got {name!r}")
