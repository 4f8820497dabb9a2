"""QP builder contracts: dynamics, objective, fixed pattern, forms, dropped infinite bounds."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from qpmpc import (
    ARXModel,
    MPCProblem,
    MPCSolver,
    ProblemError,
    QPBuilder,
    SolverOptions,
    StepData,
)
from qpmpc.problem import ResolvedStep

from .problems import mpc_cost, random_problem, random_step

CASES = [
    dict(seed=1),
    dict(seed=2, lags=(3, 1, 2), ny=3, nu=1, nd=2, rate=True),
    dict(seed=3, lags=(1, 3, 1), tracking=True, hard_y=True),
    dict(seed=4, ltv=True, rate=True, tracking=True),
    dict(seed=5, nd=0, N=1),
]


def _point(b: QPBuilder, pb: MPCProblem, data: StepData, rng: np.random.Generator):  # type: ignore[no-untyped-def]
    """A random input plan, its simulated outputs and slacks, and the QP vector z."""
    st = ResolvedStep.from_data(pb, data)
    u = rng.uniform(-1, 1, (pb.horizon, pb.nu))
    y = st.model.simulate(st.y_past, st.u_past, st.d_past, u, st.d)
    s = rng.uniform(0, 1, (pb.horizon, pb.ns))
    z = np.zeros(b.layout.n)
    z[b.layout.u_idx] = u
    z[b.layout.s_idx] = s
    if b.layout.y_idx is not None:
        z[b.layout.y_idx] = y
    return u, y, s, z


@pytest.mark.parametrize("form", ["sparse", "condensed"])
@pytest.mark.parametrize("kw", CASES)
def test_objective_and_dynamics_match_direct_formulas(kw, form) -> None:  # type: ignore[no-untyped-def]
    pb, data = random_problem(**kw)
    b = QPBuilder(pb, form)
    qp = b.build(data)
    u, y, s, z = _point(b, pb, data, np.random.default_rng(0))
    assert qp.objective(z) == pytest.approx(mpc_cost(pb, data, u, y, s), rel=1e-10, abs=1e-10)
    uu, yy, ss = b.split(z, b.vectors(data))
    np.testing.assert_allclose(yy, y, atol=1e-10)
    if form == "sparse":
        dyn = b.layout.rows["dynamics"]
        np.testing.assert_allclose((qp.A @ z)[dyn], qp.lower[dyn], atol=1e-10)
        assert np.array_equal(qp.lower[dyn], qp.upper[dyn]) and qp.equality[dyn].all()


@pytest.mark.parametrize("kw", CASES)
def test_sparse_and_condensed_forms_agree(kw) -> None:  # type: ignore[no-untyped-def]
    pb, data = random_problem(**kw)
    opts = SolverOptions(eps_abs=1e-10, eps_rel=1e-10)
    a = MPCSolver(pb, "clarabel", options=opts, form="sparse").solve(data)
    c = MPCSolver(pb, "clarabel", options=opts, form="condensed").solve(data)
    assert a.objective == pytest.approx(c.objective, rel=1e-7, abs=1e-8)
    np.testing.assert_allclose(a.u, c.u, atol=1e-6)
    np.testing.assert_allclose(a.y, c.y, atol=1e-6)


@pytest.mark.parametrize("form", ["sparse", "condensed"])
def test_pattern_fixed_and_step_changes_only_vectors(form) -> None:  # type: ignore[no-untyped-def]
    pb, d1 = random_problem(7, tracking=True, rate=True)
    d2 = random_step(pb, np.random.default_rng(99))
    b = QPBuilder(pb, form)
    q1, q2 = b.build(d1), b.build(d2)
    for M1, M2 in ((q1.A, q2.A), (q1.P, q2.P)):
        assert np.array_equal(M1.indptr, M2.indptr) and np.array_equal(M1.indices, M2.indices)
        np.testing.assert_array_equal(M1.data, M2.data)  # an LTI step changes no matrix value
    assert not np.allclose(q1.q, q2.q)
    assert not np.allclose(np.nan_to_num(q1.lower), np.nan_to_num(q2.lower))


def test_ltv_model_changes_only_A_values() -> None:
    pb, data = random_problem(8, ltv=True)
    b = QPBuilder(pb)
    _, other = random_problem(9, ltv=True)  # same sizes, other coefficients
    pb2, _ = random_problem(9, ltv=True)
    data2 = StepData(data.y_past, data.u_past, data.d_forecast, data.d_past, model=pb2.model)
    q1, q2 = b.build(data), b.build(data2)
    assert np.array_equal(q1.A.indices, q2.A.indices) and np.array_equal(q1.A.indptr, q2.A.indptr)
    assert not np.allclose(q1.A.data, q2.A.data)
    fresh = QPBuilder(MPCProblem(pb2.model, pb.horizon, pb.soft_outputs, c_u=pb.c_u, c_y=pb.c_y, R=pb.R, gamma=pb.gamma,
                                 rho=pb.rho, u_min=pb.u_min, u_max=pb.u_max, y_lo=pb.y_lo, y_hi=pb.y_hi)).build(data)
    np.testing.assert_allclose(q2.A.toarray(), fresh.A.toarray(), atol=0)


def test_infinite_bounds_are_dropped_not_replaced() -> None:
    pb, data = random_problem(10, ny=2, nu=3, N=5)
    qp = QPBuilder(pb).build(data)
    finite = np.concatenate([qp.lower[np.isfinite(qp.lower)], qp.upper[np.isfinite(qp.upper)]])
    assert np.abs(finite).max() < 1e3  # no big-number stand-ins for infinity
    lay = QPBuilder(pb).layout
    n_box = int((np.isfinite(pb.u_min) | np.isfinite(pb.u_max)).sum())
    assert lay.rows["input_box"].size == n_box
    assert lay.rows["soft_upper"].size == int(np.isfinite(pb.y_hi).sum()) < pb.horizon * pb.ns
    # every row has at least one finite side
    assert (np.isfinite(qp.lower) | np.isfinite(qp.upper)).all()


def test_variables_are_ordered_stage_by_stage() -> None:
    pb, _ = random_problem(11, ny=2, nu=2, N=4)
    lay = QPBuilder(pb).layout
    w = pb.nu + pb.ny + pb.ns
    for t in range(pb.horizon):
        stage = np.concatenate([lay.u_idx[t], lay.y_idx[t], lay.s_idx[t]])
        np.testing.assert_array_equal(np.sort(stage), np.arange(t * w, (t + 1) * w))


def test_slack_penalty_equals_relu_penalty() -> None:
    """At the optimum s = max(y_lo - y, y - y_hi, 0): γ·s is the paper's ReLU penalty."""
    m = ARXModel(A=[[[0.8]]], B=[[[1.0]]], C=[[[0.0]]])
    # the input cannot reach the comfort band, so the slacks are active
    pb = MPCProblem(m, 6, soft_outputs=(0,), c_u=0.1, R=[[0.01]], gamma=3.0, rho=0.0, u_min=0.0, u_max=1.0,
                    y_lo=[[21.0], [21.0], [21.0], [15.0], [15.0], [15.0]],
                    y_hi=[[24.0], [24.0], [24.0], [16.0], [16.0], [16.0]])
    data = StepData([[10.0]], [[0.0]], np.zeros((6, 1)))
    sol = MPCSolver(pb, "clarabel", options=SolverOptions(eps_abs=1e-10, eps_rel=1e-10)).solve(data)
    y = sol.y[:, 0]
    relu = np.maximum(pb.y_lo[:, 0] - y, 0) + np.maximum(y - pb.y_hi[:, 0], 0)
    np.testing.assert_allclose(sol.slack[:, 0], relu, atol=1e-7)
    assert relu.sum() > 1.0  # the test is not vacuous
    relu_cost = float(np.sum(0.1 * sol.u) + 0.01 * np.sum(np.diff(np.r_[0.0, sol.u[:, 0]]) ** 2) + 3.0 * relu.sum())
    assert sol.objective == pytest.approx(relu_cost, rel=1e-7)


def test_changing_which_bounds_exist_is_rejected() -> None:
    pb, data = random_problem(12)
    b = QPBuilder(pb)
    bad = np.array(pb.u_max)
    bad[2, 1] = np.inf
    with pytest.raises(ProblemError, match=r"u_max\[2, 1\]: expected a finite value.*got inf"):
        b.build(StepData(data.y_past, data.u_past, data.d_forecast, data.d_past, u_max=bad))


@pytest.mark.parametrize("kw", CASES + [dict(seed=13, tracking=True, rate=True, hard_y=True, inf_bounds=True)])
@pytest.mark.parametrize("form", ["sparse", "condensed"])
def test_fast_step_path_equals_direct_vectors(kw, form) -> None:  # type: ignore[no-untyped-def]
    """The affine per-step map gives the same vectors as the direct formulas."""
    pb, data = random_problem(**kw)
    b = QPBuilder(pb, form)
    rng = np.random.default_rng(5)
    for d in (data, random_step(pb, rng), random_step(pb, rng)):
        fast, _ = b.step_vectors(d)
        slow = b.vectors(ResolvedStep.from_data(pb, d))
        np.testing.assert_allclose(fast.q, slow.q, rtol=1e-10, atol=1e-10)
        np.testing.assert_array_equal(np.isinf(fast.lower), np.isinf(slow.lower))
        np.testing.assert_allclose(fast.lower, slow.lower, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(fast.upper, slow.upper, rtol=1e-10, atol=1e-10)
        assert fast.offset == pytest.approx(slow.offset, rel=1e-10, abs=1e-10)
        if form == "condensed":
            np.testing.assert_allclose(fast.psi, slow.psi, rtol=1e-12, atol=1e-12)


def test_fast_path_rejects_what_the_slow_path_rejects() -> None:
    pb, data = random_problem(14)
    b = QPBuilder(pb)
    bad = np.array(data.y_lo)
    bad[0, 0] = np.nan
    with pytest.raises(ProblemError, match=r"y_lo"):
        b.step_vectors(StepData(data.y_past, data.u_past, data.d_forecast, data.d_past, y_lo=bad))
    lo = np.where(np.isfinite(pb.u_min), pb.u_max + 1.0, -np.inf)
    with pytest.raises(ProblemError, match=r"u_min/u_max: expected u_min <= u_max"):
        b.step_vectors(StepData(data.y_past, data.u_past, data.d_forecast, data.d_past, u_min=lo))


@pytest.mark.parametrize("form", ["sparse", "condensed"])
def test_new_model_direct_vectors_equal_the_cached_map(form) -> None:  # type: ignore[no-untyped-def]
    """A model seen once takes the direct formulas; seen again, the affine map: same vectors."""
    pb, data = random_problem(8, ltv=True)
    pb2, _ = random_problem(9, ltv=True)
    b = QPBuilder(pb, form)
    step = StepData(data.y_past, data.u_past, data.d_forecast, data.d_past, model=pb2.model)
    first = b.vectors(step)  # direct
    assert not b._maps or next(iter(b._maps.values()))[0] is not pb2.model  # noqa: SLF001
    b.vectors(step)  # second use in a row: builds the map
    assert next(iter(b._maps.values()))[0] is pb2.model  # noqa: SLF001
    third = b.vectors(step)
    for name in ("q", "lower", "upper"):
        np.testing.assert_allclose(getattr(first, name), getattr(third, name), rtol=1e-12, atol=1e-12)
    assert first.offset == pytest.approx(third.offset, rel=1e-12, abs=1e-12)


def _all_fields_step(pb: MPCProblem, rng: np.random.Generator, **drop: bool) -> StepData:
    """A step providing every optional field (``drop`` leaves some at the problem's default)."""
    m, N = pb.model, pb.horizon
    base = random_step(pb, rng)
    fields = dict(
        y_past=base.y_past, u_past=base.u_past, d_forecast=base.d_forecast, d_past=base.d_past, c_u=base.c_u,
        c_y=rng.uniform(-1, 1, (N, m.ny)), y_lo=base.y_lo, y_hi=base.y_hi,
        u_min=np.where(np.isfinite(pb.u_min), pb.u_min - 0.1, pb.u_min), u_max=pb.u_max + 0.2,
        gamma=rng.uniform(0.5, 3.0, pb.gamma.shape), y_ref=base.y_ref,
    )
    for k, v in drop.items():
        if v:
            fields[k] = None
    return StepData(**fields)


@pytest.mark.parametrize("form", ["sparse", "condensed"])
@pytest.mark.parametrize("drop", [{}, dict(c_y=True, gamma=True), dict(u_min=True, y_hi=True, d_past=True),
                                  dict(c_u=True, y_lo=True, u_max=True)])
@pytest.mark.parametrize("kw", [dict(seed=31), dict(seed=32, tracking=True, rate=True, hard_y=True, lags=(1, 2, 3))])
def test_fast_path_for_every_combination_of_provided_fields(kw, drop, form) -> None:  # type: ignore[no-untyped-def]
    """Each combination of provided fields compiles its own map; all equal the direct formulas,
    and the fast path is really taken (plain float arrays)."""
    pb, _ = random_problem(**kw)
    b = QPBuilder(pb, form)
    rng = np.random.default_rng(3)
    for _ in range(2):
        d = _all_fields_step(pb, rng, **drop)
        if drop.get("d_past") and (pb.model.r - 1) * pb.model.nd:
            # a missing disturbance history is refused by name on both paths (issue 22), never zeros
            assert b._fast_vectors(d) is None  # noqa: SLF001
            with pytest.raises(ProblemError, match=r"d_past: expected the past disturbances"):
                b.step_vectors(d)
            d = dataclasses.replace(d, d_past=np.zeros((pb.model.r - 1, pb.model.nd)))
        fast = b._fast_vectors(d)  # noqa: SLF001
        assert fast is not None
        slow = b.vectors(ResolvedStep.from_data(pb, d))
        for name in ("q", "lower", "upper"):
            np.testing.assert_array_equal(np.isinf(getattr(fast, name)), np.isinf(getattr(slow, name)))
            np.testing.assert_allclose(getattr(fast, name), getattr(slow, name), rtol=1e-10, atol=1e-10)
        assert fast.offset == pytest.approx(slow.offset, rel=1e-10, abs=1e-10)


def test_fast_path_leaves_unusual_data_to_the_general_path() -> None:
    """Lists, integer arrays and an absent bound given with the other sign take the general path,
    which converts or judges them itself."""
    pb, data = random_problem(33)
    b = QPBuilder(pb)
    as_list = StepData(data.y_past.tolist(), data.u_past, data.d_forecast, data.d_past, c_u=data.c_u)
    assert b._fast_vectors(as_list) is None  # noqa: SLF001
    fast, _ = b.step_vectors(as_list)
    np.testing.assert_allclose(fast.q, b.vectors(as_list).q)
    flipped = np.array(pb.u_min)
    flipped[:, 0] = np.inf  # absent lower side given as +inf: the general path rejects u_min > u_max
    with pytest.raises(ProblemError, match=r"u_min/u_max: expected u_min <= u_max"):
        b.step_vectors(StepData(data.y_past, data.u_past, data.d_forecast, data.d_past, u_min=flipped))


@pytest.mark.parametrize("form", ["sparse", "condensed"])
def test_fast_path_is_a_swappable_strategy(form) -> None:  # type: ignore[no-untyped-def]
    """``fast_path="none"`` takes the direct formulas at every step: the same vectors."""
    pb, data = random_problem(15, tracking=True, rate=True, hard_y=True)
    fast, direct = QPBuilder(pb, form), QPBuilder(pb, form, fast_path="none")
    rng = np.random.default_rng(6)
    for d in (data, random_step(pb, rng), random_step(pb, rng)):
        assert fast._fast_vectors(d) is not None and direct._fast_vectors(d) is None  # noqa: SLF001
        a, _ = fast.step_vectors(d)
        b, _ = direct.step_vectors(d)
        for name in ("q", "lower", "upper"):
            np.testing.assert_array_equal(np.isinf(getattr(a, name)), np.isinf(getattr(b, name)))
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-10, atol=1e-10)
        assert a.offset == pytest.approx(b.offset, rel=1e-10, abs=1e-10)
    with pytest.raises(ProblemError, match=r"fast_path: expected 'affine' or 'none', got 'fast'"):
        QPBuilder(pb, fast_path="fast")  # type: ignore[arg-type]


def test_a_missing_disturbance_history_is_refused_by_name_and_none_is_needed_without_lags() -> None:
    """``d_past`` is required when the model has disturbance lags (never silently zeros); with one
    lag (``r = 1``) there is no history and ``None`` is the empty one."""
    pb, data = random_problem(41, lags=(2, 2, 3))
    missing = dataclasses.replace(data, d_past=None)
    for form in ("sparse", "condensed"):
        with pytest.raises(ProblemError, match=r"d_past: expected the past disturbances, shape \(2, 1\).*got None"):
            QPBuilder(pb, form).build(missing)
    pb1, data1 = random_problem(42, lags=(2, 2, 1))
    b = QPBuilder(pb1)
    a, _ = b.step_vectors(dataclasses.replace(data1, d_past=None))
    np.testing.assert_array_equal(a.q, b.vectors(data1).q)
