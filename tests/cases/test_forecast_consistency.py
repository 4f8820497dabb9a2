"""What the embedded emulator forecasts is what it then experiences (bestest_air)."""

from __future__ import annotations

import numpy as np
import pytest

from cases.emulators import make_emulator


@pytest.fixture(scope="module")
def day():  # type: ignore[no-untyped-def]
    emu = make_emulator("bestest_air")
    emu.set_scenario({"time_period": "peak_heat_day"})
    emu.set_step(900)
    fc = emu.get_forecast(["TDryBul", "HGloHor", "LowerSetp[1]", "UpperSetp[1]"], 86400, 900)
    states = [emu.advance({}) for _ in range(96)]
    emu.stop()
    return fc, states


def test_forecast_time_grid_is_the_control_grid(day) -> None:  # type: ignore[no-untyped-def]
    fc, states = day
    np.testing.assert_array_equal(np.array(fc["time"][1:], float), [s["time"] for s in states])


def test_comfort_bounds_forecast_are_the_set_points_then_used(day) -> None:  # type: ignore[no-untyped-def]
    """Under baseline control the thermostat follows the schedule that the forecast announced.

    The one exception is BOPTEST's own: its boundary file (made from a sampled baseline run)
    still holds the occupied set points at 18:00 sharp, when the thermostat schedule has
    already switched (``test_zero_order_hold_and_occupancy_artefact`` in test_boundary.py).
    """
    fc, states = day
    hour = (np.array(fc["time"][1:]) % 86400) / 3600.0
    for point, used in (("LowerSetp[1]", "con_oveTSetHea_u"), ("UpperSetp[1]", "con_oveTSetCoo_u")):
        diff = np.abs(np.array([s[used] for s in states]) - np.array(fc[point][1:]))
        assert set(hour[diff > 1e-9]) <= {18.0}, point
        assert (diff <= 1e-9).sum() >= len(diff) - 1
    assert len(set(fc["LowerSetp[1]"])) == 2  # the day contains both occupied and unoccupied periods


def test_weather_forecast_matches_the_weather_station(day) -> None:  # type: ignore[no-untyped-def]
    """Forecast = the reader curve sampled every 900 s; both coincide at multiples of 1800 s."""
    fc, states = day
    t = np.array(fc["time"][1:])
    on = (t % 1800) == 0
    for point, meas, tol_on, tol_all in (("TDryBul", "zon_weaSta_reaWeaTDryBul_y", 1e-6, 0.5),
                                         ("HGloHor", "zon_weaSta_reaWeaHGloHor_y", 1e-3, 60.0)):
        measured = np.array([s[meas] for s in states])
        diff = np.abs(measured - np.array(fc[point][1:]))
        assert diff[on].max() <= tol_on, point
        assert diff.max() <= tol_all, point
