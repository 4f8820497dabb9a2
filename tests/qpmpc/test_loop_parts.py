"""The closed-loop runner's parts: options object, forecast source, band shift, recorder."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from cases.client import BoptestConnectionError
from cases.emulators import make_emulator
from qpmpc import ProblemError
from qpmpc.loop import formulate, run_closed_loop
from qpmpc.loop.estimate import BandShift
from qpmpc.loop.forecast import ForecastSource
from qpmpc.loop.runner import LoopOptions

CASE, PERIOD = "bestest_air", "peak_heat_day"


@pytest.fixture(scope="module")
def form():
    return formulate(CASE, ("zon_reaTRooAir_y",), None, ("TDryBul",), horizon=4, electricity_price="dynamic")


def test_loop_options_validate_and_exclude_the_keywords(form) -> None:
    with pytest.raises(ProblemError, match="offset_gain: expected a number in"):
        LoopOptions(offset_gain=1.5)
    with pytest.raises(ProblemError, match=r"options: expected either options or the keywords \['retries'\]"):
        run_closed_loop(make_emulator(CASE), form, None, time_period=PERIOD, steps=1, retries=1,
                        options=LoopOptions())
    with pytest.raises(ProblemError, match="options: expected a LoopOptions, got dict"):
        run_closed_loop(make_emulator(CASE), form, None, time_period=PERIOD, steps=1,
                        options={"retries": 1})  # type: ignore[arg-type]
    a = run_closed_loop(make_emulator(CASE), form, None, time_period=PERIOD, steps=3, retries=1)
    b = run_closed_loop(make_emulator(CASE), form, None, time_period=PERIOD, steps=3, options=LoopOptions(retries=1))
    assert np.array_equal(a.y, b.y) and a.source == b.source


class _Lossy:
    def __init__(self, inner, lose: set[int]) -> None:
        self.inner, self.lose, self.n = inner, lose, 0

    def get_forecast(self, *a):
        self.n += 1
        if self.n - 1 in self.lose:
            raise BoptestConnectionError("GET /forecast: connection lost (injected)", url="http://test/forecast")
        return self.inner.get_forecast(*a)


def test_forecast_source_bridges_a_lost_forecast_with_the_previous_one_shifted(form) -> None:
    emu = make_emulator(CASE)
    emu.set_step(form.step_s)
    emu.set_scenario({"electricity_price": "dynamic", "time_period": PERIOD})
    faults: Counter[str] = Counter()
    messages: list[str] = []
    src = ForecastSource(_Lossy(emu, {0, 2}), form, faults, messages, retries=0, retry_wait_s=0.0)
    with pytest.raises(OSError):
        src.get(0, 0.0)  # lost with nothing to bridge with
    assert src.last is None
    first = src.get(0, 0.0)
    bridged = src.get(1, form.step_s)
    assert faults == Counter(forecast_connection_error=2, forecast_reused=1) and "step 1" in messages[0]
    for k, v in first.items():
        assert bridged[k].shape == v.shape
        assert np.array_equal(bridged[k][:-1], v[1:])
        assert bridged[k][-1] == (v[-1] + form.step_s if k == "time" else v[-1])
    assert src.last is bridged and "TDryBul" in src.points


def test_band_shift_filters_the_prediction_error_and_clips_it(form) -> None:
    idx = list(form.comfort_indices)
    assert idx, "the formulation has a comfort output"
    band = BandShift(form, (1, 1, 1), 0.5)
    assert band.shift() is not None and not band.shift().any() and not band.has_estimator
    y = np.full(form.ny, 295.0)
    band.update(1, y)  # no prediction yet: no change
    assert not band.shift().any()
    band.predicted = y + 2.0
    band.update(2, y)
    assert np.allclose(band.shift(), 1.0)  # 0 + 0.5 * (2 - 0)
    band.predicted = y + 100.0
    band.update(3, y)
    assert np.allclose(band.shift(), 3.0)  # clipped to ±3 K
    assert BandShift(form, (1, 1, 1), 0.0).shift() is None
    with pytest.raises(ProblemError, match="estimator: expected a qpmpc.estimation.OffsetEstimator, got str"):
        BandShift(form, (1, 1, 1), 0.0, estimator="kalman")
