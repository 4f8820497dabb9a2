"""The derived clock disturbances (time of day) of cases.clock."""

from __future__ import annotations

import doctest

import numpy as np
import pytest

import cases.clock
from cases.clock import (
    CLOCK_SIGNALS,
    TIME_OF_DAY,
    clock_values,
    disturbance_points,
    is_clock_signal,
    split_names,
)
from cases.specs import get_spec

H = 3600.0


@pytest.mark.parametrize(("time_s", "sin", "cos"), [
    (0.0, 0.0, 1.0),                       # 00:00, 1 January
    (6 * H, 1.0, 0.0),                     # 06:00
    (12 * H, 0.0, -1.0),                   # 12:00
    (18 * H, -1.0, 0.0),                   # 18:00
    (341 * 86400.0 + 6 * H, 1.0, 0.0),     # 06:00 of day 341 (BOPTEST time: seconds since 1 January)
    (86400.0, 0.0, 1.0),                   # midnight again
])
def test_known_times(time_s: float, sin: float, cos: float) -> None:
    np.testing.assert_allclose(clock_values(TIME_OF_DAY, [time_s]), [[sin, cos]], atol=1e-12)
    np.testing.assert_allclose(clock_values(("tod_cos", "tod_sin"), time_s), [cos, sin], atol=1e-12)


def test_formula_shape_and_units() -> None:
    t = np.arange(0.0, 3 * 86400.0, 900.0).reshape(3, -1) + 123.0
    v = clock_values(TIME_OF_DAY, t)
    assert v.shape == t.shape + (2,)
    phase = 2 * np.pi * (t % 86400.0) / 86400.0
    np.testing.assert_allclose(v[..., 0], np.sin(phase), rtol=0, atol=1e-15)
    np.testing.assert_allclose(v[..., 1], np.cos(phase), rtol=0, atol=1e-15)
    np.testing.assert_allclose(v[0], v[1])  # period one day
    assert {n: p.unit for n, p in CLOCK_SIGNALS.items()} == {"tod_sin": "1", "tod_cos": "1"}
    assert is_clock_signal("tod_sin") and not is_clock_signal("TDryBul")
    assert split_names(["TDryBul", "tod_cos", "HGloHor", "tod_sin"]) == (["TDryBul", "HGloHor"], ["tod_cos", "tod_sin"])


def test_disturbance_points_are_forecast_points_and_the_clock() -> None:
    spec = get_spec("bestest_air")
    pool = disturbance_points(spec)
    assert list(pool)[: len(spec.forecast_points)] == list(spec.forecast_points)
    assert pool["tod_sin"].unit == "1" and "tod_sin" not in spec.forecast_points


def test_unknown_names_and_bad_times_raise() -> None:
    with pytest.raises(ValueError, match=r"names: expected clock signals \['tod_sin', 'tod_cos'\], "
                                         r"received unknown \['TDryBul'\]"):
        clock_values(["tod_sin", "TDryBul"], [0.0])
    with pytest.raises(ValueError, match="time_s: expected finite times"):
        clock_values(TIME_OF_DAY, [0.0, np.nan])


def test_docstring_examples() -> None:
    assert doctest.testmod(cases.clock, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE).failed == 0
