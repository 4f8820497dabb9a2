"""Ensembles: the merged surrogate is the mean of its members' one-step maps, everywhere."""

from __future__ import annotations

import numpy as np
import pytest

from qpmpc.cli.surrogates import main as cli
from surrogates import Surrogate, SurrogateConfig, SurrogateError, TrainConfig, ensemble, load
from tests.surrogates.conftest import TINY, history, synthetic_dataset

TC = TrainConfig(epochs=2, batch_size=64, progress=False)


@pytest.fixture(scope="module")
def mlps(tiny_ds):
    """Three MLPs of one dataset: two seeds of width 12 and one of width 7."""
    cfg = SurrogateConfig("mlp", lags=(2, 3, 2), predict_delta=(True, False), **TINY)
    widths = ((0, 12), (1, 12), (2, 7))
    return [Surrogate(SurrogateConfig(**{**cfg.__dict__, "seed": s, "hidden": h})).fit(tiny_ds, TC) for s, h in widths]


def _lin(model, h):
    lin = model.linearize(*h)
    return lin.model, lin.y_bar


@pytest.mark.parametrize("k", (2, 3))
def test_mlp_ensemble_linearization_is_the_members_mean(mlps, tiny_ds, k):
    members = mlps[:k]
    e = ensemble(members)
    assert e.config.hidden == sum(m.config.hidden for m in members)
    assert e.config.layers == members[0].config.layers and e.config.lags == members[0].config.lags
    h = history(tiny_ds, 1, 5, e.config.lags, 1)  # one step: the ensemble sees the members' own inputs
    me, ye = _lin(e, h)
    parts = [_lin(m, h) for m in members]
    tol = 1e-12 if k == 2 else 1e-6  # /3 of float32 weights is rounded, /2 is exact
    for name in ("A", "B", "C", "e"):
        want = sum(getattr(pm, name) for pm, _ in parts) / k
        np.testing.assert_allclose(getattr(me, name), want, rtol=tol, atol=tol * np.abs(want).max(), err_msg=name)
    np.testing.assert_allclose(ye, sum(y for _, y in parts) / k, rtol=tol)


def test_ensemble_rollout_feeds_back_the_mean(mlps, tiny_ds):
    members = mlps[:2]
    e = ensemble(members)
    p, q, r = e.config.lags
    k, t0, N = 2, 4, 6
    y = tiny_ds.y[k].copy()
    for t in range(t0, t0 + N):  # y[t+1] = mean_k f_k(window of the ensemble's own predictions)
        h = (
            y[t - p + 1 : t + 1],
            tiny_ds.u[k, t - q + 1 : t],
            tiny_ds.d[k, t - r + 1 : t],
            tiny_ds.u[k, t : t + 1],
            tiny_ds.d[k, t : t + 1],
        )
        y[t + 1] = np.mean([m.predict(*h)[0] for m in members], axis=0)
    pred = e.predict(*history(tiny_ds, k, t0, e.config.lags, N))
    np.testing.assert_allclose(pred, y[t0 + 1:t0 + N + 1], rtol=1e-5)


def test_linear_ensemble_is_the_mean_arx_model(tiny_ds):
    cfg = SurrogateConfig("linear", lags=(2, 2, 1))
    a = Surrogate(cfg).fit(tiny_ds, TrainConfig(progress=False, ridge=1e-8))
    b = Surrogate(cfg).fit(tiny_ds, TrainConfig(progress=False, ridge=1e3))
    e = ensemble([a, b])
    assert e.config == cfg
    ea, aa, ba = e.to_arx(), a.to_arx(), b.to_arx()
    assert not np.allclose(aa.A, ba.A)  # the two members differ
    for name in ("A", "B", "C", "e"):
        np.testing.assert_allclose(getattr(ea, name), (getattr(aa, name) + getattr(ba, name)) / 2, rtol=1e-6, atol=1e-9)


def test_ensemble_saves_loads_and_keeps_member_metadata(mlps, tiny_ds, tmp_path):
    e = ensemble(mlps)
    m2 = load(e.save(tmp_path / "ens.pt"))
    assert m2.config == e.config
    h = history(tiny_ds, 0, 5, e.config.lags, 5)
    np.testing.assert_array_equal(m2.predict(*h), e.predict(*h))
    info = m2.metadata_["ensemble"]
    assert info["members"] == 3 and info["hidden"] == [12, 12, 7] and info["seeds"] == [0, 1, 2]
    assert len(info["member_metadata"]) == 3 and "train_config" in info["member_metadata"][1]
    assert m2.metadata_["dataset"] == mlps[0].metadata_["dataset"]


def test_ensemble_command_line(mlps, tmp_path, capsys):
    paths = [str(m.save(tmp_path / f"m{i}.pt")) for i, m in enumerate(mlps[:2])]
    assert cli(["ensemble", str(tmp_path / "e.pt"), *paths]) == 0
    assert "ensemble of 2 mlp (2, 3, 2) surrogates (hidden 24)" in capsys.readouterr().out
    assert load(tmp_path / "e.pt").metadata_["ensemble"]["members"] == 2


def test_ensemble_rejects_what_cannot_be_merged(mlps, fitted, tiny_ds):
    a = mlps[0]
    with pytest.raises(SurrogateError, match="at least two surrogates, received 1"):
        ensemble([a])
    with pytest.raises(SurrogateError, match="members: expected a sequence of fitted Surrogates, received Surrogate"):
        ensemble(a)
    with pytest.raises(SurrogateError, match=r"members\[1\]: expected a Surrogate, received str"):
        ensemble([a, "b.pt"])
    with pytest.raises(SurrogateError, match="not fitted"):
        ensemble([a, Surrogate(a.config)])
    with pytest.raises(SurrogateError, match="'linear' or 'mlp', received 'lstm'"):
        ensemble([fitted["lstm"], fitted["lstm"]])
    with pytest.raises(SurrogateError, match=r"members\[1\].config.kind: expected 'mlp'"):
        ensemble([a, fitted["linear"]])
    other_lags = Surrogate(SurrogateConfig(**{**a.config.__dict__, "lags": (1, 3, 2)})).fit(tiny_ds, TC)
    with pytest.raises(SurrogateError, match=r"members\[1\].config.lags: expected \(2, 3, 2\)"):
        ensemble([a, other_lags])
    other_data = Surrogate(a.config).fit(synthetic_dataset(seed=5), TC)
    with pytest.raises(SurrogateError, match=r"members\[1\].normalizer_.y_offset: differs"):
        ensemble([a, other_data])


def test_predictor_uses_block_diagonal_hidden_layers_of_equal_members(mlps, tiny_ds):
    """Block-aware passes (cost K, not K^2) give the dense passes' rollout, LTV-ARX model and VJP."""
    from surrogates import SurrogatePredictor
    from surrogates.planning_arx import BlockDiagonal

    e = ensemble(mlps[:2])
    fast = SurrogatePredictor(e)
    hidden = [W for W, _ in fast._rest[:-1]]
    assert hidden and all(isinstance(W, BlockDiagonal) and W.K == 2 for W in hidden)
    dense = SurrogatePredictor(e)
    dense._rest = [(W.toarray() if isinstance(W, BlockDiagonal) else W, b) for W, b in dense._rest]
    dense._rest_T = [np.ascontiguousarray(W.T) for W, _ in dense._rest]
    h = history(tiny_ds, 1, 5, e.config.lags, 7)
    np.testing.assert_allclose(fast.rollout(*h), dense.rollout(*h), rtol=1e-13, atol=1e-12)
    a, b = fast.linearize(*h), dense.linearize(*h)
    for name in ("A", "B", "C", "e"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12, atol=1e-12, err_msg=name)
    gy = np.random.default_rng(0).normal(size=(7, e.sizes[0]))
    np.testing.assert_allclose(fast.rollout_vjp(*h, gy), dense.rollout_vjp(*h, gy), rtol=1e-12, atol=1e-12)
    assert not isinstance(SurrogatePredictor(ensemble(mlps[1:]))._rest[0][0], BlockDiagonal)  # widths 12 and 7
