"""Set-points in °C on plots; surrogate errors in physical units (consistent with the normalised ones)."""

from __future__ import annotations

import numpy as np
import pytest


def test_temperature_inputs_are_plotted_in_celsius() -> None:
    from types import SimpleNamespace

    from qpmpc.loop.artifacts import _kelvin_inputs

    run = SimpleNamespace(case="bestest_air", inputs=("fcu_oveTSup_u", "fcu_oveFan_u"), u=np.zeros((3, 2)))
    assert _kelvin_inputs([run]) == [True, False]
    other = SimpleNamespace(case="not_registered", inputs=("a_u", "b_u"),
                            u=np.array([[293.0, 0.5], [295.0, 0.7], [np.nan, 0.1]]))
    assert _kelvin_inputs([other]) == [True, False]


def test_physical_rmse_is_the_normalised_error_rescaled() -> None:
    pytest.importorskip("torch")
    from surrogates import Surrogate, SurrogateConfig, TrainConfig, TrajectoryDataset
    from surrogates.evaluate import format_physical, physical_errors, rollout_errors

    rng = np.random.default_rng(0)
    K, T = 4, 60
    u = rng.uniform(size=(K, T, 1))
    y = np.zeros((K, T + 1, 2))
    y[:, 0] = [293.0, 1000.0]
    for t in range(T):
        y[:, t + 1, 0] = 0.9 * y[:, t, 0] + 0.1 * 293.0 + 2.0 * u[:, t, 0] + 0.05 * rng.normal(size=K)
        y[:, t + 1, 1] = 1000.0 + 3000.0 * u[:, t, 0] + 50.0 * rng.normal(size=K)
    ds = TrajectoryDataset(y, u, np.zeros((K, T, 0)), np.zeros((K, T + 1)), ("train", "train", "val", "test"),
                           ("T_y", "P_y"), ("x_u",), (), units={"T_y": "K", "P_y": "W"})
    m = Surrogate(SurrogateConfig("linear", lags=(1, 1, 1))).fit(ds, TrainConfig(progress=False))
    r = physical_errors(m, ds, "test", horizon=10)
    z = rollout_errors(m, ds.select("test"), horizon=10)
    assert np.allclose(r["rmse"], np.sqrt(z.mean(axis=0)) * m.normalizer_.y_scale)
    assert r["units"] == ("K", "W") and 0.01 < r["rmse"][0] < 1.0 and 10.0 < r["rmse"][1] < 200.0
    table = format_physical(r, steps=(1, 10))
    assert "| T_y | K |" in table and "| P_y | kW |" in table
