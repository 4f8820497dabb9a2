"""The input trust region keeps a planner where its surrogate was trained (issue 24, item 4).

The surrogate is deliberately exploitable: random tanh features with a least-squares readout (an
MLP whose last layer is fitted) on data whose input covers only [0.4, 0.6]. Inside that box it is
accurate; outside it extrapolates wildly (it "heats" at zero input). A planner free to use the
whole [0, 1] box finds that and leaves the data; the same planner behind the trust region stays
inside and keeps the true plant in its comfort band.
"""

from __future__ import annotations

import numpy as np
import pytest

from qpmpc import ARXModel, MPCController, MPCProblem, MPCSolver, SQPSolver, StepData
from qpmpc.errors import ProblemError
from qpmpc.solution import Status
from qpmpc.trust import InputTrustRegion, TrustRegionPlanner

N = 8
Y0 = 1.25


def _true(y0: float, u: np.ndarray) -> np.ndarray:
    y, out = y0, []
    for v in np.asarray(u)[:, 0]:
        y = 0.8 * y + 0.5 * v
        out.append(y)
    return np.array(out)


class NarrowSurrogate:
    """``y[t+1] = w·[tanh(W [y-1.25, u-0.5] + b), y, u, 1]`` fitted on narrow data (a Linearizable)."""

    def __init__(self, seed: int = 0, width: int = 30) -> None:
        rng = np.random.default_rng(1)
        u = rng.uniform(0.4, 0.6, 400)
        y = rng.uniform(1.0, 1.5, 400)
        y1 = 0.8 * y + 0.5 * u + rng.normal(0.0, 0.002, 400)
        self.u_data = u[:, None]
        r = np.random.default_rng(seed)
        self.W = r.normal(size=(2, width)) * np.array([[1.0], [6.0]])
        self.b = r.uniform(-3.0, 3.0, width)
        self.w = np.linalg.lstsq(self._phi(y, u), y1, rcond=None)[0]

    def _phi(self, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        h = np.tanh(np.column_stack([y - Y0, u - 0.5]) @ self.W + self.b)
        return np.column_stack([h, y, u, np.ones_like(y)])

    def f(self, y: float, u: float) -> float:
        return float((self._phi(np.array([y]), np.array([u])) @ self.w)[0])

    def grad(self, y: float, u: float) -> tuple[float, float]:
        z = np.array([y - Y0, u - 0.5]) @ self.W + self.b
        dh = (1.0 - np.tanh(z) ** 2) * self.w[:-3]
        return float(self.W[0] @ dh + self.w[-3]), float(self.W[1] @ dh + self.w[-2])

    def rollout(self, y_past, u_past, d_past, u, d):  # type: ignore[no-untyped-def]
        y, out = float(y_past[-1, 0]), []
        for t in range(len(u)):
            y = self.f(y, float(u[t, 0]))
            out.append([y])
        return np.array(out)

    def linearize(self, y_past, u_past, d_past, u, d):  # type: ignore[no-untyped-def]
        ys = np.concatenate([y_past[-1:, 0], self.rollout(y_past, u_past, d_past, u, d)[:-1, 0]])
        n = len(u)
        A, B, e = np.empty((n, 1, 1, 1)), np.empty((n, 1, 1, 1)), np.empty((n, 1))
        for t in range(n):
            a, b = self.grad(ys[t], float(u[t, 0]))
            A[t, 0, 0, 0], B[t, 0, 0, 0] = a, b
            e[t, 0] = self.f(ys[t], float(u[t, 0])) - a * ys[t] - b * u[t, 0]
        return ARXModel(A, B, np.zeros((n, 1, 1, 0)), e)


def _setup() -> tuple[NarrowSurrogate, MPCProblem, StepData, InputTrustRegion]:
    s = NarrowSurrogate()
    m0 = s.linearize(np.array([[Y0]]), np.zeros((1, 1)), np.zeros((0, 0)), np.full((N, 1), 0.5), np.zeros((N, 0)))
    # cheapest input that keeps y >= 1.2 (the true optimum, u = 0.48, is inside the data)
    pb = MPCProblem(m0, N, soft_outputs=(0,), c_u=0.05, gamma=10.0, rho=10.0, u_min=0.0, u_max=1.0, y_lo=1.2,
                    y_hi=np.inf, dense_coefficients=True)
    return s, pb, StepData([[Y0]], [[0.5]], np.zeros((N, 0))), InputTrustRegion.from_data(s.u_data)


def test_the_surrogate_is_exploitable_outside_its_data() -> None:
    s = NarrowSurrogate()
    inside = [abs(s.f(Y0, v) - (0.8 * Y0 + 0.5 * v)) for v in (0.4, 0.5, 0.6)]
    assert max(inside) < 0.01
    assert s.f(Y0, 0.0) - 0.8 * Y0 > 10.0  # "heat" at zero input


def test_sqp_leaves_the_training_box_without_the_trust_region_and_stays_with_it() -> None:
    s, pb, data, region = _setup()
    u_init = np.zeros((N, 1))  # e.g. a shifted plan that ended at the box's edge
    free = SQPSolver(pb, s, "clarabel").solve(data, u_init)
    assert free.status is Status.SOLVED
    assert region.excess(free.u) > 1.0  # a whole data range below it
    assert not region.contains(free.u)
    assert np.max(1.2 - _true(Y0, free.u)) > 0.3  # the plan the surrogate liked misses the band on the plant

    kept = TrustRegionPlanner(SQPSolver(pb, s, "clarabel"), region).solve(data, u_init)
    assert kept.status is Status.SOLVED
    assert region.contains(kept.u)
    assert np.max(1.2 - _true(Y0, kept.u)) < 0.02


def test_closed_loop_with_the_trust_region_stays_in_the_data() -> None:
    s, pb, _, region = _setup()
    ctl = MPCController(TrustRegionPlanner(SQPSolver(pb, s, "clarabel"), region), safe_input=[0.5])
    y, ys = Y0, []
    for _ in range(6):
        rep = ctl.step(StepData([[y]], [[0.5]], np.zeros((N, 0))))
        assert rep.source == "solution"
        assert region.contains(rep.u[None, :])
        y = 0.8 * y + 0.5 * float(rep.u[0])
        ys.append(y)
    assert min(ys) > 1.18


def test_region_from_data_quantiles_padding_and_restrict() -> None:
    u = np.stack([np.linspace(0.0, 1.0, 101), np.linspace(2.0, 4.0, 101)], axis=1)[None]
    r = InputTrustRegion.from_data(u)
    np.testing.assert_allclose(r.lower, [0.0, 2.0])
    np.testing.assert_allclose(r.upper, [1.0, 4.0])
    q = InputTrustRegion.from_data(u, quantile=0.1, pad=0.5)
    np.testing.assert_allclose(q.lower, [0.1 - 0.4, 2.2 - 0.8])
    np.testing.assert_allclose(q.upper, [0.9 + 0.4, 3.8 + 0.8])
    assert r.excess([[1.5, 3.0]]) == pytest.approx(0.5)
    m = ARXModel(A=[[[0.9]]], B=[[[0.5, 0.1]]], C=np.zeros((1, 1, 0)))
    pb = MPCProblem(m, horizon=3, c_u=1.0, u_min=[0.0, 0.0], u_max=[0.5, 10.0])
    d = r.restrict(StepData([[20.0]], [[0.0, 0.0]], np.zeros((3, 0))), pb)
    # projected onto the hard box first: never empty, never outside it
    np.testing.assert_allclose(np.asarray(d.u_min), np.tile([0.0, 2.0], (3, 1)))
    np.testing.assert_allclose(np.asarray(d.u_max), np.tile([0.5, 4.0], (3, 1)))
    plan = TrustRegionPlanner(MPCSolver(pb), r).solve(StepData([[20.0]], [[0.0, 0.0]], np.zeros((3, 0))))
    assert plan.status is Status.SOLVED
    np.testing.assert_allclose(plan.u[:, 1], 2.0, atol=1e-5)


def test_bad_input_names_the_field() -> None:
    with pytest.raises(ProblemError, match="lower\\[0\\]: expected at most upper"):
        InputTrustRegion([1.0], [0.0])
    with pytest.raises(ProblemError, match="lower, upper: expected finite bounds"):
        InputTrustRegion([0.0], [np.inf])
    with pytest.raises(ProblemError, match="quantile: expected a number in"):
        InputTrustRegion.from_data(np.zeros((3, 1)), quantile=0.5)
    with pytest.raises(ProblemError, match="pad: expected a non-negative"):
        InputTrustRegion.from_data(np.zeros((3, 1)), pad=-1.0)
    with pytest.raises(ProblemError, match="u: expected at least one finite value"):
        InputTrustRegion.from_data(np.full((3, 1), np.nan))
    m = ARXModel(A=[[[0.9]]], B=[[[0.5]]], C=np.zeros((1, 1, 0)))
    open_box = MPCProblem(m, horizon=3, c_u=1.0, u_min=0.0)
    with pytest.raises(ProblemError, match="finite input box"):
        TrustRegionPlanner(MPCSolver(open_box), InputTrustRegion([0.0], [1.0]))
    with pytest.raises(ProblemError, match="region: expected 1 inputs"):
        TrustRegionPlanner(MPCSolver(MPCProblem(m, horizon=3, u_min=0.0, u_max=1.0)),
                           InputTrustRegion([0.0, 0.0], [1.0, 1.0]))
