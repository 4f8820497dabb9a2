"""The receding-horizon controller never crashes on a bad step: it falls back and counts."""

from __future__ import annotations

import numpy as np
import pytest

from qpmpc import ARXModel, MPCController, MPCProblem, MPCSolver, ProblemError, StepData


def _problem(**kw) -> MPCProblem:  # type: ignore[no-untyped-def]
    m = ARXModel(A=[[[0.9]]], B=[[[0.5]]], C=[[[0.1]]])
    return MPCProblem(
        m, horizon=3, soft_outputs=(0,), c_u=1.0, R=[[0.01]], u_min=0.0, u_max=5.0, y_lo=21.0, y_hi=24.0, **kw
    )


GOOD = StepData([[20.0]], [[0.0]], np.zeros((3, 1)))
BAD = StepData([[np.nan]], [[0.0]], np.zeros((3, 1)))


def test_nan_measurement_uses_shifted_plan_then_safe_default() -> None:
    ctl = MPCController(MPCSolver(_problem()), safe_input=[0.25])
    first = ctl.step(GOOD)
    assert first.source == "solution" and first.status == "solved"
    plan = ctl.solver.solve(GOOD).u
    reports = [ctl.step(BAD) for _ in range(3)]
    assert [r.source for r in reports] == ["shifted", "shifted", "safe"]
    np.testing.assert_allclose(reports[0].u, plan[1], atol=1e-6)
    np.testing.assert_array_equal(reports[2].u, [0.25])
    assert ctl.fallbacks == 3 and ctl.sources["safe"] == 1
    assert "invalid step data" in reports[0].message and "y_past" in reports[0].message
    assert ctl.step(GOOD).source == "solution"  # recovers as soon as data are good again


def test_solver_failure_falls_back() -> None:
    ctl = MPCController(MPCSolver(_problem(y_min=50.0, y_max=60.0)), safe_input=[0.0])  # unreachable hard bound
    rep = ctl.step(GOOD)
    assert rep.source == "safe" and rep.status == "infeasible" and ctl.fallbacks == 1
    assert "infeasible" in rep.message


def test_safe_input_is_validated() -> None:
    with pytest.raises(ProblemError, match=r"safe_input: expected 1 finite values"):
        MPCController(MPCSolver(_problem()), safe_input=[np.nan])


def test_every_planner_plugs_into_the_controller() -> None:
    from qpmpc.baselines import GDMSolver, SLSQPSolver
    from qpmpc.sqp import ARXLinearizable, SQPSolver

    pb = _problem(dense_coefficients=True)
    model = ARXLinearizable(pb.model)
    for planner in (MPCSolver(pb), SQPSolver(pb, model), GDMSolver(pb, model), SLSQPSolver(pb, model)):
        ctl = MPCController(planner, safe_input=[0.0])
        reports = [ctl.step(GOOD), ctl.step(BAD), ctl.step(GOOD)]
        assert [r.source for r in reports] == ["solution", "shifted", "solution"], type(planner).__name__
        assert np.all(reports[0].u >= 0.0) and np.all(reports[0].u <= 5.0)
