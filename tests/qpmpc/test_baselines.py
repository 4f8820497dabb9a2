"""GDM and SLSQP baselines: exact gradients, and the QP is never worse on a linear model."""

from __future__ import annotations

import numpy as np
import pytest

from qpmpc import MPCSolver, ProblemError, SolverOptions, Status
from qpmpc.baselines import GDMOptions, objective_gradient, solve_gdm, solve_slsqp
from qpmpc.problem import ResolvedStep
from qpmpc.sqp import ARXLinearizable

from .problems import random_problem
from .test_sqp import DATA, N, Toy, ToyByPrediction, _problem


@pytest.mark.parametrize("model", [Toy(), ToyByPrediction()], ids=["ltv-arx", "prediction"])
def test_gradient_matches_finite_differences(model) -> None:  # type: ignore[no-untyped-def]
    m0 = Toy().linearize(
        np.array([[0.0]]), np.zeros((1, 2)), np.zeros((0, 1)), np.zeros((N, 2)), np.asarray(DATA.d_forecast)
    )
    pb = _problem(m0, R=0.05 * np.eye(2))
    st = ResolvedStep.from_data(pb, DATA)
    rng = np.random.default_rng(3)
    u = rng.uniform(-0.9, 0.9, (N, 2))
    J, g, _ = objective_gradient(pb, model, st, u)
    d = rng.standard_normal((N, 2))
    h = 1e-6
    Jp = objective_gradient(pb, model, st, u + h * d)[0]
    Jm = objective_gradient(pb, model, st, u - h * d)[0]
    assert (Jp - Jm) / (2 * h) == pytest.approx(float(np.sum(g * d)), rel=1e-5)


def test_qp_is_never_worse_than_the_baselines_on_linear_models() -> None:
    for seed in range(4):
        pb, data = random_problem(seed, ny=1, nu=2, nd=1, lags=(1, 1, 1), N=6, inf_bounds=False)
        model = ARXLinearizable(pb.model)
        qp = MPCSolver(pb, "clarabel", options=SolverOptions(eps_abs=1e-9, eps_rel=1e-9)).solve(data)
        for res in (solve_gdm(pb, model, data), solve_slsqp(pb, model, data)):
            assert res.status.has_solution
            assert qp.objective <= res.objective + 1e-7 * max(1.0, abs(res.objective))
            st = ResolvedStep.from_data(pb, data)
            assert np.all(res.u >= st.u_min - 1e-12) and np.all(res.u <= st.u_max + 1e-12)


def test_gdm_reports_the_paper_protocol_and_validates() -> None:
    m0 = Toy().linearize(
        np.array([[0.0]]), np.zeros((1, 2)), np.zeros((0, 1)), np.zeros((N, 2)), np.asarray(DATA.d_forecast)
    )
    res = solve_gdm(_problem(m0), Toy(), DATA)
    assert res.iterations == 100 and res.status is Status.SOLVED
    assert res.objective <= res.objectives[0]
    with pytest.raises(ProblemError, match="iterations"):
        GDMOptions(iterations=0)
    with pytest.raises(ProblemError, match="u_init"):
        solve_slsqp(_problem(m0), Toy(), DATA, u_init=np.zeros(3))


class ToyWithVJP(Toy):
    """The toy with a rollout_vjp (here from its own linearisation), counting its calls."""

    def __init__(self) -> None:
        self.calls = [0]

    def rollout_vjp(self, y_past, u_past, d_past, u, d, gy):  # type: ignore[no-untyped-def]
        from qpmpc.build import prediction_matrix

        self.calls[0] += 1
        G = prediction_matrix(Toy.linearize(self, y_past, u_past, d_past, u, d), len(u))
        return (G.T @ np.asarray(gy).ravel()).reshape(np.shape(u))

    def linearize(self, *a):  # type: ignore[no-untyped-def]
        raise AssertionError("objective_gradient should use rollout_vjp")


def test_objective_gradient_uses_rollout_vjp_when_present() -> None:
    from qpmpc.baselines import GDMSolver, SLSQPSolver

    m0 = Toy().linearize(
        np.array([[0.0]]), np.zeros((1, 2)), np.zeros((0, 1)), np.zeros((N, 2)), np.asarray(DATA.d_forecast)
    )
    pb = _problem(m0)
    st = ResolvedStep.from_data(pb, DATA)
    u = np.random.default_rng(5).uniform(-0.9, 0.9, (N, 2))
    model = ToyWithVJP()
    J, g, _ = objective_gradient(pb, model, st, u)
    J0, g0, _ = objective_gradient(pb, Toy(), st, u)
    assert J == J0 and model.calls[0] == 1
    np.testing.assert_allclose(g, g0, rtol=1e-12, atol=1e-12)
    assert GDMSolver(pb, model, GDMOptions(iterations=3)).solve(DATA).status is Status.SOLVED
    assert model.calls[0] == 4
    SLSQPSolver(pb, model).solve(DATA)
    assert model.calls[0] > 4
