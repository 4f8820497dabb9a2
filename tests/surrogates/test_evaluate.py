from __future__ import annotations

import numpy as np
import pytest

from surrogates import (
    SurrogateConfig,
    TrainConfig,
    evaluate,
    format_table,
    lag_study,
    rollout_mse,
)
from surrogates.evaluate import main
from tests.surrogates.conftest import TINY, synthetic_dataset


def test_metric_matches_manual_rollouts(fitted, tiny_ds):
    m = fitted["mlp"]
    p, q, r = m.config.lags
    test = tiny_ds.select("test")
    H = 5
    errs = []
    for t in range(max(p, q, r) - 1, test.n_steps - H + 1, 3):
        pred = m.predict(test.y[0, t - p + 1:t + 1], test.u[0, t - q + 1:t], test.d[0, t - r + 1:t],
                         test.u[0, t:t + H], test.d[0, t:t + H])
        errs.append(((pred - test.y[0, t + 1:t + H + 1]) / m.normalizer_.y_scale) ** 2)
    manual = float(np.mean(errs))
    assert rollout_mse(m, test, horizon=H, stride=3) == pytest.approx(manual, rel=1e-4)
    res = evaluate(m, tiny_ds, horizon=H)
    assert set(res) == {"train", "val", "test"}
    table = format_table([("mlp", res)], "T")
    assert "| mlp |" in table and "Test MSE (x1e-5)" in table


def test_lag_study_and_cli(tmp_path, capsys):
    ds = synthetic_dataset(K=4, T=25)
    rows = lag_study(ds, SurrogateConfig("mlp", **TINY), [(1, 1, 1), (2, 2, 1)], TrainConfig(epochs=1, progress=False), horizon=5)
    assert [r[0] for r in rows] == ["(1, 1, 1)", "(2, 2, 1)"]
    path = ds.save(tmp_path / "ds.npz")
    assert main(["lag-study", str(path), "--kind", "linear", "--lags", "1,1,1", "2,1,1", "--epochs", "1", "--horizon", "5"]) == 0
    out = capsys.readouterr().out
    assert "| (2, 1, 1) |" in out
    from surrogates import Surrogate

    mp = Surrogate(SurrogateConfig("linear")).fit(ds, TrainConfig(progress=False)).save(tmp_path / "m.pt")
    assert main(["table", str(path), str(mp), "--horizon", "5"]) == 0
    assert "| linear (1, 1, 1) |" in capsys.readouterr().out


def test_prediction_plot(fitted, tiny_ds, tmp_path):
    pytest.importorskip("matplotlib", reason="matplotlib not installed (extra: plot)")
    from surrogates import plot_predictions

    fig = plot_predictions(fitted["mlp"], tiny_ds, trajectory=0, output="T", horizon=8, every=10, path=tmp_path / "p.png")
    assert (tmp_path / "p.png").stat().st_size > 1000
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_minmax_units(fitted, tiny_ds):
    from surrogates import output_ranges

    m = fitted["mlp"]
    z = evaluate(m, tiny_ds, horizon=4, stride=2)
    mm = evaluate(m, tiny_ds, horizon=4, stride=2, units="minmax")
    rng = output_ranges(tiny_ds)
    test = tiny_ds.select("test")
    manual = rollout_mse(m, test, 4, 2, scale=rng)
    assert mm["test"] == pytest.approx(manual)
    assert mm["test"] != pytest.approx(z["test"])
    from surrogates import SurrogateError

    with pytest.raises(SurrogateError, match="units: expected"):
        evaluate(m, tiny_ds, units="kelvin")
