"""Scoreboard rows and summary line (qpmpc.loop.scoreboard); a short closed loop of the default
configuration with its estimator."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from qpmpc.loop.scoreboard import score_row, summary_line, write_results


def _run(cost, tdis, fallbacks=0, steps=100):
    kpis = {"cost_tot": cost, "tdis_tot": tdis, "ener_tot": 1.0, "idis_tot": 0.0}
    s = {"steps": steps, "fallbacks": fallbacks, "step_time_median_s": 1e-3, "step_time_p90_s": 2e-3,
         "wall_time_s": 1.0}
    return SimpleNamespace(kpis=kpis, summary=lambda: s)


def test_rows_mark_dominance_tuning_and_ratios(tmp_path):
    base = _run(1.0, 2.0)
    rows = [score_row("bestest_air", "peak_heat_day", "dynamic", _run(0.9, 1.0), base, label="x"),
            score_row("bestest_air", "mix_day", "constant", _run(1.1, 1.0, fallbacks=2), base, label="x")]
    assert rows[0]["set"] == "tuned" and rows[1]["set"] == "held-out"
    assert rows[0]["dominates"] and not rows[1]["dominates"]
    assert rows[0]["cost_ratio"] == pytest.approx(0.9) and rows[1]["fallback_pct"] == pytest.approx(2.0)
    assert summary_line(rows) == "kpi_dominated=1/2 cost_ratio_mean=1.0000 tdis_ratio_mean=0.5000"
    paths = write_results(rows, tmp_path, "bestest_air", "cmd")
    text = paths["md"].read_text()
    assert "held-out" in text and text.strip().endswith("```") and "kpi_dominated=1/2" in text
    assert paths["csv"].read_text().count("\n") == 3


def test_default_configuration_runs_closed_loop_with_its_estimator():
    from cases.emulators import make_emulator
    from qpmpc.loop.defaults import ControlConfig, build_default
    from qpmpc.loop.runner import run_closed_loop
    from surrogates.control_data import generate_power_dataset

    ds = generate_power_dataset(n_trajectories=2, n_steps=40, seed=2, warmup_s=3600.0)
    built = build_default(ds, config=ControlConfig(lags=(2, 2, 2)))
    res = run_closed_loop(make_emulator("bestest_air"), built.formulation, built.controller, start_time_s=30 * 86400.0,
                          warmup_s=3600.0, steps=6, estimator=built.estimator)
    assert res.source == ["solution"] * 6 and not res.faults
    assert np.isfinite(res.u).all() and (res.u >= -1e-9).all()
    assert math.isfinite(built.estimator.delta[0])


def test_power_excitation_starts_on_the_control_grid():
    # a schedule change (internal gains at 08:00) must fall on a step boundary, as in the closed loop
    from surrogates.control_data import generate_power_dataset

    ds = generate_power_dataset(n_trajectories=3, n_steps=2, seed=5, warmup_s=900.0, step_s=900.0)
    assert np.allclose(np.asarray(ds.time_s)[:, 0] % 900.0, 0.0)
