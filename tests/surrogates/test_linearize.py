"""Linearisation (torch.func) against central finite differences in float64."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from surrogates import SurrogateError
from tests.surrogates.conftest import history

N = 6


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-12))


def _fd(f, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    cols = []
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = h * max(1.0, abs(x.flat[i]))
        cols.append((f((x.ravel() + e).reshape(x.shape)) - f((x.ravel() - e).reshape(x.shape))).ravel() / (2 * e[i]))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("kind", ("linear", "mlp"))
def test_ltv_arx_matches_finite_differences(fitted, tiny_ds, kind):
    m = fitted[kind]
    p, q, r = m.config.lags
    h = history(tiny_ds, 2, 8, m.config.lags, N)
    lin = m.linearize(*h)
    arx = lin.model
    assert arx.A.shape == (N, p, 2, 2) and arx.B.shape == (N, q, 2, 2) and arx.C.shape == (N, r, 2, 1)
    m64 = m._module64()

    def step(z: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return m64.step_flat(torch.as_tensor(z)).numpy()

    y_past, u_past, d_past, u, d = h
    ys = np.concatenate([y_past, lin.y_bar])
    us = np.concatenate([u_past, u])
    ds_ = np.concatenate([d_past, d])
    for t in range(N):
        z = np.concatenate([ys[t:t + p].ravel(), us[t:t + q].ravel(), ds_[t:t + r].ravel()])
        J = _fd(step, z)
        Jy = J[:, :2 * p].reshape(2, p, 2)
        A_fd = np.stack([Jy[:, p - 1 - i] for i in range(p)])
        Ju = J[:, 2 * p:2 * p + 2 * q].reshape(2, q, 2)
        B_fd = np.stack([Ju[:, q - 1 - j] for j in range(q)])
        assert _rel(arx.A[t], A_fd) <= 1e-5
        assert _rel(arx.B[t], B_fd) <= 1e-5
        Jd = J[:, 2 * p + 2 * q:].reshape(2, r, 1)
        assert _rel(arx.C[t], np.stack([Jd[:, r - 1 - k] for k in range(r)])) <= 1e-5
    # the LTV model reproduces the rollout exactly at the trajectory
    sim = arx.simulate(y_past, u_past if q > 1 else np.zeros((1, 2)), d_past, u, d)
    np.testing.assert_allclose(sim, lin.y_bar, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(lin.y_bar, m.predict(*h), rtol=1e-5, atol=1e-3)


@pytest.mark.parametrize("kind", ("linear", "mlp", "lstm"))
@pytest.mark.parametrize("mode", ("rev", "fwd", "auto"))
def test_prediction_matrix_matches_finite_differences(fitted, tiny_ds, kind, mode):
    m = fitted[kind]
    y_past, u_past, d_past, u, d = history(tiny_ds, 0, 7, m.config.lags, N)
    lin = m.prediction_matrix(y_past, u_past, d_past, u, d, mode=mode)
    assert lin.G.shape == (N * 2, N * 2)
    m64 = m._module64()

    def roll(uu: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return m64.rollout(*(torch.as_tensor(a) for a in (y_past, u_past, d_past, uu, d))).numpy()

    G_fd = _fd(roll, u)
    assert _rel(lin.G, G_fd) <= 1e-5
    np.testing.assert_allclose(lin.y_bar, roll(u), rtol=1e-12)
    # causality: y[t+1] does not depend on u[s] for s > t
    G4 = lin.G.reshape(N, 2, N, 2)
    for t in range(N):
        assert np.all(G4[t, :, t + 1:] == 0)


def test_ltv_and_prediction_matrix_agree(fitted, tiny_ds):
    m = fitted["mlp"]
    h = history(tiny_ds, 1, 9, m.config.lags, N)
    lin = m.linearize(*h)
    G = m.prediction_matrix(*h, mode="rev").G
    np.testing.assert_allclose(m.prediction_matrix(*h, mode="ltv").G, G, rtol=1e-10, atol=1e-12)
    du = 1e-4 * np.random.default_rng(0).normal(size=(N, 2))
    y_ltv = lin.model.simulate(h[0], h[1], h[2], h[3] + du, h[4])
    np.testing.assert_allclose(y_ltv - lin.y_bar, (G @ du.ravel()).reshape(N, 2), rtol=1e-8, atol=1e-12)


def test_lstm_has_no_ltv_arx_form(fitted, tiny_ds):
    with pytest.raises(SurrogateError, match="use prediction_matrix"):
        fitted["lstm"].linearize(*history(tiny_ds, 0, 5, fitted["lstm"].config.lags, N))


@pytest.mark.parametrize("kind", ("mlp", "lstm"))
def test_objective_gradient_matches_finite_differences(fitted, tiny_ds, kind):
    """The planners' gradient (qpmpc.baselines.objective_gradient through SurrogatePredictor.rollout_vjp)
    against central differences of the objective on the rollout."""
    from qpmpc import ARXModel, MPCProblem, ProblemError, StepData
    from qpmpc.baselines import objective_gradient
    from qpmpc.problem import ResolvedStep
    from surrogates import SurrogatePredictor

    m = fitted[kind]
    p, q, r = m.config.lags
    shape_model = ARXModel(np.zeros((p, 2, 2)), np.zeros((q, 2, 2)), np.zeros((r, 2, 1)))
    pb = MPCProblem(shape_model, horizon=N, soft_outputs=(0,), c_u=[0.0, 3.0], c_y=[0.0, 0.01],
                    R=np.diag([0.1, 2.0]), gamma=50.0, rho=2.0, u_min=[285.0, 0.0], u_max=[313.0, 1.0],
                    y_lo=293.2, y_hi=293.25)
    y_past, u_past, d_past, u, d = history(tiny_ds, 0, 7, m.config.lags, N)
    data = StepData(y_past=y_past, u_past=u_past, d_forecast=d, d_past=d_past)
    pred, st = SurrogatePredictor(m), ResolvedStep.from_data(pb, data)
    val, grad, _ = objective_gradient(pb, pred, st, u)
    assert grad.shape == (N, 2) and np.isfinite(val)
    g_fd = _fd(lambda uu: np.array([objective_gradient(pb, pred, st, uu)[0]]), u)[0].reshape(N, 2)
    assert _rel(grad, g_fd) <= 1e-5
    wrong = MPCProblem(ARXModel(np.zeros((1, 2, 2)), np.zeros((1, 2, 2)), np.zeros((1, 2, 1))), horizon=N)
    with pytest.raises(ProblemError, match=r"_past: expected shape"):
        ResolvedStep.from_data(wrong, data)


def test_float32_linearization_is_close(fitted, tiny_ds):
    m = fitted["mlp"]
    h = history(tiny_ds, 0, 7, m.config.lags, N)
    a, b = m.linearize(*h), m.linearize(*h, dtype="float32")
    assert b.model.A.dtype == np.float64
    assert _rel(b.model.B, a.model.B) <= 1e-4
    g64, g32 = m.prediction_matrix(*h).G, m.prediction_matrix(*h, dtype="float32").G
    assert _rel(g32, g64) <= 1e-4
    with pytest.raises(SurrogateError, match="dtype: expected 'float64' or 'float32'"):
        m.linearize(*h, dtype="float16")


def test_ltv_linearization_drives_a_qpmpc_solve(fitted, tiny_ds):
    """One SQP-style step: the LTV-ARX model of the MLP goes straight into qpmpc (numpy only)."""
    from qpmpc import MPCProblem, MPCSolver, StepData

    m = fitted["mlp"]
    y_past, u_past, d_past, u, d = history(tiny_ds, 0, 7, m.config.lags, N)
    lin = m.linearize(y_past, u_past, d_past, u, d)
    pb = MPCProblem(lin.model, horizon=N, soft_outputs=(0,), c_u=[0.0, 1.0], u_min=[285.0, 0.0], u_max=[313.0, 1.0],
                    y_lo=293.0, y_hi=294.0)
    # OSQP at its defaults on outputs in K: the QP it solves is scaled at the seam (qpmpc.build.scaling)
    sol = MPCSolver(pb, "osqp").solve(StepData(y_past=y_past, u_past=u_past, d_forecast=d, d_past=d_past))
    assert sol.status.value == "solved", sol.message
    np.testing.assert_allclose(sol.y, lin.model.simulate(y_past, u_past, d_past, sol.u, d), atol=1e-3)


def test_fused_layer_cache_follows_weight_changes(fitted, tiny_ds):
    import copy

    from surrogates.linearize import ltv_arx

    m64 = copy.deepcopy(fitted["mlp"]._module64())
    h = history(tiny_ds, 0, 7, fitted["mlp"].config.lags, N)
    before = ltv_arx(m64, *h).model.B
    with torch.no_grad():
        m64.net.net[0].weight.mul_(1.5)
    after = ltv_arx(m64, *h).model.B
    fresh = ltv_arx(copy.deepcopy(m64), *h).model.B
    assert not np.allclose(before, after)
    np.testing.assert_allclose(after, fresh, rtol=1e-12)
