"""The planner contract (qpmpc.plan) and the real-time-iteration mode of SQPSolver."""

from __future__ import annotations

import numpy as np
import pytest

from qpmpc import ARXModel, MPCProblem, MPCSolver, Plan, PlanResult, ProblemError, SolverOptions, StepData, Timings
from qpmpc.baselines import SLSQP_CONVERGED, GDMSolver, SLSQPOptions, SLSQPSolver, solve_slsqp
from qpmpc.loop.planners import make_planner
from qpmpc.problem import ResolvedStep
from qpmpc.sqp import ARXLinearizable, SQPOptions, SQPSolver, mpc_objective, rti_options
from tests.qpmpc.test_sqp import DATA, N, Toy, _problem

M = ARXModel(A=[[[0.85]]], B=[[[1.0, -0.5]]], C=[[[0.1]]])


def _planners() -> dict[str, object]:
    pb = _problem(M)
    opts = SolverOptions(eps_abs=1e-9, eps_rel=1e-9)
    return {"qp": MPCSolver(pb, "clarabel", options=opts),
            "sqp": SQPSolver(pb, Toy(), "clarabel", options=opts),
            "rti": SQPSolver(pb, Toy(), "clarabel", options=opts, sqp=rti_options()),
            "gdm": GDMSolver(pb, Toy()),
            "slsqp": SLSQPSolver(pb, Toy())}


@pytest.mark.parametrize("name", ["qp", "sqp", "rti", "gdm", "slsqp"])
def test_every_planner_returns_a_plan(name: str) -> None:
    planner = _planners()[name]
    plan = planner.solve(DATA, u_init=None)  # type: ignore[attr-defined]
    assert isinstance(plan, Plan)
    assert plan.status.has_solution and plan.u.shape == (N, 2) and plan.y.shape == (N, 1)
    assert np.isfinite(plan.objective) and plan.iterations >= 1 and isinstance(plan.message, str)
    t = plan.timings
    assert isinstance(t, Timings)
    assert 0.0 <= t.linearize_s <= t.total_s and 0.0 <= t.qp_s <= t.total_s + 1e-12
    if name in ("gdm", "slsqp"):
        assert t.qp_s == 0.0 and t.linearize_s > 0.0
    if name in ("sqp", "rti"):
        assert t.linearize_s > 0.0 and t.qp_s > 0.0


def test_rti_is_one_linearisation_and_one_qp() -> None:
    toy, pb = Toy(), _problem(M)
    calls = {"lin": 0}

    class Counting:
        def rollout(self, *a):  # type: ignore[no-untyped-def]
            return toy.rollout(*a)

        def linearize(self, *a):  # type: ignore[no-untyped-def]
            calls["lin"] += 1
            return toy.linearize(*a)

    rti = SQPSolver(pb, Counting(), "clarabel", sqp=rti_options())
    u0 = np.full((N, 2), 0.2)
    plan = rti.solve(DATA, u_init=u0)
    assert calls["lin"] == 1 and plan.iterations == 1
    # the plan is the QP's solution on the linearisation at u0 (or u0 itself when that is no better)
    lin = toy.linearize(np.asarray(DATA.y_past), np.asarray(DATA.u_past), np.zeros((0, 1)), u0,
                        np.asarray(DATA.d_forecast))
    qp = MPCSolver(pb, "clarabel").solve(StepData(DATA.y_past, DATA.u_past, DATA.d_forecast, model=lin))
    st = ResolvedStep.from_data(pb, DATA)
    J0 = mpc_objective(pb, st, u0, toy.rollout(st.y_past, st.u_past, st.d_past, u0, st.d))
    u_qp = np.clip(qp.u, st.u_min, st.u_max)
    J_qp = mpc_objective(pb, st, u_qp, toy.rollout(st.y_past, st.u_past, st.d_past, u_qp, st.d))
    alphas = [a for a in (1.0, 0.5, 0.25) if np.allclose(plan.u, u0 + a * (u_qp - u0), atol=1e-6)]
    if J_qp < J0:
        assert alphas[:1] == [1.0]
    else:
        assert alphas or np.array_equal(plan.u, u0)
    assert plan.objective <= J0
    two = SQPSolver(pb, Counting(), "clarabel", sqp=rti_options(2)).solve(DATA, u_init=u0)
    assert two.objective <= plan.objective + 1e-12 and two.iterations <= 2


def test_rti_warm_starts_from_the_shifted_plan() -> None:
    pb = _problem(M)
    rti = SQPSolver(pb, Toy(), "clarabel", sqp=rti_options())
    first = rti.solve(DATA)
    seen = []

    class Spy(Toy):
        def linearize(self, y_past, u_past, d_past, u, d):  # type: ignore[no-untyped-def]
            seen.append(np.array(u))
            return super().linearize(y_past, u_past, d_past, u, d)

    rti.model = Spy()
    rti.solve(DATA)
    np.testing.assert_array_equal(seen[0], np.vstack([first.u[1:], first.u[-1:]]))


def test_rti_on_a_linear_model_is_the_qp_solution() -> None:
    pb = _problem(M)
    opts = SolverOptions(eps_abs=1e-9, eps_rel=1e-9)
    rti = SQPSolver(pb, ARXLinearizable(M), "clarabel", options=opts, sqp=rti_options(safeguard=False)).solve(DATA)
    qp = MPCSolver(pb, "clarabel", options=opts).solve(DATA)
    np.testing.assert_allclose(rti.u, qp.u, atol=1e-6)


def test_rti_options_are_checked() -> None:
    with pytest.raises(ProblemError, match="qps: expected 1 or 2"):
        rti_options(3)
    with pytest.raises(ProblemError, match="first_max_iter: expected a positive integer"):
        rti_options(first_max_iter=0)


def test_rti_starts_cold_with_more_iterations() -> None:
    """A cold solve (no previous plan, no u_init) runs up to first_max_iter iterations, later ones one."""
    pb = _problem(M)
    rti = SQPSolver(pb, Toy(), "clarabel", sqp=rti_options(first_max_iter=5))
    first = rti.solve(DATA)
    assert 1 < first.iterations <= 5
    assert rti.solve(DATA).iterations == 1
    assert SQPSolver(pb, Toy(), "clarabel", sqp=rti_options(first_max_iter=None)).solve(DATA).iterations == 1


def test_rti_planner_by_name() -> None:
    pb = MPCProblem(M, horizon=N, soft_outputs=(0,), c_u=[0.3, 0.2], u_min=-1, u_max=1, y_lo=1, y_hi=3)
    p = make_planner("rti-clarabel", pb)
    assert isinstance(p, SQPSolver) and p.sqp == rti_options() and p.problem.dense_coefficients
    assert make_planner("rti2-osqp", pb).sqp == rti_options(2)
    tr = make_planner("rti-osqp", pb, sqp=SQPOptions(max_iter=6, trust_radius=0.1, trust_relative=True)).sqp
    assert tr.max_iter == 1 and tr.trust_radius == 0.1 and tr.trust_relative and tr.min_alpha == rti_options().min_alpha


def test_plan_result_is_built_by_keyword() -> None:
    with pytest.raises(TypeError):
        PlanResult(*range(8))  # type: ignore[misc]
    with pytest.raises(TypeError):
        Timings(0.0, 0.0, 0.0)  # type: ignore[misc]


def test_slsqp_relative_tolerance_converges_further() -> None:
    """With ``ftol`` relative to the objective SLSQP reaches an objective at least as low."""
    toy = Toy()
    pb = _problem(M, c_u=[3e-4, 2e-4], gamma=5e-3, rho=1e-3, R=5e-5 * np.eye(2))  # a small objective scale
    today = solve_slsqp(pb, toy, DATA)
    conv = solve_slsqp(pb, toy, DATA, options=SLSQP_CONVERGED)
    assert conv.objective <= today.objective + 1e-15
    assert conv.iterations >= today.iterations
    with pytest.raises(ProblemError, match="ftol: expected a positive number"):
        SLSQPOptions(ftol=0.0)
