"""Smoke test of benchmarks/paper_tables.py's training options on a tiny dataset (seconds)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.surrogates.conftest import synthetic_dataset

ROOT = Path(__file__).resolve().parents[2]


def _run(*args: str) -> list[dict]:
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "paper_tables.py"), *args], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    return [json.loads(line) for line in out.splitlines() if line.startswith("{")]


def test_table1_options_and_finetune(tmp_path):
    path = synthetic_dataset(K=5, T=60).save(tmp_path / "ds.npz")
    models = tmp_path / "m"
    (info,) = _run("table1", str(path), "--kinds", "mlp", "--epochs", "3", "--horizon-mlp", "4",
                   "--horizon-warmup", "2", "--lr-schedule", "cosine", "--lr-min", "1e-5", "--grad-clip", "1",
                   "--weights", "minmax",
                   "--val-horizon", "6", "--delta", "all", "--weight-decay", "1e-4", "--models", str(models),
                   "--output", str(tmp_path / "t1.csv"))
    assert info["rollout_horizon"] == 4 and info["temperatures"] == ["T"] and info["weight_decay"] == 1e-4
    assert set(info["test_minmax_per_output"]) == {"T", "P"}
    assert info["mse_minmax_temperatures"]["test"] > 0
    from surrogates import TrajectoryDataset, evaluate, load

    ds, m = TrajectoryDataset.load(path), load(models / "mlp_1-5-5.pt")
    assert m.metadata_["train_config"]["weight_decay"] == 1e-4
    for units, key in (("model", "mse"), ("minmax", "mse_minmax")):
        got = evaluate(m, ds, horizon=40, stride=1, units=units)
        assert got == pytest.approx(info[key], rel=1e-9)
    assert info["mse_minmax_temperatures"] == pytest.approx(evaluate(m, ds, 40, 1, "minmax", outputs=["T"]), rel=1e-9)
    assert sum(info["test_minmax_per_output"].values()) / 2 == pytest.approx(info["mse_minmax"]["test"], rel=1e-9)
    with (tmp_path / "t1.csv").open(newline="") as fh:  # --output FILE.csv: one row per model, as printed
        (row,) = list(csv.DictReader(fh))
    assert row["model"] == "mlp (1, 5, 5)"
    assert float(row["min-max: Test"]) == pytest.approx(info["mse_minmax"]["test"] * 1e5, rel=1e-3)
    (ft,) = _run("table1", str(path), "--kinds", "mlp", "--epochs", "2", "--init", str(models / "mlp_1-5-5.pt"),
                 "--lr-schedule", "plateau", "--lr-step", "1")
    assert ft["init"].endswith("mlp_1-5-5.pt") and ft["epochs_run"] == 2
    assert ft["predict_delta"] is True  # the initial model's (all outputs), not --delta's default (temperatures)


def test_time_of_day_disturbances(tmp_path):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        from paper_tables import with_time_of_day
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    ds = synthetic_dataset(K=3, T=100)
    tod = with_time_of_day(ds)
    assert tod.disturbance_names == ("TOut", "tod_sin", "tod_cos")
    assert tod.d.shape == (3, 100, 3)
    import numpy as np

    np.testing.assert_allclose(tod.d[..., :1], ds.d)
    np.testing.assert_allclose(tod.d[0, 96, 1:], [0.0, 1.0], atol=1e-12)  # 96 x 900 s = one day
    np.testing.assert_allclose(tod.d[0, 24, 1:], [1.0, 0.0], atol=1e-12)  # 06:00
    (info,) = _run("table2", str(ds.save(tmp_path / "ds.npz")), "--grid", "1,1,2", "--epochs", "1", "--time-of-day")
    assert info["epochs_run"] == 1


def test_one_step_by_hour_matches_the_one_step_rollout_error(tmp_path):
    """benchmarks/studies/one_step_by_hour.py: its per-output one-step errors are evaluate's 1-step min-max
    errors, and its hourly shares of a model with the clock add up to the whole."""
    import numpy as np

    from surrogates import Surrogate, SurrogateConfig, TrainConfig, with_time_of_day
    from surrogates.evaluate import output_ranges, rollout_errors

    ds = synthetic_dataset(K=4, T=120)
    path = ds.save(tmp_path / "ds.npz")
    m = Surrogate(SurrogateConfig("linear", lags=(1, 2, 2))).fit(with_time_of_day(ds), TrainConfig(progress=False))
    m.save(tmp_path / "m.pt")
    sys.path.insert(0, str(ROOT / "benchmarks" / "studies"))
    try:
        from one_step_by_hour import main, one_step_errors
    finally:
        sys.path.remove(str(ROOT / "benchmarks" / "studies"))
    full = with_time_of_day(ds)
    err, start = one_step_errors(m, full, "test")
    expected = rollout_errors(m, full.select("test"), horizon=1, scale=output_ranges(full))[0]
    np.testing.assert_allclose(err.mean(axis=0), expected, rtol=1e-9)
    assert np.all(np.isin(start, full.time_s))
    script = ROOT / "benchmarks" / "studies" / "one_step_by_hour.py"
    out = subprocess.run([sys.executable, str(script), str(tmp_path / "m.pt"), str(path)],
                         cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert "one-step min-max MSE (x1e-5), test split" in out and "all outputs:" in out
    with pytest.raises(SystemExit, match="--outputs: expected names among"):
        main([str(tmp_path / "m.pt"), str(path), "--outputs", "nope"])


def test_generate_records_extra_outputs_after_the_default_ones(tmp_path):
    from cases.specs import get_spec
    from surrogates import TrajectoryDataset

    out = tmp_path / "g"
    subprocess.run([sys.executable, str(ROOT / "benchmarks" / "paper_tables.py"), "generate", "bestest_air", "2", "3",
                    str(out), "--warmup-days", "0.05", "--extra-outputs", "fcu_reaFloSup_y"],
                   cwd=ROOT, capture_output=True, text=True, check=True)
    ds = TrajectoryDataset.load(out / "dataset.npz")
    assert ds.output_names == get_spec("bestest_air").outputs + ("fcu_reaFloSup_y",)
    assert ds.y.shape == (2, 4, 5)
    assert ds.units["fcu_reaFloSup_y"] == get_spec("bestest_air").measurements["fcu_reaFloSup_y"].unit


def test_generate_records_extra_disturbances(tmp_path):
    """``paper_tables.py generate --extra-disturbances``: the names follow the case's, with the same
    trajectories as without them (the extra columns do not change the random inputs)."""
    import numpy as np

    from cases.specs import get_spec
    from surrogates import TrajectoryDataset

    base = [sys.executable, str(ROOT / "benchmarks" / "paper_tables.py"), "generate", "bestest_air", "2", "6"]
    for out, extra in ((tmp_path / "a", []), (tmp_path / "b", ["--extra-disturbances", "TBlaSky", "tod_sin"])):
        subprocess.run([*base, str(out), "--warmup-days", "0", *extra], cwd=ROOT, capture_output=True, check=True)
    a, b = (TrajectoryDataset.load(tmp_path / n / "dataset.npz") for n in "ab")
    assert b.disturbance_names == tuple(get_spec("bestest_air").disturbances) + ("TBlaSky", "tod_sin")
    np.testing.assert_array_equal(a.y, b.y)
    np.testing.assert_array_equal(a.d, b.d[..., :-2])
    np.testing.assert_allclose(b.d[..., -1], np.sin(2 * np.pi * (b.time_s[:, :-1] % 86400.0) / 86400.0), atol=1e-15)


def test_generate_fixed_input_is_recorded_and_applied(tmp_path):
    """``paper_tables.py generate --fixed-input``: the value lands in the metadata and in the emulator
    (multizone's AHU fan held at one speed changes the fan power the baseline fan control gives)."""
    import numpy as np

    from surrogates import TrajectoryDataset

    base = [sys.executable, str(ROOT / "benchmarks" / "paper_tables.py"), "generate", "multizone_office_simple_air",
            "2", "3"]
    for out, extra in ((tmp_path / "a", []), (tmp_path / "b", ["--fixed-input", "hvac_oveAhu_yFan_u=0.6"])):
        subprocess.run([*base, str(out), "--warmup-days", "0.05", *extra], cwd=ROOT, capture_output=True, check=True)
    a, b = (TrajectoryDataset.load(tmp_path / n / "dataset.npz") for n in "ab")
    assert b.metadata["generation"]["fixed_inputs"] == {"hvac_oveAhu_yFan_u": 0.6}
    assert a.metadata["generation"]["fixed_inputs"] == {}
    np.testing.assert_array_equal(a.u, b.u)
    fan = list(b.output_names).index("hvac_reaAhu_PFanSup_y")
    assert np.abs(a.y[:, 1:, fan] - b.y[:, 1:, fan]).max() > 1.0  # W
    bad = subprocess.run([*base, str(tmp_path / "c"), "--fixed-input", "hvac_oveAhu_yFan_u=fast"], cwd=ROOT,
                         capture_output=True, text=True, check=False)
    assert bad.returncode == 2
    assert "--fixed-input: expected NAME=VALUE with a number, received 'hvac_oveAhu_yFan_u=fast'" in bad.stderr


def test_ensembles_table_scores_every_combination(tmp_path):
    from surrogates import Surrogate, SurrogateConfig, TrainConfig, TrajectoryDataset, ensemble, evaluate, load

    ds = synthetic_dataset(K=5, T=60)
    path = ds.save(tmp_path / "ds.npz")
    paths = []
    for s in range(3):
        m = Surrogate(SurrogateConfig("mlp", lags=(1, 2, 2), hidden=8, layers=2, seed=s)).fit(
            ds, TrainConfig(epochs=2, progress=False))
        paths.append(str(m.save(tmp_path / f"m{s}.pt")))
    out = tmp_path / "table.md"
    infos = _run("ensembles", str(path), *(f"{n}={p}" for n, p in zip("abc", paths)), "--max-members", "2",
                 "--stride", "1", "--output", str(out))
    assert [i["members"] for i in infos] == [["a"], ["b"], ["c"], ["a", "b"], ["a", "c"], ["b", "c"]]
    assert [i["hidden"] for i in infos] == [8, 8, 8, 16, 16, 16]
    ds2 = TrajectoryDataset.load(path)
    want = evaluate(ensemble([load(paths[0]), load(paths[2])]), ds2, 40, 1, "minmax")
    assert infos[4]["mse_minmax"] == pytest.approx(want, rel=1e-9)
    text = out.read_text()
    best = min(infos, key=lambda i: i["mse_minmax"]["val"])
    assert text.count("**") == 2 + 2 * 5  # the title and the five score cells of the best row
    assert f"| {' + '.join(best['members'])} | {best['hidden']} | **" in text
    _run("ensembles", str(path), *(f"{n}={p}" for n, p in zip("abc", paths)), "--max-members", "1",
         "--stride", "1", "--output", str(tmp_path / "e.csv"))
    with (tmp_path / "e.csv").open(newline="") as fh:  # --output FILE.csv: one row per ensemble
        rows = list(csv.DictReader(fh))
    assert [r["members"] for r in rows] == ["a", "b", "c"]
    assert float(rows[2]["min-max: Val"]) == pytest.approx(infos[2]["mse_minmax"]["val"] * 1e5, rel=1e-3)
    bad = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "paper_tables.py"), "ensembles", str(path),
                          paths[0]], cwd=ROOT, capture_output=True, text=True)
    assert bad.returncode != 0 and "expected NAME=MODEL.pt" in bad.stderr
