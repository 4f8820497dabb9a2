"""SQP contracts: exact on linear models, monotone, at least as good as SLSQP on a nonlinear model."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from scipy.optimize import minimize

from qpmpc import (
    ARXModel,
    MPCProblem,
    MPCSolver,
    ProblemError,
    SolverOptions,
    Status,
    StepData,
)
from qpmpc.problem import ResolvedStep
from qpmpc.sqp import ARXLinearizable, SQPOptions, SQPSolver, mpc_objective

N = 8


@dataclass(frozen=True)
class Toy:
    """y+ = 0.85 y + 1.2 tanh(u0) - 0.5 u1 + 0.1 d + 0.02 y u1 (nonlinear, analytic Jacobian)."""

    def step(self, y, u, d):  # type: ignore[no-untyped-def]
        return 0.85 * y + 1.2 * np.tanh(u[0]) - 0.5 * u[1] + 0.1 * d[0] + 0.02 * y * u[1]

    def rollout(self, y_past, u_past, d_past, u, d):  # type: ignore[no-untyped-def]
        y, out = float(y_past[-1, 0]), []
        for t in range(len(u)):
            y = self.step(y, u[t], d[t])
            out.append([y])
        return np.array(out)

    def linearize(self, y_past, u_past, d_past, u, d):  # type: ignore[no-untyped-def]
        y = np.concatenate([y_past[-1:, 0], self.rollout(y_past, u_past, d_past, u, d)[:-1, 0]])
        A = (0.85 + 0.02 * u[:, 1])[:, None, None, None]
        B = np.stack([1.2 / np.cosh(u[:, 0]) ** 2, -0.5 + 0.02 * y], axis=1)[:, None, None, :]
        C = np.full((len(u), 1, 1, 1), 0.1)
        f = np.array([self.step(y[t], u[t], d[t]) for t in range(len(u))])
        e = f - A[:, 0, 0, 0] * y - np.einsum("tj,tj->t", B[:, 0, 0], u) - 0.1 * d[:, 0]
        return ARXModel(A, B, C, e[:, None])


def _problem(model: ARXModel, **kw) -> MPCProblem:  # type: ignore[no-untyped-def]
    args = dict(soft_outputs=(0,), c_u=[0.3, 0.2], R=0.05 * np.eye(2), gamma=5.0, rho=1.0, u_min=[-1.0, -1.0],
                u_max=[1.0, 1.0], y_lo=np.r_[np.full(4, 1.0), np.full(4, 2.0)][:, None], y_hi=3.0,
                dense_coefficients=True)
    args.update(kw)
    return MPCProblem(model, N, **args)


DATA = StepData(y_past=[[0.0]], u_past=[[0.0, 0.0]], d_forecast=np.linspace(-1, 1, N)[:, None])


def test_toy_linearisation_matches_finite_differences() -> None:
    toy, rng = Toy(), np.random.default_rng(0)
    u = rng.uniform(-1, 1, (N, 2))
    lin = toy.linearize(np.array([[0.3]]), np.zeros((1, 2)), np.zeros((0, 1)), u, np.asarray(DATA.d_forecast))
    y_lin = lin.simulate([[0.3]], np.zeros((1, 2)), np.zeros((0, 1)), u, DATA.d_forecast)
    np.testing.assert_allclose(y_lin, toy.rollout(np.array([[0.3]]), None, None, u, np.asarray(DATA.d_forecast)),
                               atol=1e-12)
    h = 1e-6
    du = rng.uniform(-1, 1, (N, 2))
    fd = (toy.rollout(np.array([[0.3]]), None, None, u + h * du, np.asarray(DATA.d_forecast))
          - toy.rollout(np.array([[0.3]]), None, None, u - h * du, np.asarray(DATA.d_forecast))) / (2 * h)
    lin_dir = lin.simulate([[0.0]], np.zeros((1, 2)), np.zeros((0, 1)), du, np.zeros((N, 1))) - lin.simulate(
        [[0.0]], np.zeros((1, 2)), np.zeros((0, 1)), np.zeros((N, 2)), np.zeros((N, 1)))
    np.testing.assert_allclose(lin_dir, fd, rtol=1e-6, atol=1e-8)


def test_sqp_on_a_linear_model_is_the_qp_solution() -> None:
    m = ARXModel(A=[[[0.85]]], B=[[[1.0, -0.5]]], C=[[[0.1]]])
    pb = _problem(m)
    opts = SolverOptions(eps_abs=1e-9, eps_rel=1e-9)
    res = SQPSolver(pb, ARXLinearizable(m), "clarabel", options=opts).solve(DATA)
    qp = MPCSolver(pb, "clarabel", options=opts).solve(DATA)
    assert res.status is Status.SOLVED and res.iterations <= 2
    assert res.objective == pytest.approx(qp.objective, rel=1e-7)
    np.testing.assert_allclose(res.u, qp.u, atol=1e-6)


@pytest.mark.parametrize("backend", ["osqp", "clarabel"])
def test_sqp_beats_or_matches_slsqp_on_a_nonlinear_model(backend: str) -> None:
    toy = Toy()
    m0 = toy.linearize(np.array([[0.0]]), np.zeros((1, 2)), np.zeros((0, 1)), np.zeros((N, 2)),
                   np.asarray(DATA.d_forecast))
    pb = _problem(m0)
    st = ResolvedStep.from_data(pb, DATA)
    opts = SolverOptions(eps_abs=1e-8, eps_rel=1e-8, max_iter=100000,
                         backend_options={"polishing": True} if backend == "osqp" else {})
    res = SQPSolver(pb, toy, backend, options=opts, sqp=SQPOptions(max_iter=30)).solve(DATA)
    assert res.status is Status.SOLVED
    assert all(b <= a + 1e-12 for a, b in zip(res.objectives, res.objectives[1:]))  # monotone
    J = lambda x: mpc_objective(pb, st, x.reshape(N, 2), toy.rollout(st.y_past, None, None, x.reshape(N, 2), st.d))  # noqa: E731
    ref = minimize(J, np.zeros(2 * N), method="SLSQP", bounds=[(-1, 1)] * (2 * N),
                   options={"maxiter": 500, "ftol": 1e-12})
    assert res.objective <= ref.fun + 1e-6 * max(1.0, abs(ref.fun))
    assert res.objective == pytest.approx(J(res.u.ravel()), rel=1e-12)


def test_real_time_iteration_and_trust_region() -> None:
    toy = Toy()
    m0 = toy.linearize(np.array([[0.0]]), np.zeros((1, 2)), np.zeros((0, 1)), np.zeros((N, 2)),
                   np.asarray(DATA.d_forecast))
    solver = SQPSolver(_problem(m0), toy, "clarabel", sqp=SQPOptions(max_iter=1, trust_radius=0.1))
    u0 = np.zeros((N, 2))
    res = solver.solve(DATA, u_init=u0)
    assert res.iterations == 1
    assert np.max(np.abs(res.u - u0)) <= 0.1 + 1e-5  # the QP's tolerance
    assert res.objectives[-1] <= res.objectives[0]
    nxt = solver.solve(DATA)  # warm start: the previous plan shifted by one step
    assert nxt.iterations == 1


def test_sqp_validation() -> None:
    m = ARXModel(A=[[[0.85]]], B=[[[1.0, -0.5]]], C=[[[0.1]]])
    with pytest.raises(ProblemError, match="dense_coefficients=True"):
        SQPSolver(_problem(m, dense_coefficients=False), ARXLinearizable(m))
    with pytest.raises(ProblemError, match="Linearizable"):
        SQPSolver(_problem(m), object())  # type: ignore[arg-type]
    with pytest.raises(ProblemError, match="u_init: expected shape"):
        SQPSolver(_problem(m), ARXLinearizable(m)).solve(DATA, u_init=np.zeros((2, 2)))
    with pytest.raises(ProblemError, match="max_iter"):
        SQPOptions(max_iter=0)


@dataclass(frozen=True)
class ToyByPrediction(Toy):
    """The same toy model, linearised as a prediction matrix (as an LSTM surrogate would be)."""

    def linearize(self, y_past, u_past, d_past, u, d):  # type: ignore[no-untyped-def]
        from qpmpc import Prediction
        from qpmpc.build import prediction_matrix

        lin = Toy.linearize(self, y_past, u_past, d_past, u, d)
        G = prediction_matrix(lin, len(u))  # dY/dU of the LTV chain
        return Prediction.linearized(G, self.rollout(y_past, u_past, d_past, u, d), u)


def test_prediction_matrix_linearisation_gives_the_same_sqp() -> None:
    toy = Toy()
    m0 = toy.linearize(np.array([[0.0]]), np.zeros((1, 2)), np.zeros((0, 1)), np.zeros((N, 2)),
                   np.asarray(DATA.d_forecast))
    opts = SolverOptions(eps_abs=1e-9, eps_rel=1e-9)
    a = SQPSolver(_problem(m0), toy, "clarabel", options=opts, form="condensed").solve(DATA)
    b = SQPSolver(_problem(m0), ToyByPrediction(), "clarabel", options=opts, form="condensed").solve(DATA)
    assert b.status is Status.SOLVED
    assert b.objective == pytest.approx(a.objective, rel=1e-8)
    np.testing.assert_allclose(b.u, a.u, atol=1e-6)
    with pytest.raises(ProblemError, match="needs the condensed form"):
        SQPSolver(_problem(m0), ToyByPrediction(), "clarabel").solve(DATA)


def test_prediction_validation() -> None:
    from qpmpc import Prediction

    with pytest.raises(ProblemError, match="causal"):
        Prediction(np.ones((2, 2)), np.zeros((2, 1)))
    with pytest.raises(ProblemError, match=r"G: expected shape \(2, \?\)"):
        Prediction(np.ones((3, 2)), np.zeros((2, 1)))


def test_trust_region_with_unbounded_inputs() -> None:
    toy = Toy()
    m0 = toy.linearize(np.array([[0.0]]), np.zeros((1, 2)), np.zeros((0, 1)), np.zeros((N, 2)),
                   np.asarray(DATA.d_forecast))
    pb = _problem(m0, u_min=[-1.0, -np.inf], u_max=[np.inf, 1.0])
    u0 = np.zeros((N, 2))
    res = SQPSolver(pb, toy, "clarabel", sqp=SQPOptions(max_iter=3, trust_radius=0.1)).solve(DATA, u_init=u0)
    assert res.status is Status.SOLVED and res.iterations == 3
    assert np.max(np.abs(res.u - u0)) <= 0.3 + 1e-5  # three steps of at most 0.1
    assert all(b <= a for a, b in zip(res.objectives, res.objectives[1:]))
    # a trust region set after construction
    late = SQPSolver(pb, toy, "clarabel")
    late.sqp = SQPOptions(max_iter=1, trust_radius=0.1)
    res = late.solve(DATA, u_init=u0)
    assert res.status is Status.SOLVED and np.max(np.abs(res.u - u0)) <= 0.1 + 1e-5


@dataclass(frozen=True)
class ToyCondensed(ToyByPrediction):
    """Says which QP form its linearisation needs (as surrogates.SurrogatePredictor does)."""

    form: str = "condensed"


def test_form_follows_the_model_and_prediction_with_trust_region() -> None:
    toy = ToyCondensed()
    m0 = Toy().linearize(np.array([[0.0]]), np.zeros((1, 2)), np.zeros((0, 1)), np.zeros((N, 2)),
                   np.asarray(DATA.d_forecast))
    opts = SolverOptions(eps_abs=1e-9, eps_rel=1e-9)
    solver = SQPSolver(_problem(m0), toy, "clarabel", options=opts)
    assert solver.form == "condensed"
    ref = SQPSolver(_problem(m0), Toy(), "clarabel", options=opts).solve(DATA)
    res = solver.solve(DATA)
    assert res.objective == pytest.approx(ref.objective, rel=1e-8)
    assert SQPSolver(_problem(m0), Toy()).form == "sparse"
    with pytest.raises(ProblemError, match="form: expected 'condensed'"):
        SQPSolver(_problem(m0), toy, form="sparse")
    with pytest.raises(ProblemError, match="form: expected 'sparse' or 'condensed'"):
        SQPSolver(_problem(m0), Toy(), form="dense")
    u0 = np.zeros((N, 2))
    tr = SQPSolver(_problem(m0, u_max=[np.inf, 1.0]), toy, "clarabel",
                   sqp=SQPOptions(max_iter=2, trust_radius=0.05)).solve(DATA, u_init=u0)
    assert tr.status is Status.SOLVED and np.max(np.abs(tr.u - u0)) <= 0.1 + 1e-5
    assert tr.objective <= tr.objectives[0]


def test_linearisation_of_the_wrong_type_is_reported() -> None:
    class Bad(Toy):
        def linearize(self, *a):  # type: ignore[no-untyped-def]
            return np.zeros(3)

    m0 = Toy().linearize(np.array([[0.0]]), np.zeros((1, 2)), np.zeros((0, 1)), np.zeros((N, 2)),
                   np.asarray(DATA.d_forecast))
    with pytest.raises(ProblemError, match="model.linearize: expected an ARXModel or a Prediction, got ndarray"):
        SQPSolver(_problem(m0), Bad()).solve(DATA)


def test_relative_and_adaptive_trust_region() -> None:
    toy = Toy()
    m0 = toy.linearize(np.array([[0.0]]), np.zeros((1, 2)), np.zeros((0, 1)), np.zeros((N, 2)),
                   np.asarray(DATA.d_forecast))
    # input 1 has a range of 4, input 0 of 2: a relative radius of 0.05 is 0.1 and 0.2
    pb = _problem(m0, u_min=[-1.0, -2.0], u_max=[1.0, 2.0])
    u0 = np.zeros((N, 2))
    rel = SQPSolver(pb, toy, "clarabel",
                    sqp=SQPOptions(max_iter=1, trust_radius=0.05, trust_relative=True)).solve(DATA, u_init=u0)
    step = np.max(np.abs(rel.u - u0), axis=0)
    assert step[0] <= 0.1 + 1e-5 and step[1] <= 0.2 + 1e-5 and step[1] > 0.1 + 1e-3
    # adaptive: the radius grows after full steps on the boundary, so a few iterations go further
    fixed = SQPSolver(pb, toy, "clarabel",
                      sqp=SQPOptions(max_iter=4, trust_radius=0.05, trust_relative=True)).solve(DATA, u_init=u0)
    adapt = SQPSolver(pb, toy, "clarabel", sqp=SQPOptions(max_iter=4, trust_radius=0.05, trust_relative=True,
                                                            trust_adapt=True)).solve(DATA, u_init=u0)
    assert adapt.objective <= fixed.objective + 1e-12
    assert list(adapt.objectives) == sorted(adapt.objectives, reverse=True)  # monotone
    # with enough iterations the trust region does not change where SQP converges
    free = SQPSolver(pb, toy, "clarabel", sqp=SQPOptions(max_iter=40)).solve(DATA, u_init=u0)
    long = SQPSolver(pb, toy, "clarabel", sqp=SQPOptions(max_iter=40, trust_radius=0.05, trust_relative=True,
                                                           trust_adapt=True)).solve(DATA, u_init=u0)
    assert long.objective == pytest.approx(free.objective, rel=1e-5)


def test_loop_clarabel_without_refinement_meets_the_loop_tolerances() -> None:
    """The closed loop's Clarabel (no iterative refinement) gives the QP and RTI plans of the refined solver."""
    from qpmpc.loop.planners import CLARABEL_LOOP_OPTIONS, LOOP_OPTIONS, make_planner

    assert dict(CLARABEL_LOOP_OPTIONS.backend_options) == {"iterative_refinement_enable": False}
    m = ARXModel(A=[[[0.8]]], B=[[[0.4, -0.3]]], C=[[[0.1]]])
    pb = _problem(m, dense_coefficients=False)
    fast, ref = make_planner("qp-clarabel", pb), make_planner("qp-clarabel", pb, options=LOOP_OPTIONS)
    a, b = fast.solve(DATA), ref.solve(DATA)
    assert a.status is Status.SOLVED and b.status is Status.SOLVED
    assert abs(a.objective - b.objective) <= 1e-8 * max(1.0, abs(b.objective))
    np.testing.assert_allclose(a.u, b.u, atol=1e-6)
    toy = Toy()
    fast = make_planner("rti2-clarabel", _problem(m), toy)
    ref = make_planner("rti2-clarabel", _problem(m), toy, options=LOOP_OPTIONS)
    a, b = fast.solve(DATA), ref.solve(DATA)
    assert a.status.has_solution and b.status.has_solution
    np.testing.assert_allclose(a.u, b.u, atol=1e-6)
    assert abs(a.objective - b.objective) <= 1e-8 * max(1.0, abs(b.objective))
