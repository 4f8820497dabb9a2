"""Training options: learning-rate schedules, gradient clipping, horizon curriculum, loss weights."""

from __future__ import annotations

import math

import numpy as np
import pytest

from surrogates import Surrogate, SurrogateConfig, SurrogateError, TrainConfig
from surrogates.training import horizon_at
from tests.surrogates.conftest import TINY


def _fit(ds, **kw):
    cfg = SurrogateConfig("mlp", lags=(2, 2, 1), seed=3, predict_delta=(True, False), **TINY)
    base = {"epochs": 4, "batch_size": 32, "progress": False, "windows_per_epoch": 64}
    return Surrogate(cfg).fit(ds, TrainConfig(**{**base, **kw}))


def test_defaults_keep_constant_lr_and_horizon(tiny_ds):
    tc = TrainConfig()
    assert (tc.lr_schedule, tc.grad_clip, tc.horizon_warmup, tc.output_weights) == (None, None, 0, None)
    m = _fit(tiny_ds, rollout_horizon=3)
    assert m.history_.lr == [1e-3] * 4
    assert m.history_.horizon == [3] * 4


@pytest.mark.parametrize(("kw", "field"), [
    ({"lr_schedule": "linear"}, "lr_schedule"),
    ({"lr_min": -1.0}, "lr_min"),
    ({"lr_min": 0.1}, "lr_min"),  # above lr
    ({"lr_step": 0}, "lr_step"),
    ({"lr_gamma": 1.0}, "lr_gamma"),
    ({"lr_gamma": True}, "lr_gamma"),
    ({"grad_clip": 0.0}, "grad_clip"),
    ({"grad_clip": math.inf}, "grad_clip"),
    ({"horizon_warmup": -1}, "horizon_warmup"),
    ({"horizon_warmup": 1.5}, "horizon_warmup"),
    ({"output_weights": (1.0, -1.0)}, "output_weights"),
    ({"output_weights": (0.0, 0.0)}, "output_weights"),
    ({"output_weights": ()}, "output_weights"),
    ({"output_weights": 3}, "output_weights"),
])
def test_invalid_options_name_the_field(kw, field):
    with pytest.raises(SurrogateError, match=f"^{field}: expected"):
        TrainConfig(**kw)


def test_output_weights_length_checked_at_fit(tiny_ds):
    with pytest.raises(SurrogateError, match="output_weights: expected 2 weights"):
        _fit(tiny_ds, output_weights=(1.0, 1.0, 1.0))


def test_equal_weights_match_unweighted_and_unequal_differ(tiny_ds):
    a = _fit(tiny_ds).history_.train_loss
    b = _fit(tiny_ds, output_weights=(2.0, 2.0)).history_.train_loss  # normalised to mean 1
    c = _fit(tiny_ds, output_weights=(1.0, 0.0)).history_.train_loss
    np.testing.assert_allclose(b, a, rtol=1e-5)
    assert not np.allclose(c, a, rtol=1e-3)


def test_cosine_and_step_schedules(tiny_ds):
    h = _fit(tiny_ds, epochs=5, lr_schedule="cosine", lr_min=1e-5).history_
    assert h.lr[0] == pytest.approx(1e-3) and h.lr[-1] == pytest.approx(1e-5)
    assert all(x >= y for x, y in zip(h.lr, h.lr[1:]))
    h = _fit(tiny_ds, epochs=5, lr_schedule="step", lr_step=2, lr_gamma=0.1).history_
    np.testing.assert_allclose(h.lr, [1e-3, 1e-3, 1e-4, 1e-4, 1e-5])


def test_plateau_schedule_decays_without_improvement(tiny_ds, monkeypatch):
    import surrogates.training as training

    monkeypatch.setattr(training, "_eval_loss", lambda *a, **k: 1.0)  # the validation loss never improves
    h = _fit(tiny_ds, epochs=7, lr=1.0, lr_schedule="plateau", lr_step=2, lr_gamma=0.5, lr_min=0.3, patience=None,
             grad_clip=1e-3).history_
    # epoch 0 sets the best; lowered after every lr_step = 2 epochs without improvement; floor lr_min
    np.testing.assert_allclose(h.lr, [1.0, 1.0, 1.0, 0.5, 0.5, 0.3, 0.3])


def test_warmup_without_validation_split_compares_full_horizon_losses_only(tiny_ds):
    import torch

    from surrogates.models import Normalizer, PhysicalModel, build_network
    from surrogates.training import make_windows, train

    cfg = SurrogateConfig("mlp", lags=(2, 2, 1), seed=3, predict_delta=(True, False), **TINY)
    tr = tiny_ds.select("train")
    ny, nu, nd = tr.sizes
    mod = PhysicalModel(build_network(cfg, ny, nu, nd), Normalizer.fit(tr.y, tr.u, tr.d, cfg.normalization))
    w = make_windows(mod, tr.y, tr.u, tr.d, cfg.lags, 6, device=torch.device("cpu"))
    h = train(mod, w, None, TrainConfig(epochs=6, rollout_horizon=6, horizon_warmup=4, patience=1, lr=1e-300,
                                        batch_size=32, windows_per_epoch=64, progress=False))
    # weights frozen (lr 1e-300): the loss grows with the horizon, so the one-step loss of epoch 0 is
    # smaller than any 6-step loss: it must neither be kept as the
    # best nor stop the run before the full horizon is reached
    assert h.horizon[:4] == [1, 3, 4, 6]
    assert h.best_epoch >= 3 and len(h.train_loss) >= 4


def test_grad_clip_limits_the_update(tiny_ds):
    def weights(m):
        return np.concatenate([p.detach().numpy().ravel() for p in m._check_fitted().parameters()])

    init = weights(_fit(tiny_ds, epochs=1, lr=1e-300))  # same seeded initial weights, no move
    free = weights(_fit(tiny_ds, epochs=1))
    clipped = weights(_fit(tiny_ds, epochs=1, grad_clip=1e-12))  # Adam step ~ lr * g / (|g| + 1e-8): tiny
    assert np.abs(clipped - init).max() < 1e-2 * np.abs(free - init).max()


def test_horizon_curriculum(tiny_ds):
    tc = TrainConfig(rollout_horizon=5, horizon_warmup=3)
    assert [horizon_at(tc, e) for e in range(5)] == [1, 3, 5, 5, 5]
    assert [horizon_at(TrainConfig(rollout_horizon=5, horizon_warmup=1), e) for e in range(2)] == [5, 5]
    assert horizon_at(TrainConfig(rollout_horizon=1, horizon_warmup=10), 0) == 1
    h = _fit(tiny_ds, epochs=4, rollout_horizon=4, horizon_warmup=4).history_
    assert h.horizon == [1, 2, 3, 4]
    assert all(np.isfinite(h.train_loss))
