from __future__ import annotations

import numpy as np
import pytest
import torch

from surrogates import (
    Normalizer,
    Surrogate,
    SurrogateConfig,
    SurrogateError,
    TrainConfig,
    TrajectoryDataset,
)
from surrogates.models import PhysicalModel, build_network
from tests.surrogates.conftest import TINY, history, synthetic_dataset

KINDS = ("linear", "mlp", "lstm")


@pytest.mark.parametrize("kind", KINDS)
def test_predict_shapes_batched_and_unbatched(fitted, tiny_ds, kind):
    m = fitted[kind]
    h = history(tiny_ds, 0, 5, m.config.lags, 7)
    out = m.predict(*h)
    assert out.shape == (7, 2)
    batched = m.predict(*(np.stack([a, a]) for a in h))
    assert batched.shape == (2, 7, 2)
    np.testing.assert_allclose(batched[0], out, rtol=1e-6, atol=1e-3)


def test_normalizer_round_trip():
    rng = np.random.default_rng(3)
    y, u, d = rng.normal(5, 3, (50, 2)), rng.uniform(0, 1, (50, 3)), np.c_[rng.normal(size=50), np.ones(50)]
    for kind in ("standard", "minmax"):
        n = Normalizer.fit(y, u, d, kind)
        assert n.d_scale[1] == 1.0  # constant signal: scale 1, no division by zero
        pm = PhysicalModel(build_network(SurrogateConfig("linear"), 2, 3, 2), n).double()
        pm.set_normalizer(n)
        yn, un, _ = pm.norm(*(torch.as_tensor(a) for a in (y, u, d)))
        np.testing.assert_allclose(yn.numpy() * n.y_scale + n.y_offset, y, rtol=1e-12)
        np.testing.assert_allclose(un.numpy() * n.u_scale + n.u_offset, u, rtol=1e-12)
        if kind == "minmax":
            assert un.min() >= 0 and un.max() <= 1
        n2 = Normalizer.from_dict(n.to_dict())
        np.testing.assert_array_equal(n2.y_scale, n.y_scale)
        assert n2.kind == kind


@pytest.mark.parametrize("kind", ("linear", "mlp"))
def test_rollout_equals_repeated_one_step(fitted, tiny_ds, kind):
    m = fitted[kind]
    p, q, r = m.config.lags
    t, N = 6, 8
    y_past, u_past, d_past, u, d = history(tiny_ds, 1, t, m.config.lags, N)
    full = m.predict(y_past, u_past, d_past, u, d)
    ys, us, ds_ = list(y_past), list(u_past), list(d_past)
    for k in range(N):
        one = m.predict(np.array(ys[-p:]), np.array(us[-(q - 1):]), np.array(ds_[-(r - 1):]), u[k:k + 1], d[k:k + 1])
        np.testing.assert_allclose(one[0], full[k], rtol=1e-5, atol=1e-4)
        ys.append(full[k])
        us.append(u[k])
        ds_.append(d[k])


def test_lstm_is_causal(fitted, tiny_ds):
    m = fitted["lstm"]
    h = history(tiny_ds, 0, 5, m.config.lags, 9)
    full = m.predict(*h)
    short = m.predict(*h[:3], h[3][:4], h[4][:4])
    np.testing.assert_allclose(short, full[:4], rtol=1e-6, atol=1e-3)


def test_linear_least_squares_recovers_true_arx():
    rng = np.random.default_rng(0)
    K, T = 4, 80
    u = rng.uniform(0, 1, (K, T, 1))
    d = rng.normal(size=(K, T, 1))
    y = np.zeros((K, T + 1, 1))
    for t in range(T):
        y[:, t + 1] = (
            0.8 * y[:, t]
            + 0.1 * (y[:, t - 1] if t else 0)
            + 0.5 * u[:, t]
            - 0.2 * (u[:, t - 1] if t else 0)
            + 0.3 * d[:, t]
            + 1.0
        )
    ds = TrajectoryDataset(y, u, d, np.zeros((K, T + 1)), ("train",) * 3 + ("val",), ("y",), ("u",), ("d",))
    m = Surrogate(SurrogateConfig("linear", lags=(2, 2, 1))).fit(ds, TrainConfig(progress=False, ridge=0.0))
    arx = m.to_arx()
    # t = 0 rows use zero history above only for t < 1, which the windows skip (t >= max(lags) - 1 = 1)
    np.testing.assert_allclose(arx.A[:, 0, 0], [0.8, 0.1], atol=1e-6)
    np.testing.assert_allclose(arx.B[:, 0, 0], [0.5, -0.2], atol=1e-6)
    np.testing.assert_allclose(arx.C[:, 0, 0], [0.3], atol=1e-6)
    np.testing.assert_allclose(arx.e, [1.0], atol=1e-5)
    assert m.history_.method == "least-squares"


def test_linear_trained_in_torch_too(tiny_ds):
    m = Surrogate(SurrogateConfig("linear", lags=(1, 1, 1))).fit(
        tiny_ds, TrainConfig(epochs=2, closed_form=False, progress=False))
    assert m.history_.method == "adam" and len(m.history_.train_loss) == 2


def test_training_is_deterministic_and_seeded(tiny_ds):
    cfg = SurrogateConfig("mlp", lags=(1, 2, 1), seed=4, **TINY)
    tc = TrainConfig(epochs=2, batch_size=32, seed=7, progress=False)
    a = Surrogate(cfg).fit(tiny_ds, tc)
    b = Surrogate(cfg).fit(tiny_ds, tc)
    for (k, va), vb in zip(a.module_.state_dict().items(), b.module_.state_dict().values()):
        assert torch.equal(va, vb), k
    c = Surrogate(cfg).fit(tiny_ds, TrainConfig(epochs=2, batch_size=32, seed=8, progress=False))
    assert not torch.equal(a.module_.net.net[0].weight, c.module_.net.net[0].weight)


def test_early_stopping_and_rollout_loss(tiny_ds, capsys):
    cfg = SurrogateConfig("mlp", lags=(1, 1, 1), **TINY)
    m = Surrogate(cfg).fit(tiny_ds, TrainConfig(epochs=200, lr=0.5, patience=2, rollout_horizon=4, progress=True))
    h = m.history_
    assert h.stopped_early and len(h.train_loss) < 200
    assert h.best_val_loss == min(h.val_loss)
    assert "[train] epoch 1/200" in capsys.readouterr().err


def test_config_validation_messages():
    with pytest.raises(SurrogateError, match="kind: expected one of"):
        SurrogateConfig("gru")  # type: ignore[arg-type]
    with pytest.raises(SurrogateError, match=r"lags: expected three integers"):
        SurrogateConfig("mlp", lags=(0, 1, 1))
    with pytest.raises(SurrogateError, match="epochs: expected an integer >= 1, received 0"):
        TrainConfig(epochs=0)
    with pytest.raises(SurrogateError, match="predict_delta: expected a bool or a non-empty tuple"):
        SurrogateConfig("mlp", predict_delta=(1, 0))  # type: ignore[arg-type]
    with pytest.raises(SurrogateError, match=r"predict_delta: expected 2 flags \(one per output\), received 3"):
        Surrogate(SurrogateConfig("mlp", predict_delta=(True, False, True), **TINY)).fit(
            synthetic_dataset(K=3, T=10), TrainConfig(epochs=1, progress=False))
    with pytest.raises(SurrogateError, match="device: expected"):
        TrainConfig(device="tpu")  # type: ignore[arg-type]


def test_bad_inputs_have_clear_errors(fitted, tiny_ds):
    m = fitted["mlp"]
    y_past, u_past, d_past, u, d = history(tiny_ds, 0, 5, m.config.lags, 4)
    with pytest.raises(SurrogateError, match=r"y_past: expected at least 2 rows of history"):
        m.predict(y_past[-1:], u_past, d_past, u, d)
    with pytest.raises(SurrogateError, match=r"u_past: expected at least 2 rows"):
        m.predict(y_past, u_past[-1:], d_past, u, d)
    bad = u.copy()
    bad[1, 0] = np.nan
    with pytest.raises(SurrogateError, match=r"u: expected finite values, received nan at index \(1, 0\)"):
        m.predict(y_past, u_past, d_past, bad, d)
    with pytest.raises(SurrogateError, match=r"d: expected 4 rows \(the horizon\), received 3"):
        m.predict(y_past, u_past, d_past, u, d[:3])
    with pytest.raises(SurrogateError, match=r"u: expected shape \(rows, 2\)"):
        m.predict(y_past, u_past, d_past, u[:, :1], d)
    from surrogates import NotFittedError

    with pytest.raises(NotFittedError, match="not fitted"):
        Surrogate().predict(y_past, u_past, d_past, u, d)
    nan_ds = synthetic_dataset(K=3, T=10)
    y = nan_ds.y.copy()
    y[0, 3, 1] = np.nan
    with pytest.raises(SurrogateError, match=r"y: expected finite values"):
        TrajectoryDataset(y, nan_ds.u, nan_ds.d, nan_ds.time_s, nan_ds.split, nan_ds.output_names,
                          nan_ds.input_names, nan_ds.disturbance_names)
    with pytest.raises(SurrogateError, match="horizon: expected trajectories of at least"):
        Surrogate(SurrogateConfig("linear", lags=(1, 1, 1))).fit(
            synthetic_dataset(K=3, T=10), TrainConfig(progress=False, val_horizon=40))
