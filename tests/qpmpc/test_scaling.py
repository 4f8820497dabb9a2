"""The scaled QP at the seam: the backend sees D A E, the caller and the certificate the user's units."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from qpmpc import MPCSolver, SolverOptions, Status
from qpmpc.backends import make_backend
from qpmpc.backends._base_scaled import ScaledBackend
from qpmpc.build import QPBuilder
from qpmpc.errors import ProblemError
from qpmpc.qp import kkt_residuals

from .conftest import needs_cvxpy
from .problems import property_problem, random_problem, random_step

TIGHT = SolverOptions(eps_abs=1e-9, eps_rel=1e-9)


@needs_cvxpy
@pytest.mark.parametrize("form", ["sparse", "condensed"])
@pytest.mark.parametrize("family", ["units", "extreme", "definite"])
def test_scaled_solution_equals_the_unscaled_reference(family: str, form: str) -> None:
    """The answer of the scaled QP, mapped back, is the cvxpy optimum of the user's problem, and
    its duals satisfy the user's KKT conditions."""
    from qpmpc.reference import CvxpyReference

    pb, data = property_problem(1, family, max_horizon=8)
    ref = CvxpyReference(pb, "CLARABEL", SolverOptions(eps_abs=1e-10, eps_rel=1e-10)).solve(data)
    assert ref.status is Status.SOLVED
    s = MPCSolver(pb, "clarabel", options=TIGHT, form=form, scale=True)
    sol = s.solve(data)
    assert isinstance(s.backend, ScaledBackend) and sol.status is Status.SOLVED, sol.message
    assert abs(sol.objective - ref.objective) <= 1e-6 * max(1.0, abs(ref.objective))
    np.testing.assert_allclose(sol.u, ref.u, atol=1e-4 * max(1.0, float(np.abs(ref.u).max())))
    qp = s.backend.qp  # the user's QP, not the scaled one
    assert qp is not s.backend.inner.qp
    r_prim, r_dual = kkt_residuals(qp, sol.z, sol.dual)
    assert r_prim <= 1e-6 * max(1.0, float(np.abs(qp.upper[np.isfinite(qp.upper)]).max()))
    assert r_dual <= 1e-6 * max(1.0, float(np.abs(qp.q).max()))


@pytest.mark.parametrize(("form", "kw"), [("sparse", dict(seed=21, rate=True, hard_y=True)),
                                          ("condensed", dict(seed=22, tracking=True)),
                                          ("sparse", dict(seed=23, tracking=True, lags=(1, 2, 3)))])
def test_updated_scaled_solver_equals_a_fresh_one(form: str, kw: dict[str, object]) -> None:
    """A persistent scaled solver fed step after step (a new model too: A and P values) gives each
    step the answer of a fresh scaled solver; the backend's pattern never changes."""
    pb, data = random_problem(**kw)  # type: ignore[arg-type]
    persistent = MPCSolver(pb, "clarabel", options=TIGHT, form=form, scale=True)
    persistent.solve(data)
    inner = persistent.backend.inner  # type: ignore[attr-defined]
    pattern = (inner.qp.A.indptr.copy(), inner.qp.A.indices.copy(), inner.qp.P.indptr.copy())
    rng = np.random.default_rng(5)
    pb2, _ = random_problem(**{**kw, "seed": int(kw["seed"]) + 100})  # type: ignore[arg-type]
    steps = [random_step(pb, rng), random_step(pb, rng),
             dataclasses.replace(random_step(pb, rng), model=pb2.model), random_step(pb, rng)]
    for step in steps:
        got = persistent.solve(step)
        fresh = MPCSolver(pb, "clarabel", options=TIGHT, form=form, scale=True).solve(step)
        assert got.status is Status.SOLVED and fresh.status is Status.SOLVED, (got.message, fresh.message)
        assert got.objective == pytest.approx(fresh.objective, rel=1e-7, abs=1e-7)
        np.testing.assert_allclose(got.u, fresh.u, atol=1e-5)
    assert np.array_equal(inner.qp.A.indptr, pattern[0]) and np.array_equal(inner.qp.A.indices, pattern[1])
    assert np.array_equal(inner.qp.P.indptr, pattern[2])


def test_osqp_defaults_pass_on_badly_scaled_units_where_the_unscaled_qp_failed() -> None:
    """Outputs in units 10²–10⁴ times smaller: OSQP at its defaults on the unscaled QP stops at
    max_iterations (or inaccurate); on the scaled QP (its default) every one is certified solved."""
    failed_unscaled = 0
    for seed in (0, 1, 4, 5, 7):
        pb, data = property_problem(seed, "units", max_horizon=8)
        plain = MPCSolver(pb, "osqp", scale=False).solve(data)
        failed_unscaled += plain.status is not Status.SOLVED
        s = MPCSolver(pb, "osqp")
        assert isinstance(s.backend, ScaledBackend)  # the default for OSQP
        sol = s.solve(data)
        assert sol.status is Status.SOLVED, (seed, sol.message)
        again = s.solve(data)  # and after an update (warm-started, scaled both ways)
        assert again.status is Status.SOLVED and again.objective == pytest.approx(sol.objective, rel=1e-4)
    assert failed_unscaled >= 4


def test_scale_option_is_checked_and_defaults_by_backend() -> None:
    pb, data = random_problem(2)
    assert not isinstance(MPCSolver(pb, "clarabel").backend, ScaledBackend)
    assert not isinstance(MPCSolver(pb, make_backend("osqp")).backend, ScaledBackend)  # an instance: as given
    assert isinstance(MPCSolver(pb, "osqp").backend, ScaledBackend)
    assert MPCSolver(pb, "osqp").backend_name == "osqp"
    with pytest.raises(ProblemError, match=r"scale: expected True, False or None, got 'yes'"):
        MPCSolver(pb, "osqp", scale="yes")  # type: ignore[arg-type]
    builder = QPBuilder(pb)
    b = ScaledBackend(make_backend("clarabel"))
    with pytest.raises(ProblemError, match=r"call setup\(qp\) before update/solve"):
        b.solve()
    b.setup(builder.build(data))
    assert b.solve().status is Status.SOLVED
