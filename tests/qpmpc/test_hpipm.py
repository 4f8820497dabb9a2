"""The HPIPM backend (stage-wise OCP form): agreement with the cvxpy reference, duals, updates, statuses.

Skipped when libhpipm is not built (scripts/build_hpipm.sh builds it; scripts/bootstrap.sh runs that
when a compiler is present).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from qpmpc import MPCSolver, SolverOptions, Status, kkt_residuals
from qpmpc.errors import ProblemError
from qpmpc.reference import CvxpyReference

from .conftest import needs_cvxpy
from .problems import mpc_cost, problems, random_problem, random_step

hpipm_ = pytest.importorskip("qpmpc.backends.hpipm_")
pytestmark = pytest.mark.skipif(not hpipm_.available(), reason="libhpipm not built (run scripts/build_hpipm.sh)")

TIGHT = SolverOptions(eps_abs=1e-10, eps_rel=1e-10, max_iter=200)
BALANCE = SolverOptions(eps_abs=1e-10, eps_rel=1e-10, max_iter=200, backend_options={"mode": "balance"})
REF = SolverOptions(eps_abs=1e-10, eps_rel=1e-10)


def _solver(pb, options=TIGHT, **kw):  # type: ignore[no-untyped-def]
    return MPCSolver(pb, "hpipm", options=options, **kw)


def _assert_agree(sol, ref, pb, data, label):  # type: ignore[no-untyped-def]
    assert sol.status is Status.SOLVED, f"{label}: {sol.status} {sol.message}"
    scale = max(1.0, abs(ref.objective))
    assert abs(sol.objective - ref.objective) <= 1e-5 * scale, f"{label}: objective {sol.objective} vs {ref.objective}"
    du = np.max(np.abs(sol.u - ref.u))
    assert du <= 1e-4, f"{label}: inputs differ by {du} ({sol.message})"
    assert abs(mpc_cost(pb, data, sol.u, sol.y, sol.slack) - sol.objective) <= 1e-6 * scale


@needs_cvxpy
@pytest.mark.parametrize("options", [TIGHT, BALANCE], ids=["speed", "balance"])
@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=problems())
def test_hpipm_agrees_with_cvxpy(options: SolverOptions, case) -> None:  # type: ignore[no-untyped-def]
    pb, data = case
    ref = CvxpyReference(pb, "CLARABEL", REF).solve(data)
    assert ref.status is Status.SOLVED
    _assert_agree(_solver(pb, options).solve(data), ref, pb, data, "hpipm")


@settings(max_examples=15, deadline=None)
@given(case=problems())
def test_hpipm_duals_satisfy_kkt(case) -> None:  # type: ignore[no-untyped-def]
    """The QP duals recovered from HPIPM's stage multipliers satisfy stationarity in our sign convention."""
    pb, data = case
    s = _solver(pb)
    sol = s.solve(data)
    assert sol.status is Status.SOLVED, sol.message
    qp = s.backend.qp
    r_prim, r_dual = kkt_residuals(qp, sol.z, sol.dual)
    scale = max(1.0, float(np.abs(qp.q).max()))
    assert r_prim <= 1e-6 * scale
    assert r_dual <= 1e-5 * scale


@needs_cvxpy
@pytest.mark.parametrize("warm_start", ["shift", "none"])
def test_receding_horizon_value_updates(warm_start: str) -> None:
    """One persistent solver over changing step data (vectors only) agrees with a fresh reference each step."""
    pb, data = random_problem(3, ny=2, nu=3, lags=(2, 2, 1), N=8, tracking=True, rate=True)
    rng = np.random.default_rng(7)
    s = _solver(pb, warm_start=warm_start)
    ref = CvxpyReference(pb, "CLARABEL", REF)
    for step in range(4):
        d = data if step == 0 else random_step(pb, rng)
        _assert_agree(s.solve(d), ref.solve(d), pb, d, f"step {step}")


@needs_cvxpy
def test_new_model_values_update_the_stage_matrices() -> None:
    """An LTV model in the step data (SQP-like) rewrites A_k, B_k on the same dimensions."""
    pb, data = random_problem(5, ny=2, nu=2, lags=(2, 1, 1), N=5, ltv=True)
    s = _solver(pb)
    s.solve(data)
    m = pb.model
    model = type(m)(m.A * 0.8, m.B * 1.2, m.C, m.e)
    d2 = type(data)(data.y_past, data.u_past, data.d_forecast, data.d_past, c_u=data.c_u, y_lo=data.y_lo,
                    y_hi=data.y_hi, model=model)
    _assert_agree(s.solve(d2), CvxpyReference(pb, "CLARABEL", REF).solve(d2), pb, d2, "new model")


def test_max_iterations_is_not_solved() -> None:
    pb, data = random_problem(1, N=6)
    sol = _solver(pb, options=SolverOptions(eps_abs=1e-12, eps_rel=1e-12, max_iter=1)).solve(data)
    assert sol.status is Status.MAX_ITERATIONS
    assert np.isnan(sol.u).all()


def test_status_table_covers_every_hpipm_status() -> None:
    """SUCCESS is the only status reported as solved; a minimum-step exit never is."""
    table = hpipm_._STATUS
    assert set(table) == {0, 1, 2, 3, 4}
    assert [k for k, (st, _) in table.items() if st is Status.SOLVED] == [0]
    assert table[2][0] is not Status.SOLVED


def test_unbound_backend_and_condensed_form_are_refused() -> None:
    pb, data = random_problem(2, N=4)
    with pytest.raises(ProblemError, match="layout"):
        hpipm_.HPIPMBackend(TIGHT).setup(MPCSolver(pb, "osqp").builder.build(data))
    b = hpipm_.HPIPMBackend(TIGHT)
    with pytest.raises(ProblemError, match="sparse"):
        b.bind(MPCSolver(pb, "osqp", form="condensed").builder.layout)
    with pytest.raises(ProblemError, match="sparse"):
        MPCSolver(pb, "hpipm", form="condensed")


def test_mpc_solver_by_name_binds_the_layout() -> None:
    """``MPCSolver`` hands the builder's layout over (Backend.bind), to a backend by name or given."""
    pb, data = random_problem(3, N=6)
    by_name = MPCSolver(pb, "hpipm", options=TIGHT).solve(data)
    wrapped = MPCSolver(pb, hpipm_.HPIPMBackend(TIGHT)).solve(data)
    assert by_name.status is Status.SOLVED and wrapped.status is Status.SOLVED
    np.testing.assert_allclose(by_name.u, wrapped.u, atol=1e-9)


def test_unknown_backend_option_is_named() -> None:
    with pytest.raises(TypeError, match="nonsense"):
        hpipm_.HPIPMBackend(SolverOptions(backend_options={"nonsense": 1}))
    with pytest.raises(ProblemError, match="mode"):
        hpipm_.HPIPMBackend(SolverOptions(backend_options={"mode": "fastest"}))


def test_square_root_riccati_success_with_large_residuals_is_not_solved() -> None:
    """HPIPM's absolute mode with its square-root Riccati recursion can stop on the duality measure alone
    with a huge stationarity residual (an output without any Hessian): that is never reported as solved."""
    pb, data = random_problem(11, ny=3, nu=2, lags=(1, 1, 1), N=6)
    opts = SolverOptions(eps_abs=1e-10, eps_rel=1e-10, backend_options={"mode": "speed_abs", "ric_alg": 1})
    s = _solver(pb, opts)
    sol = s.solve(data)
    res_stat = float(sol.message.split("res stat ")[1].split(",")[0])
    qp = s.backend.qp
    assert (sol.status is Status.SOLVED) == (res_stat <= 1e-5 * max(1.0, float(np.abs(qp.q).max())))


def test_registered_by_name_when_the_library_loads() -> None:
    from qpmpc.backends import available_backends, make_backend

    assert "hpipm" in available_backends()
    b = make_backend("hpipm", TIGHT)
    assert isinstance(b, hpipm_.HPIPMBackend) and b.supports_warm_start


def _assemble(backend, costs, n):  # type: ignore[no-untyped-def]
    """The QP Hessian (without the slacks) from the stage blocks (R_k, Q_k, S_k)."""
    P = np.zeros((n, n))
    for k, (R, Q, S) in enumerate(costs):
        xk, uk = backend._xs[k], backend._us[k]
        P[np.ix_(uk, uk)] += R
        P[np.ix_(xk, xk)] += Q
        P[np.ix_(uk, xk)] += S
        P[np.ix_(xk, uk)] += S.T
    return P


@pytest.mark.parametrize("split", [True, False])
def test_stage_blocks_sum_to_the_hessian(split: bool) -> None:
    """Either split of P between the stages sums to P; with a diagonal move weight every stage block
    of the split is PSD (the square-root recursion's condition), and without it some block is not."""
    from qpmpc.examples import building_problem

    sc = building_problem(2, 3, 6, seed=4)
    s = _solver(sc.problem)
    s.solve(sc.step_data(0, *sc.initial_history()))
    b = s.backend
    Pf = b.qp.full_P().toarray()
    costs, psd = b._stage_costs(b.qp.full_P().tocsr(), split=split)
    slack = b._kind == 2
    np.testing.assert_allclose(_assemble(b, costs, b.qp.n)[np.ix_(~slack, ~slack)], Pf[np.ix_(~slack, ~slack)],
                               atol=1e-12)
    assert psd is split
    assert b._ric == 1


@settings(max_examples=10, deadline=None)
@given(case=problems())
def test_square_root_and_classical_recursions_agree(case) -> None:  # type: ignore[no-untyped-def]
    """The default (square-root recursion where the stage blocks allow it, the classical one as the
    repeat) and the classical recursion alone give the same plan."""
    pb, data = case
    a = _solver(pb).solve(data)
    opts = SolverOptions(eps_abs=1e-10, eps_rel=1e-10, max_iter=200, backend_options={"ric_alg": 0})
    b = _solver(pb, opts).solve(data)
    assert a.status is Status.SOLVED and b.status is Status.SOLVED, (a.message, b.message)
    scale = max(1.0, abs(b.objective))
    assert abs(a.objective - b.objective) <= 1e-7 * scale
    np.testing.assert_allclose(a.u, b.u, atol=1e-5)


def test_direct_vector_writes_equal_the_setters() -> None:
    """A step's vectors written by one scatter into HPIPM's memory leave it exactly as HPIPM's setters do."""
    pb, data = random_problem(6, ny=2, nu=3, lags=(2, 2, 1), N=7, tracking=True, rate=True, hard_y=True)
    s = _solver(pb)
    s.solve(data)
    b = s.backend
    assert b._direct is not None
    s.solve(random_step(pb, np.random.default_rng(3)))
    b._load_vectors(b.qp)  # the solve uses the last row of the stage matrices as scratch: write again
    direct = b._mem.copy()
    fast = b._direct
    b._mem[fast[0]] = np.nan  # every place the scatter writes (the memory also holds HPIPM's own pointers)
    b._direct = None
    b._load_vectors(b.qp)
    b._direct = fast
    np.testing.assert_array_equal(b._mem, direct)


@needs_cvxpy
def test_updated_solver_equals_a_fresh_one() -> None:
    """Receding-horizon steps through the value updates give the plan of a solver set up on that step alone."""
    from qpmpc.examples import building_problem

    sc = building_problem(3, 5, 12, seed=2)
    s = _solver(sc.problem)
    for k, (d, _) in enumerate(sc.closed_loop(5, lambda d: s.solve(d).u[0])):
        if k == 0:
            continue
        updated = s.solve(d)
        fresh = _solver(sc.problem).solve(d)
        assert updated.status is Status.SOLVED and fresh.status is Status.SOLVED
        assert abs(updated.objective - fresh.objective) <= 1e-7 * max(1.0, abs(fresh.objective))
        np.testing.assert_allclose(updated.u, fresh.u, atol=1e-6)


def test_refine_continues_at_tighter_tolerances_and_restores_them() -> None:
    """``refine`` (called when our certificate rejects an answer) solves again from the returned solution at a
    tenth of the tolerances; the tolerances are restored afterwards."""
    pb, data = random_problem(3, ny=2, nu=2, N=8, rate=True)
    opts = SolverOptions(eps_abs=1e-5, eps_rel=1e-5)
    s = _solver(pb, opts, warm_start="none")
    first = s.solve(data)
    again = s.backend.refine()
    assert first.status is Status.SOLVED and again is not None and again.status is Status.SOLVED
    qp = s.backend.qp
    scale = max(1.0, float(np.abs(qp.q).max()))
    assert max(kkt_residuals(qp, again.x, again.y)) <= 1e-5 * scale
    assert s.backend.solve().iterations == first.iterations  # a cold solve at the restored tolerances


@needs_cvxpy
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_tailored_initial_point_with_finite_bounds_agrees(seed: int) -> None:
    """Where every bound is finite HPIPM starts from its point tailored to soft constraints
    (``var_init_scheme=1``); the answer is the reference's, as from the default start."""
    pb, data = random_problem(seed, ny=3, nu=2, lags=(2, 1, 1), N=10, tracking=bool(seed % 2), rate=seed > 1,
                              inf_bounds=False)
    ref = CvxpyReference(pb, "CLARABEL", REF).solve(data)
    s = _solver(pb)
    tailored = s.solve(data)
    assert all(m.buf.all() for m in s.backend.f_mask.values())  # no absent side: the tailored start ran
    plain = _solver(pb, SolverOptions(eps_abs=1e-10, eps_rel=1e-10, max_iter=200,
                                      backend_options={"var_init_scheme": 0})).solve(data)
    _assert_agree(tailored, ref, pb, data, "tailored start")
    _assert_agree(plain, ref, pb, data, "default start")
