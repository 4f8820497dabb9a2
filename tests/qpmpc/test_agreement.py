"""Every installed backend, in both QP forms, agrees with the independent cvxpy formulation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from qpmpc import MPCSolver, SolverOptions, Status, kkt_residuals
from qpmpc.reference import CvxpyReference

from .conftest import BACKENDS, QPSOLVERS, needs_cvxpy
from .problems import mpc_cost, problems

TIGHT = {
    "osqp": SolverOptions(eps_abs=1e-9, eps_rel=1e-9, max_iter=200000, backend_options={"polishing": True}),
    "clarabel": SolverOptions(eps_abs=1e-10, eps_rel=1e-10),
    "piqp": SolverOptions(eps_abs=1e-10, eps_rel=1e-10),
    "daqp": SolverOptions(),
}
REF = SolverOptions(eps_abs=1e-10, eps_rel=1e-10)


def _assert_agree(sol, ref, pb, data, label):  # type: ignore[no-untyped-def]
    assert sol.status is Status.SOLVED, f"{label}: {sol.status} {sol.message}"
    scale = max(1.0, abs(ref.objective))
    assert abs(sol.objective - ref.objective) <= 1e-5 * scale, f"{label}: objective {sol.objective} vs {ref.objective}"
    assert np.max(np.abs(sol.u - ref.u)) <= 1e-4, f"{label}: inputs differ by {np.max(np.abs(sol.u - ref.u))}"
    # the reported objective is the MPC cost of the returned plan
    assert abs(mpc_cost(pb, data, sol.u, sol.y, sol.slack) - sol.objective) <= 1e-6 * scale


@needs_cvxpy
@pytest.mark.parametrize("form", ["sparse", "condensed"])
@pytest.mark.parametrize("backend", BACKENDS)
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=problems())
def test_native_backends_agree_with_cvxpy(backend: str, form: str, case) -> None:  # type: ignore[no-untyped-def]
    pb, data = case
    ref = CvxpyReference(pb, "CLARABEL", REF).solve(data)
    assert ref.status is Status.SOLVED
    sol = MPCSolver(pb, backend, options=TIGHT[backend], form=form).solve(data)
    _assert_agree(sol, ref, pb, data, f"{backend}/{form}")


@needs_cvxpy
@pytest.mark.parametrize("backend", QPSOLVERS)
@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=problems())
def test_qpsolvers_backends_agree_with_cvxpy(backend: str, case) -> None:  # type: ignore[no-untyped-def]
    pb, data = case
    ref = CvxpyReference(pb, "CLARABEL", REF).solve(data)
    solver = backend.split(":")[1]
    opts = TIGHT.get(solver, SolverOptions(eps_abs=1e-9, eps_rel=1e-9))
    if solver == "osqp":
        opts = SolverOptions(eps_abs=1e-9, eps_rel=1e-9, max_iter=200000, backend_options={"polishing": True})
    if solver == "highs":  # HiGHS's QP duals stop at ~1e-7 stationarity whatever its tolerances (certificate, measured)
        opts = SolverOptions(eps_abs=1e-6, eps_rel=1e-6)
    sol = MPCSolver(pb, backend, options=opts).solve(data)
    _assert_agree(sol, ref, pb, data, backend)


@pytest.mark.parametrize("backend", BACKENDS)
@settings(max_examples=10, deadline=None)
@given(case=problems())
def test_kkt_residuals_of_returned_duals(backend: str, case) -> None:  # type: ignore[no-untyped-def]
    """The duals a backend returns satisfy stationarity in our sign convention."""
    pb, data = case
    s = MPCSolver(pb, backend, options=TIGHT[backend])
    sol = s.solve(data)
    qp = s.backend.qp
    r_prim, r_dual = kkt_residuals(qp, sol.z, sol.dual)
    scale = max(1.0, float(np.abs(qp.q).max()))
    assert r_prim <= 1e-6 * scale
    assert r_dual <= 1e-5 * scale
