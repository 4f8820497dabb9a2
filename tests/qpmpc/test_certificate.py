"""The certificate behind every "solved", and the statuses of answers a solver must not give."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from qpmpc import QP, MPCSolver, SolverOptions, Status
from qpmpc.backends.clarabel_ import ClarabelBackend
from qpmpc.certificate import Certifier
from qpmpc.errors import OptionError
from qpmpc.solution import Solution

from .conftest import BACKENDS
from .problems import random_problem


def _box_qp() -> QP:
    # min ½(x0² + x1²) - 2 x0 + x1  s.t. 0 ≤ x ≤ 1, x0 + x1 = 1 (equality row)
    P = sp.csc_matrix(np.eye(2))
    A = sp.csc_matrix(np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]))
    return QP(P, np.array([-2.0, 1.0]), A, np.array([0.0, 0.0, 1.0]), np.array([1.0, 1.0, 1.0]))


def test_certificate_accepts_the_optimum_and_rejects_each_kind_of_wrong_answer() -> None:
    qp = _box_qp()
    # optimum x = (1, 0): stationarity Px + q + Aᵀy = 0 with y = (y_box0, y_box1, y_eq)
    x = np.array([1.0, 0.0])
    y = np.array([0.0, -2.0, 1.0])  # gradient (-1, 1): the equality row takes 1, x1's lower bound -2
    c = Certifier(1e-7, 1e-7)
    ok = c.check(qp, x, y)
    assert ok.ok and ok.primal_residual <= 1e-12 and ok.dual_residual <= 1e-12 and abs(ok.gap) <= 1e-12
    bad_box = c.check(qp, np.array([1.1, -0.1]), y)
    assert not bad_box.ok and "row" in bad_box.reason and bad_box.primal_residual == pytest.approx(0.1)
    bad_dual = c.check(qp, x, np.array([0.0, 0.0, 1.0]))
    assert not bad_dual.ok and "dual residual" in bad_dual.reason
    # a feasible, stationary-looking but suboptimal pair: the gap gives it away
    # (0.5, 0.5) with y = (0, -3, 1.5) is feasible and stationary, but x1's lower bound is not active
    sub = c.check(qp, np.array([0.5, 0.5]), np.array([0.0, -3.0, 1.5]))
    assert not sub.ok and "gap" in sub.reason and sub.gap == pytest.approx(1.5)


def test_multiplier_on_an_absent_side_is_not_trusted() -> None:
    P = sp.csc_matrix(np.eye(1))
    qp = QP(P, np.array([1.0]), sp.csc_matrix(np.eye(1)), np.array([0.0]), np.array([np.inf]))
    c = Certifier(1e-8, 1e-8)
    assert c.check(qp, np.array([0.0]), np.array([-1.0])).ok
    # claiming the optimum x = -1 (unconstrained) with an upper-side multiplier on u = +inf
    r = c.check(qp, np.array([0.0]), np.array([1.0]))
    assert not r.ok


@pytest.mark.parametrize("backend", BACKENDS)
def test_every_solved_answer_carries_its_certificate(backend: str) -> None:
    pb, data = random_problem(3, rate=True, hard_y=True)
    sol = MPCSolver(pb, backend, options=SolverOptions(eps_abs=1e-7, eps_rel=1e-7)).solve(data)
    assert sol.status is Status.SOLVED, sol.message
    assert np.isfinite(sol.duality_gap) and sol.primal_residual <= 1e-5 and sol.dual_residual <= 1e-5


def test_a_wrong_solved_becomes_inaccurate() -> None:
    """OSQP stopped after 2 iterations at a loose tolerance calls it solved; the certificate at the
    tolerance we asked for does not."""
    pb, data = random_problem(5, rate=True)
    loose = SolverOptions(eps_abs=1e-7, eps_rel=1e-7, backend_options={"eps_abs": 1.0, "eps_rel": 1.0})
    sol = MPCSolver(pb, "osqp", options=loose).solve(data)
    assert sol.status is Status.INACCURATE and "certificate" in sol.message
    raw = MPCSolver(pb, "osqp", options=loose, certify=False).solve(data)
    assert raw.status is Status.SOLVED and np.isnan(raw.duality_gap)


def test_osqp_refused_update_is_an_error_never_the_last_plan() -> None:
    pb, data = random_problem(7, inf_bounds=False)
    s = MPCSolver(pb, "osqp", options=SolverOptions(eps_abs=1e-7, eps_rel=1e-7))
    first = s.solve(data)
    assert first.status is Status.SOLVED
    N, nu = pb.horizon, pb.nu
    extreme = type(data)(**{**data.__dict__, "u_min": np.full((N, nu), 1e31), "u_max": np.full((N, nu), 2e31)})
    bad = s.solve(extreme)
    assert bad.status is Status.ERROR and np.isnan(bad.u).all(), bad.message
    again = s.solve(data)  # the next step sets the solver up afresh
    assert again.status is Status.SOLVED
    np.testing.assert_allclose(again.u, first.u, atol=1e-5)
    fresh = MPCSolver(pb, "osqp").solve(extreme)  # a fresh OSQP raises at setup: a status here
    assert fresh.status is Status.ERROR and np.isnan(fresh.u).all()


def test_daqp_semidefinite_problem_is_solved_right() -> None:
    """R absent: a singular Hessian in the sparse form; DAQP with its own proximal default."""
    from qpmpc import MPCProblem
    from qpmpc.reference import CvxpyReference

    pb0, data = random_problem(11, ny=2, nu=3, N=12)
    pb = MPCProblem(pb0.model, pb0.horizon, pb0.soft_outputs, c_u=pb0.c_u, c_y=pb0.c_y, R=None,
                    gamma=pb0.gamma, rho=pb0.rho, u_min=pb0.u_min, u_max=pb0.u_max, y_lo=pb0.y_lo, y_hi=pb0.y_hi)
    ref = CvxpyReference(pb, "CLARABEL", SolverOptions(eps_abs=1e-10, eps_rel=1e-10)).solve(data)
    for form in ("sparse", "condensed"):
        sol = MPCSolver(pb, "daqp", form=form).solve(data)
        assert sol.status is Status.SOLVED, (form, sol.message)
        assert abs(sol.objective - ref.objective) <= 1e-6 * max(1.0, abs(ref.objective)), form


@pytest.mark.parametrize(
    ("backend", "options", "pattern"),
    [
        ("piqp", SolverOptions(time_limit_s=1.0), r"time_limit_s: piqp cannot honour"),
        ("qpsolvers:piqp", SolverOptions(time_limit_s=1.0), r"time_limit_s: qpsolvers:piqp cannot honour"),
        ("qpsolvers:daqp", SolverOptions(time_limit_s=1.0), r"time_limit_s: qpsolvers:daqp"),
        ("qpsolvers:proxqp", SolverOptions(time_limit_s=1.0), r"time_limit_s: qpsolvers:proxqp"),
        ("qpsolvers:scs", SolverOptions(time_limit_s=1.0), r"time_limit_s: qpsolvers:scs"),
        ("qpsolvers:highs", SolverOptions(max_iter=10), r"max_iter: highs cannot honour"),
        ("qpsolvers:clarabel", SolverOptions(backend_options={"tol_gap_abz": 1e-3}), r"unknown clarabel setting"),
        ("qpsolvers:highs", SolverOptions(backend_options={"time_limt": 1.0}), r"unknown highs setting"),
        ("osqp", SolverOptions(backend_options={"alpha": "x"}), r"backend_options\['alpha'\]: expected a number"),
    ],
)
def test_options_a_backend_cannot_honour_are_refused_by_name(
    backend: str, options: SolverOptions, pattern: str
) -> None:
    import importlib.util

    if backend.startswith("qpsolvers:"):
        qps = pytest.importorskip("qpsolvers")
        if backend.split(":")[1] not in qps.available_solvers:
            pytest.skip(f"{backend} not installed")
    elif importlib.util.find_spec(backend) is None:
        pytest.skip(f"{backend} not installed")
    pb, data = random_problem(2)
    with pytest.raises(OptionError, match=pattern):
        MPCSolver(pb, backend, options=options).solve(data)


def test_daqp_time_limit_is_honoured_as_a_status() -> None:
    pytest.importorskip("daqp")
    pb, data = random_problem(4, ny=3, nu=3, N=8)
    sol = MPCSolver(pb, "daqp", options=SolverOptions(time_limit_s=1e-9), form="condensed").solve(data)
    assert sol.status in (Status.TIME_LIMIT, Status.SOLVED)
    assert sol.status is Status.SOLVED or np.isnan(sol.u).all()


def test_solution_of_keeps_its_positional_order() -> None:
    nan = np.full((1, 1), np.nan)
    values = (Status.ERROR, float("nan"), nan, nan, nan, 0, 0.0, 0.0, 0.0, float("nan"), float("nan"), "x",
              np.zeros(1), np.zeros(1), "msg")
    a = Solution.of(*values)
    assert a.message == "msg" and np.isnan(a.duality_gap)
    b = Solution.of(*values, 0.5)
    assert b.duality_gap == 0.5
    with pytest.raises(TypeError, match="expected 14 to 16 values"):
        Solution.of(*values[:10])


def test_common_case_agrees_with_the_full_tests_and_follows_new_values() -> None:
    """The one-product common case accepts only what the full row-wise tests accept; new values of
    ``A``/``P`` on the same pattern (an LTV step), an explicit zero that gets a value included, are taken up."""
    from qpmpc.build import QPBuilder

    pb, data = random_problem(8, rate=True, hard_y=True)
    qp = QPBuilder(pb).build(data)
    ref = MPCSolver(pb, "clarabel", options=SolverOptions(eps_abs=1e-10, eps_rel=1e-10), certify=False).solve(data)
    assert ref.status is Status.SOLVED
    c = Certifier(1e-7, 1e-7)
    rng = np.random.default_rng(0)
    for scale in (0.0, 1e-9, 1e-7, 1e-6, 1e-4):
        x = ref.z + scale * rng.standard_normal(ref.z.shape)
        y = ref.dual + scale * rng.standard_normal(ref.dual.shape)
        fast = c.check(qp, x, y)
        full = c._full_check(qp, x, y)  # noqa: SLF001
        assert fast.ok == full.ok, (scale, fast, full)
        if fast.ok:
            assert fast.primal_residual == pytest.approx(full.primal_residual, abs=1e-12)
    assert c.check(qp, ref.z, ref.dual).ok
    # new values on the same pattern: the same answer is now wrong, and the certificate sees it
    A2 = sp.csc_matrix((qp.A.data * 1.01, qp.A.indices, qp.A.indptr), shape=qp.A.shape)
    assert not c.check(qp.with_vectors(A_values=A2.data), ref.z, ref.dual).ok
    assert c.check(qp, ref.z, ref.dual).ok  # and back
    # an explicit zero of P (left out of the product) that later gets a value
    Pd = qp.P.data.copy()
    Pd[:] = 0.0
    Pz = sp.csc_matrix((Pd, qp.P.indices, qp.P.indptr), shape=qp.P.shape)
    c2 = Certifier(1e-7, 1e-7)
    assert not c2.check(QP.unchecked(Pz, qp.q, qp.A, qp.lower, qp.upper, qp.equality, qp.offset), ref.z, ref.dual).ok
    assert c2.check(qp, ref.z, ref.dual).ok


def test_each_side_of_a_row_is_judged_at_its_own_size() -> None:
    """A row in [-0.82, 0.198] broken by 1.44e-5 at its upper side fails at eps 1e-6 (tolerance
    10·(1e-6 + 1e-6·0.198)); the far lower bound must not widen it to 10·(1e-6 + 1e-6·0.82)."""
    qp = QP(sp.csc_matrix(np.eye(1)), np.array([-0.3]), sp.csc_matrix(np.eye(1)), np.array([-0.82]), np.array([0.198]))
    c = Certifier(1e-6, 1e-6)
    x = np.array([0.198 + 1.44e-5])
    y = np.array([0.3 - x[0]])  # stationary: x + q + y = 0
    bad = c.check(qp, x, y)
    assert not bad.ok and "row 0" in bad.reason, bad
    x_ok = np.array([0.198 + 1.0e-5])
    assert c.check(qp, x_ok, np.array([0.3 - x_ok[0]])).ok


def test_new_values_of_A_are_certified_as_by_a_fresh_certifier() -> None:
    # an SQP solver's QP takes new values of A every solve: the certificate must judge the new matrix
    qp = _box_qp()
    c = Certifier(1e-7, 1e-7)
    assert c.check(qp, np.array([1.0, 0.0]), np.array([0.0, -2.0, 1.0])).ok
    rng = np.random.default_rng(3)
    for _ in range(4):
        new = qp.with_vectors(A_values=qp.A.data * rng.uniform(0.5, 2.0, qp.A.nnz))
        b = ClarabelBackend(SolverOptions(eps_abs=1e-9, eps_rel=1e-9))
        b.setup(new)
        r = b.solve()
        for x, y in ((r.x, r.y), (r.x + 0.05, r.y), (r.x, r.y * 1.5)):
            mine, fresh = c.check(new, x, y), Certifier(1e-7, 1e-7).check(new, x, y)
            assert mine.ok == fresh.ok and mine.reason == fresh.reason
            assert mine.primal_residual == pytest.approx(fresh.primal_residual, rel=1e-12, abs=1e-15)
            assert mine.dual_residual == pytest.approx(fresh.dual_residual, rel=1e-12, abs=1e-15)
        assert c.check(new, r.x, r.y).ok
        assert not c.check(new, r.x + 0.05, r.y).ok
