from __future__ import annotations

import numpy as np
import pytest

from qpmpc.cli.surrogates import main
from surrogates import (
    SurrogateConfig,
    TrainConfig,
    evaluate,
    format_table,
    lag_study,
    rollout_mse,
)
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
    rows = lag_study(
        ds, SurrogateConfig("mlp", **TINY), [(1, 1, 1), (2, 2, 1)], TrainConfig(epochs=1, progress=False), horizon=5
    )
    assert [r[0] for r in rows] == ["(1, 1, 1)", "(2, 2, 1)"]
    path = ds.save(tmp_path / "ds.npz")
    assert (
        main(
            ["lag-study", str(path), "--kind", "linear", "--lags", "1,1,1", "2,1,1", "--epochs", "1", "--horizon", "5"]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "| (2, 1, 1) |" in out
    from surrogates import Surrogate

    mp = Surrogate(SurrogateConfig("linear")).fit(ds, TrainConfig(progress=False)).save(tmp_path / "m.pt")
    assert main(["table", str(path), str(mp), "--horizon", "5"]) == 0
    assert "| linear (1, 1, 1) |" in capsys.readouterr().out


def test_prediction_plot(fitted, tiny_ds, tmp_path):
    pytest.importorskip("matplotlib", reason="matplotlib not installed (extra: plot)")
    from surrogates import plot_predictions

    fig = plot_predictions(
        fitted["mlp"], tiny_ds, trajectory=0, output="T", horizon=8, every=10, path=tmp_path / "p.png"
    )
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


def test_per_output_breakdown(fitted, tiny_ds, tmp_path, capsys):
    from surrogates import SurrogateError, output_ranges
    from surrogates.evaluate import format_per_output, per_output, rollout_errors

    m = fitted["lstm"]
    test = tiny_ds.select("test")
    e = rollout_errors(m, test, horizon=6, stride=2)
    assert e.shape == (6, 2) and (e >= 0).all()
    assert rollout_mse(m, test, 6, 2) == pytest.approx(e.mean(), rel=1e-12)
    # one output: the manual per-output average over windows and steps
    p, q, r = m.config.lags
    errs = []
    for t in range(max(p, q, r) - 1, test.n_steps - 6 + 1, 2):
        pred = m.predict(test.y[0, t - p + 1:t + 1], test.u[0, t - q + 1:t], test.d[0, t - r + 1:t],
                         test.u[0, t:t + 6], test.d[0, t:t + 6])
        errs.append(((pred - test.y[0, t + 1:t + 7]) / m.normalizer_.y_scale) ** 2)
    np.testing.assert_allclose(e, np.mean(errs, axis=0), rtol=1e-4)
    assert rollout_mse(m, test, 6, 2, outputs=["P"]) == pytest.approx(e[:, 1].mean())
    assert rollout_mse(m, test, 6, 2, outputs=[0]) == pytest.approx(e[:, 0].mean())
    sub = evaluate(m, tiny_ds, horizon=6, stride=2, units="minmax", outputs=["T"])
    assert sub["test"] == pytest.approx(rollout_errors(m, test, 6, 2, scale=output_ranges(tiny_ds))[:, 0].mean())
    for bad in (["X"], [5], [0, 0], [], [True]):
        with pytest.raises(SurrogateError, match="outputs: expected"):
            rollout_mse(m, test, 6, 2, outputs=bad)
    res = per_output(m, tiny_ds, "test", horizon=6, stride=2, units="minmax")
    assert res["outputs"] == ("T", "P")
    assert res["share"].sum() == pytest.approx(1.0)
    assert res["mse"] == pytest.approx(evaluate(m, tiny_ds, 6, 2, "minmax")["test"])
    np.testing.assert_allclose(res["per_step"], res["errors"].mean(axis=1))
    table = format_per_output(res, "B", steps=(1, 6, 40))
    assert "| T |" in table and "| all outputs |" in table and "step 6" in table and "step 40" not in table
    with pytest.raises(SurrogateError, match="split: expected"):
        per_output(m, tiny_ds, "holdout", horizon=6)
    path = tiny_ds.save(tmp_path / "ds.npz")
    mp = m.save(tmp_path / "lstm.pt")
    assert (
        main(["table", str(path), str(mp), "--horizon", "6", "--units", "minmax", "--per-output", "--outputs", "T"])
        == 0
    )
    out = capsys.readouterr().out
    assert "outputs T" in out and "per-output 6-step rollout MSE" in out and "| P |" in out


def test_package_command_line_runs_without_runpy_warning():
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-W", "error::RuntimeWarning", "-m", "surrogates", "table", "--help"],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "usage: python -m surrogates table" in out.stdout
    assert "RuntimeWarning" not in out.stderr
