"""Offset-free estimation (qpmpc.estimation) against plants with known disturbances."""

from __future__ import annotations

import numpy as np
import pytest

from qpmpc import ARXModel
from qpmpc.errors import ProblemError
from qpmpc.estimation import KalmanFilter, OffsetEstimator

MODEL = ARXModel(A=[[[0.7, 0.0], [0.0, 0.5]], [[0.1, 0.0], [0.0, 0.0]]], B=[[[0.5], [1.0]], [[0.1], [0.0]]],
                 C=[[[0.2], [0.0]], [[0.0], [0.0]]], e=[0.3, 0.0])


def _run(estimator, offset, steps=200, step_at=None, step_size=0.0, seed=0):
    """Plant = MODEL + an additive disturbance (constant ``offset`` plus a step) on output 0."""
    rng = np.random.default_rng(seed)
    y = [np.zeros(2), np.zeros(2)]
    u = [np.zeros(1)]
    d = [np.zeros(1)]
    est = []
    for t in range(steps):
        ut, dt = rng.uniform(-1, 1, 1), rng.uniform(-1, 1, 1)
        yp, up, dp = np.array(y[-2:]), np.array(u[-1:]), np.array(d[-1:])
        estimator.predict(yp, up, dp, ut, dt)
        dist = offset + (step_size if step_at is not None and t >= step_at else 0.0)
        y_next = MODEL.simulate(yp, up, dp, ut[None], dt[None])[0] + np.array([dist, 0.0])
        estimator.update(y_next)
        y.append(y_next), u.append(ut), d.append(dt)
        est.append(estimator.delta.copy())
    return np.array(est), np.array(y), np.array(u), np.array(d)


def test_constant_offset_is_estimated_and_the_prediction_becomes_exact():
    est = OffsetEstimator(MODEL, outputs=[0], noise_ratio=0.5)
    deltas, y, u, d = _run(est, offset=0.8)
    assert deltas[-1, 0] == pytest.approx(0.8, abs=1e-6) and deltas[-1, 1] == 0.0
    # prediction over a horizon of the model plus the response equals the plant's
    rng = np.random.default_rng(1)
    uu, dd = rng.uniform(-1, 1, (6, 1)), rng.uniform(-1, 1, (6, 1))
    yp, up, dp = y[-2:], u[-1:], d[-1:]
    plant = ARXModel(MODEL.A, MODEL.B, MODEL.C, MODEL.e + np.array([0.8, 0.0]))
    want = plant.simulate(yp, up, dp, uu, dd)
    got = MODEL.simulate(yp, up, dp, uu, dd) + est.response(6)
    np.testing.assert_allclose(got, want, atol=1e-5)


def test_unmeasured_step_disturbance_is_tracked():
    est = OffsetEstimator(MODEL, outputs=[0], noise_ratio=0.2)
    deltas, *_ = _run(est, offset=0.0, steps=300, step_at=100, step_size=-1.5)
    assert abs(deltas[99, 0]) < 1e-9
    assert deltas[-1, 0] == pytest.approx(-1.5, abs=1e-6)
    # the steady-state gain of rho = 0.2: K = P/(P+1), P = (rho + sqrt(rho^2 + 4 rho))/2
    P = (0.2 + np.sqrt(0.04 + 0.8)) / 2
    assert est.filter.gain[0, 0] == pytest.approx(P / (P + 1), rel=1e-6)


def test_fixed_gain_and_limit():
    est = OffsetEstimator(MODEL, outputs=[0], gain=0.5, limit=0.5)
    deltas, *_ = _run(est, offset=2.0, steps=30)
    assert deltas[-1, 0] == pytest.approx(0.5)
    assert deltas[0, 0] == pytest.approx(0.5)  # 0.5 * 2.0, clipped at the limit


def test_nan_measurement_and_bad_arguments():
    est = OffsetEstimator(MODEL, outputs=[0])
    est.predict(np.zeros((2, 2)), np.zeros((1, 1)), np.zeros((1, 1)), [0.0], [0.0])
    assert est.update([np.nan, 0.0]).tolist() == [0.0, 0.0]
    with pytest.raises(ProblemError, match="outputs"):
        OffsetEstimator(MODEL, outputs=[2])
    with pytest.raises(ProblemError, match="gain"):
        OffsetEstimator(MODEL, gain=1.5)
    with pytest.raises(ProblemError, match="horizon"):
        est.response(0)
    with pytest.raises(ProblemError, match="Q"):
        KalmanFilter(np.eye(1), np.eye(1), -1.0, 1.0)


def test_kalman_filter_matches_least_squares_of_a_constant():
    kf = KalmanFilter(np.eye(1), np.eye(1), 0.0, 1.0, P0=1e6)
    z = np.random.default_rng(3).normal(2.0, 1.0, 50)
    for v in z:
        kf.predict()
        kf.update([v])
    assert kf.x[0] == pytest.approx(z.mean(), abs=1e-4)
