"""Every validation error names the field, what was expected and what came."""

from __future__ import annotations

import numpy as np
import pytest

from qpmpc import ARXModel, MPCProblem, ProblemError, QPBuilder, SolverOptions, StepData
from qpmpc.backends import make_backend

M = ARXModel(A=[[[0.9]]], B=[[[0.1, 0.2]]], C=[[[0.05]]])


def pb(**kw):  # type: ignore[no-untyped-def]
    args = dict(model=M, horizon=4, soft_outputs=(0,), u_min=0.0, u_max=1.0, y_lo=21.0, y_hi=24.0)
    args.update(kw)
    return MPCProblem(**args)


GOOD = dict(y_past=[[20.0]], u_past=[[0.0, 0.0]], d_forecast=np.zeros((4, 1)))


@pytest.mark.parametrize(
    ("build", "pattern"),
    [
        (lambda: ARXModel(A=[[0.9]], B=[[[0.1]]], C=[[[0.0]]]), r"A: expected shape \(p, ny, ny\).*got \(1, 1\)"),
        (lambda: ARXModel(A=[[[0.9]]], B=[[0.1]], C=[[[0.0]]]), r"B: expected 3 dimensions"),
        (lambda: ARXModel(A=[[[0.9]]], B=[[[0.1]]], C=[[[0.0]], [[1.0, 2.0]]]), r"C"),
        (lambda: ARXModel(A=np.zeros((0, 1, 1)), B=[[[0.1]]], C=[[[0.0]]]), r"A: expected at least one lag"),
        (lambda: ARXModel(A=[[[np.nan]]], B=[[[0.1]]], C=[[[0.0]]]), r"A: expected finite values, got NaN"),
        (
            lambda: ARXModel(A=[[[0.9]]], B=[[[0.1]]], C=[[[0.0]]], e=[1.0, 2.0]),
            r"e: expected shape \(1,\), got \(2,\)",
        ),
        (lambda: pb(horizon=0), r"horizon: expected an integer >= 1, got 0"),
        (lambda: pb(horizon=2.5), r"horizon: expected an integer >= 1, got 2.5"),
        (lambda: pb(model="arx"), r"model: expected an ARXModel, got str"),
        (lambda: pb(soft_outputs=(3,)), r"soft_outputs: expected output indices in \[0, 1\), got \(3,\)"),
        (lambda: pb(c_u=[1.0, 2.0, 3.0]), r"c_u: expected a scalar, shape \(2,\).*\(4, 2\), got \(3,\)"),
        (lambda: pb(R=np.eye(3)), r"R: expected shape \(2, 2\), got \(3, 3\)"),
        (
            lambda: pb(R=[[1.0, 0.0], [0.0, -1.0]]),
            r"R: expected a positive semidefinite matrix, got smallest eigenvalue -1",
        ),
        (lambda: pb(R=[[1.0, 1.0], [0.0, 1.0]]), r"R: expected a symmetric matrix"),
        (lambda: pb(gamma=-1.0), r"gamma/rho: expected non-negative"),
        (lambda: pb(u_min=2.0), r"u_min/u_max: expected u_min <= u_max, got u_min\[0, 0\]=2.0 > u_max\[0, 0\]=1.0"),
        (
            lambda: pb(model=ARXModel(A=np.zeros((3, 1, 1, 1)), B=np.zeros((3, 1, 1, 2)), C=np.zeros((3, 1, 1, 1)))),
            r"model: expected an LTV model with horizon 4, got one with 3 steps",
        ),
        (lambda: SolverOptions(eps_abs=0.0), r"eps_abs: expected a positive number, got 0.0"),
        (lambda: SolverOptions(max_iter=0), r"max_iter: expected a positive integer or None, got 0"),
        (lambda: SolverOptions(backend_options=[("a", 1)]), r"backend_options: expected a mapping"),
        (lambda: QPBuilder(pb(), form="dense"), r"form: expected 'sparse' or 'condensed', got 'dense'"),
        (lambda: make_backend(3), r"backend: expected a backend name"),
    ],
)
def test_problem_errors(build, pattern) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ProblemError, match=pattern):
        build()


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        (dict(y_past=[[20.0], [19.0]]), r"y_past: expected shape \(1, 1\), got \(2, 1\)"),
        (dict(u_past=[[0.0]]), r"u_past: expected shape \(1, 2\), got \(1, 1\)"),
        (dict(d_forecast=np.zeros((3, 1))), r"d_forecast: expected shape \(4, 1\), got \(3, 1\)"),
        (dict(d_forecast=np.full((4, 1), np.inf)), r"d_forecast: expected finite values, got inf at index \(0, 0\)"),
        (dict(y_past="warm"), r"y_past: expected a numeric array of shape \(1, 1\), got str"),
        (
            dict(y_lo=np.full((4, 1), 25.0)),
            r"y_lo/y_hi: expected y_lo <= y_hi, got y_lo\[0, 0\]=25.0 > y_hi\[0, 0\]=24.0",
        ),
        (dict(u_min=-np.inf), r"u_min\[0, 0\]: expected a finite value as in the MPCProblem"),
        (dict(gamma=-np.ones((4, 1))), r"gamma: expected non-negative values"),
        (
            dict(model=ARXModel(A=[[[0.9]], [[0.0]]], B=[[[0.1, 0.2]]], C=[[[0.05]]])),
            r"model.p: expected 1 as in the MPCProblem, got 2",
        ),
        (dict(model=ARXModel(A=[[[0.9]]], B=[[[0.1, 0.2]]], C=[[[0.05]]], e=[0.0])), None),
    ],
)
def test_step_data_errors(change, pattern) -> None:  # type: ignore[no-untyped-def]
    data = StepData(**{**GOOD, **change})
    b = QPBuilder(pb())
    if pattern is None:
        b.build(data)  # a valid replacement model is accepted
        return
    with pytest.raises(ProblemError, match=pattern):
        b.build(data)


def test_tracking_needs_reference() -> None:
    with pytest.raises(ProblemError, match=r"y_ref: expected an \(N, ny\) reference"):
        QPBuilder(pb(Q=[[1.0]])).build(StepData(**GOOD))


def test_sparsity_guard_for_new_model() -> None:
    sparse_model = ARXModel(A=[[[0.9]]], B=[[[0.1, 0.0]]], C=[[[0.05]]])
    b = QPBuilder(pb(model=sparse_model))
    new = ARXModel(A=[[[0.9]]], B=[[[0.1, 0.3]]], C=[[[0.05]]])
    with pytest.raises(ProblemError, match="dense_coefficients=True"):
        b.build(StepData(**GOOD, model=new))
    QPBuilder(pb(model=sparse_model, dense_coefficients=True)).build(StepData(**GOOD, model=new))


def test_backend_errors() -> None:
    b = make_backend("osqp")
    with pytest.raises(ProblemError, match=r"call setup\(qp\)"):
        b.solve() if False else b.update(q=np.zeros(1))
    with pytest.raises(ProblemError, match="qp: expected a QP"):
        b.setup("qp")  # type: ignore[arg-type]


GOOD_ARRAYS = dict(y_past=np.array([[20.0]]), u_past=np.array([[0.0, 0.0]]), d_forecast=np.zeros((4, 1)))


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        (dict(d_forecast=np.full((4, 1), np.inf)), r"d_forecast: expected finite values, got inf at index \(0, 0\)"),
        (dict(y_past=np.array([[np.nan]])), r"y_past: expected finite values, got NaN at index \(0, 0\)"),
        (dict(u_past=np.array([[0.0, np.nan]])), r"u_past: expected finite values, got NaN at index \(0, 1\)"),
        (dict(c_u=np.full((4, 2), np.nan)), r"c_u: expected finite values, got NaN"),
        (
            dict(y_lo=np.full((4, 1), 25.0)),
            r"y_lo/y_hi: expected y_lo <= y_hi, got y_lo\[0, 0\]=25.0 > y_hi\[0, 0\]=24.0",
        ),
        (dict(u_max=np.full((4, 2), -1.0)), r"u_min/u_max: expected u_min <= u_max"),
        (dict(u_min=np.full((4, 2), -np.inf)), r"u_min\[0, 0\]: expected a finite value as in the MPCProblem"),
        (dict(gamma=-np.ones((4, 1))), r"gamma: expected non-negative values"),
        (dict(d_forecast=np.zeros((3, 1))), r"d_forecast: expected shape \(4, 1\), got \(3, 1\)"),
    ],
)
def test_step_data_errors_after_the_fast_path_is_compiled(change, pattern) -> None:  # type: ignore[no-untyped-def]
    """Once a step went through the fast path, bad data still raise the precise error, through the
    builder and through a set-up solver."""
    from qpmpc import MPCSolver

    b = QPBuilder(pb())
    good = StepData(**GOOD_ARRAYS, y_lo=np.full((4, 1), 21.0), y_hi=np.full((4, 1), 24.0))
    assert b._fast_vectors(good) is not None  # noqa: SLF001
    bad = StepData(**{**GOOD_ARRAYS, "y_lo": np.full((4, 1), 21.0), "y_hi": np.full((4, 1), 24.0), **change})
    with pytest.raises(ProblemError, match=pattern):
        b.step_vectors(bad)
    solver = MPCSolver(pb())
    solver.solve(good)
    with pytest.raises(ProblemError, match=pattern):
        solver.solve(bad)


@pytest.mark.parametrize(
    ("build", "pattern"),
    [
        (lambda: pb(u_min=np.inf, u_max=np.inf), r"u_min\[0, 0\]: expected a number or -inf \(no bound\), got \+inf"),
        (lambda: pb(u_min=-np.inf, u_max=-np.inf), r"u_max\[0, 0\]: expected a number or \+inf \(no bound\), got -inf"),
        (lambda: pb(y_lo=np.inf, y_hi=np.inf), r"y_lo\[0, 0\]: expected a number or -inf"),
        (lambda: pb(y_min=np.inf, y_max=np.inf), r"y_min\[0, 0\]: expected a number or -inf"),
        (lambda: pb(du_min=-np.inf, du_max=-np.inf), r"du_max\[0, 0\]: expected a number or \+inf"),
        (lambda: pb(soft_outputs=()), r"y_lo: comfort bounds given but soft_outputs is empty"),
        (lambda: pb(soft_outputs=0), r"soft_outputs: expected a tuple of output indices, got 0 \(int\)"),
        (lambda: pb(c_u="cheap"), r"c_u: expected a numeric array, got str"),
        (lambda: pb(c_u=[1.0 + 1.0j, 2.0]), r"c_u: expected real numbers, got complex values"),
        (lambda: ARXModel(A=[[[0.9 + 0.1j]]], B=[[[0.1]]], C=[[[0.0]]]), r"A: expected real numbers, got complex"),
        (lambda: SolverOptions(eps_abs=np.inf), r"eps_abs: expected a positive number, got inf \(it must be finite\)"),
        (lambda: SolverOptions(time_limit_s=np.inf), r"time_limit_s: expected a positive number or None, got inf"),
    ],
)
def test_values_that_would_be_silently_reinterpreted_are_refused(build, pattern) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ProblemError, match=pattern):
        build()


@pytest.mark.parametrize(
    ("problem", "change", "pattern"),
    [
        (lambda: pb(), {"y_ref": np.zeros((4, 1))}, r"y_ref: given but the problem has no tracking weight Q"),
        (lambda: pb(soft_outputs=(), y_lo=-np.inf, y_hi=np.inf), {"y_lo": 21.0},
         r"y_lo: comfort bounds given but the problem has no soft outputs"),
        (lambda: pb(), {"u_min": np.full((4, 2), np.inf), "u_max": np.full((4, 2), np.inf)},
         r"u_min"),
        (lambda: pb(u_min=-np.inf, u_max=np.inf), {"u_min": np.full((4, 2), np.inf)},
         r"u_min\[0, 0\]: expected a number or -inf"),
    ],
)
def test_step_values_that_would_be_dropped_are_refused(problem, change, pattern) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ProblemError, match=pattern):
        QPBuilder(problem()).build(StepData(**{**GOOD, **change}))
