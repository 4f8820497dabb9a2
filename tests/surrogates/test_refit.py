"""Closed-loop refits (surrogates.refit): training periods outside the test windows, the recorded data."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from qpmpc.fancoil import FanCoil, fit_power_arx
from qpmpc.loop.defaults import ControlConfig
from surrogates.refit import closed_loop_dataset, concatenate, refit_dataset, scenario_windows, training_starts


def test_training_starts_miss_every_test_window_and_span_the_seasons() -> None:
    length, warm = 400 * 900.0, 86400.0
    starts = training_starts("bestest_air", 12, length, warmup_s=warm, seed=3)
    assert len(starts) == 12 and np.allclose(starts % 900.0, 0.0)
    for a, b in scenario_windows("bestest_air"):
        assert ((starts + length <= a) | (starts - warm >= b)).all()
    days = starts / 86400.0
    assert (days < 100).any() and ((days > 160) & (days < 260)).any() and (days > 300).any()
    with pytest.raises(ValueError, match="n: expected a positive integer"):
        training_starts("bestest_air", 0, length)


def test_scenario_windows_are_the_scenarios_warmup_and_test() -> None:
    w = dict((round(a / 86400.0), round(b / 86400.0)) for a, b in scenario_windows("bestest_air"))
    assert w[341 - 14] == 341 + 7  # peak_heat_day: 7-day warmup and 14-day test around day 341


@pytest.fixture(scope="module")
def small():  # type: ignore[no-untyped-def]
    from surrogates.control_data import generate_power_dataset

    ds = generate_power_dataset(n_trajectories=2, n_steps=24, seed=2, warmup_s=3600.0)
    cfg = ControlConfig(lags=(2, 2, 2), horizon=4, refit_iterations=0)
    return ds, cfg


def test_closed_loop_data_are_the_loop_as_run(small) -> None:  # type: ignore[no-untyped-def]
    ds, cfg = small
    start = 70 * 86400.0
    cl = closed_loop_dataset(ds, cfg, [start], 24, warmup_s=3600.0)
    assert (cl.output_names, cl.input_names, cl.disturbance_names) == (
        ds.output_names, ds.input_names, ds.disturbance_names)
    assert cl.split == ("train",) and cl.n_steps == 24
    t = np.asarray(cl.time_s)[0]
    np.testing.assert_allclose(t, start + 900.0 * np.arange(25))
    u = np.asarray(cl.u)[0]
    assert np.isfinite(u).all() and (u >= 0).all() and (np.minimum(u[:, 0], u[:, 1]) == 0).all()
    # the delivered heating power is what the measured gas power says (efficiency of the fan-coil)
    fc = FanCoil()
    iz, ih = ds.output_names.index(fc.zone_output), ds.output_names.index(fc.heating_output)
    y = np.asarray(cl.y)[0]
    heating = u[:, 0] > 0.2
    assert heating.any()  # a March day: the loop heats
    inst = y[1:, ih] * fc.heating_efficiency / 1000.0  # kW at the end of each step
    assert np.allclose(inst[heating], u[heating, 0], rtol=0.25)
    assert np.isfinite(np.asarray(cl.d)).all() and np.isfinite(y[:, iz]).all()
    # the disturbances are the emulator's (nominal) forecast at the steps' start times
    from cases.emulators import make_emulator

    emu = make_emulator("bestest_air")
    emu.set_step(900.0)
    emu.initialize(start, 3600.0)
    fcst = emu.get_forecast(["TDryBul"], 24 * 900.0, 900.0)
    np.testing.assert_allclose(np.asarray(cl.d)[0, :, cl.disturbance_names.index("TDryBul")],
                               np.asarray(fcst["TDryBul"])[:24])


def test_refit_appends_rounds_and_fits(small) -> None:  # type: ignore[no-untyped-def]
    ds, cfg = small
    assert refit_dataset(ds, cfg, iterations=0) is ds
    out = refit_dataset(ds, cfg, iterations=1, runs=1)
    assert out.n_trajectories == ds.n_trajectories + 1 and out.split[-1] == "train"
    m = fit_power_arx(out, out.output_names, ("TDryBul",), lags=(2, 2, 2))
    assert np.isfinite(m.A).all() and m.A[:, 0, 0].sum() < 1.0  # a stable zone
    bad = dataclasses.replace(out, disturbance_names=tuple(reversed(out.disturbance_names)))
    with pytest.raises(ValueError, match="disturbance_names: expected the same signals"):
        concatenate(ds, bad)


def test_prediction_errors_are_zero_for_the_data_generating_model() -> None:
    from qpmpc import ARXModel
    from surrogates.dataset import TrajectoryDataset
    from surrogates.refit import prediction_errors

    m = ARXModel(A=[[[0.7]], [[0.2]]], B=[[[0.3, -0.3]], [[0.1, -0.1]]], C=[[[0.05]], [[0.02]]], e=[0.5])
    rng = np.random.default_rng(0)
    K, T = 2, 30
    u = rng.uniform(0, 1, (K, T, 2))
    d = rng.normal(size=(K, T, 1))
    y = np.zeros((K, T + 1, 1))
    y[:, :2] = 1.0
    for k in range(K):
        y[k, 2:] = m.simulate(y[k, :2], u[k, :1], d[k, :1], u[k, 1:T], d[k, 1:T])
    ds = TrajectoryDataset(y, u, d, np.zeros((K, T + 1)), ("train",) * K, ("T",), ("a", "b"), ("d",))
    err = prediction_errors(m, ds, ("d",), "T", steps=(1, 4), stride=1)
    assert err[1] < 1e-9 and err[4] < 1e-9
    biased = ARXModel(A=m.A, B=m.B, C=m.C, e=[0.6])
    assert prediction_errors(biased, ds, ("d",), "T", steps=(1,), stride=1)[1] == pytest.approx(0.1, rel=1e-6)
