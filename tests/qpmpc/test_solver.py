"""MPCSolver contracts: updated == fresh, failures as statuses, options checked, embedding."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from qpmpc import (
    ARXModel,
    BackendNotFound,
    MPCProblem,
    MPCSolver,
    SolveFailed,
    SolverOptions,
    Status,
    StepData,
)
from qpmpc.backends import available_backends, make_backend
from qpmpc.build import QPBuilder
from qpmpc.examples import building_problem
from qpmpc.export import save_qp_sequence, to_qpsolvers_problem

from .conftest import BACKENDS, needs_cvxpy
from .problems import random_problem, random_step

TIGHT = SolverOptions(eps_abs=1e-9, eps_rel=1e-9, max_iter=100000)


@pytest.mark.parametrize("form", ["sparse", "condensed"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_updated_solver_equals_fresh_solver(backend: str, form: str) -> None:
    pb, data = random_problem(21, ny=2, nu=2, lags=(2, 2, 2), N=8, rate=True, tracking=True)
    rng = np.random.default_rng(0)
    persistent = MPCSolver(pb, backend, options=TIGHT, form=form)
    for _ in range(6):
        data = random_step(pb, rng)
        a = persistent.solve(data)
        b = MPCSolver(pb, backend, options=TIGHT, form=form).solve(data)
        assert a.status is Status.SOLVED and b.status is Status.SOLVED
        assert a.objective == pytest.approx(b.objective, rel=1e-6, abs=1e-7)
        np.testing.assert_allclose(a.u, b.u, atol=1e-5)
    assert persistent.solve(data).setup_time_s == a.setup_time_s  # set up once


@pytest.mark.parametrize("form", ["sparse", "condensed"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_ltv_model_update_equals_fresh(backend: str, form: str) -> None:
    pb, data = random_problem(22, ltv=True, tracking=True)
    persistent = MPCSolver(pb, backend, options=TIGHT, form=form)
    persistent.solve(data)
    for seed in (23, 24):
        other, _ = random_problem(seed, ltv=True, tracking=True)
        step = StepData(data.y_past, data.u_past, data.d_forecast, data.d_past, y_ref=data.y_ref, model=other.model)
        a = persistent.solve(step)
        b = MPCSolver(pb, backend, options=TIGHT, form=form).solve(step)
        assert a.objective == pytest.approx(b.objective, rel=1e-6, abs=1e-7)
        np.testing.assert_allclose(a.u, b.u, atol=1e-5)


def _infeasible() -> tuple[MPCProblem, StepData]:
    m = ARXModel(A=[[[0.5]]], B=[[[1.0]]], C=[[[0.0]]])
    pb = MPCProblem(m, 4, u_min=0.0, u_max=1.0, y_min=5.0, y_max=6.0)  # y ≤ 0.5·y + 1 cannot reach 5
    return pb, StepData([[0.0]], [[0.0]], np.zeros((4, 1)))


@pytest.mark.parametrize("backend", BACKENDS)
def test_infeasible_hard_constraints_are_reported(backend: str) -> None:
    pb, data = _infeasible()
    sol = MPCSolver(pb, backend).solve(data)
    assert sol.status is Status.INFEASIBLE
    assert np.isnan(sol.u).all() and np.isnan(sol.objective)  # no garbage
    with pytest.raises(SolveFailed, match="infeasible") as info:
        MPCSolver(pb, backend, raise_on_failure=True).solve(data)
    assert info.value.solution.status is Status.INFEASIBLE


@needs_cvxpy
def test_reference_reports_infeasible() -> None:
    from qpmpc.reference import CvxpyReference

    pb, data = _infeasible()
    assert CvxpyReference(pb).solve(data).status is Status.INFEASIBLE


def test_max_iterations_is_a_status() -> None:
    pb, data = random_problem(25, N=8)
    sol = MPCSolver(pb, "osqp", options=SolverOptions(eps_abs=1e-12, eps_rel=1e-12, max_iter=3)).solve(data)
    assert sol.status is Status.MAX_ITERATIONS
    assert np.isnan(sol.u).all()


@pytest.mark.parametrize("backend", BACKENDS)
def test_backend_option_typo_raises(backend: str) -> None:
    pb, data = random_problem(26)
    with pytest.raises(TypeError, match="unknown .* setting"):
        MPCSolver(pb, backend, options=SolverOptions(backend_options={"eps_abz": 1e-3})).solve(data)


def test_unknown_and_missing_backends_name_the_fix() -> None:
    with pytest.raises(BackendNotFound, match=r"pip install"):
        make_backend("qpsolvers:no_such_solver")
    with pytest.raises(ValueError, match="expected one of"):
        make_backend("gurobi-ish")
    assert "osqp" in available_backends()


def test_import_is_lazy() -> None:
    code = (
        "import sys, qpmpc, qpmpc.examples, qpmpc.build, qpmpc.solver, qpmpc.backends; "
        "heavy = [m for m in ('torch', 'cvxpy', 'clarabel', 'requests', 'qpsolvers', 'piqp', 'matplotlib') "
        "if m in sys.modules]; "
        "print(','.join(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_qpsolvers_problem_and_npz_sequence_round_trip(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import qpsolvers

    sc = building_problem(ny=2, nu=3, horizon=6)
    solver = MPCSolver(sc.problem, "clarabel", options=TIGHT)
    builder = QPBuilder(sc.problem)
    qps, sols = [], []
    for data, _ in sc.closed_loop(5, lambda d: solver.solve(d).u[0]):
        qps.append(builder.build(data))
        sols.append(solver.solve(data))
    paths = save_qp_sequence(qps, tmp_path, "bldg")
    assert len(paths) == 5
    for path, qp, sol in zip(paths, qps, sols):
        prob = qpsolvers.Problem.load(str(path))
        assert isinstance(prob.G, np.ndarray) and prob.lb is None
        x = qpsolvers.solve_problem(prob, solver="daqp").x  # a dense solver for dense arrays
        assert qp.objective(x) == pytest.approx(sol.objective, rel=1e-6)
        direct = qpsolvers.solve_problem(to_qpsolvers_problem(qp), solver="piqp").x
        assert qp.objective(direct) == pytest.approx(sol.objective, rel=1e-6)
