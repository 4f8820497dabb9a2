"""The comfort band over a whole step (Weights.band_envelope): the tighter of its two ends bounds y[t+1]."""

from __future__ import annotations

import numpy as np
import pytest

from qpmpc import ProblemError
from qpmpc.loop import Weights, formulate

Y = ("zon_reaTRooAir_y", "fcu_reaPCoo_y", "fcu_reaPFan_y", "fcu_reaPHea_y")


def _data(envelope: bool, margin: float = 0.0, upper: float | None = None):  # type: ignore[no-untyped-def]
    form = formulate("bestest_air", Y, None, ("TDryBul",), horizon=6, electricity_price="dynamic",
                     weights=Weights(comfort_margin_K=margin, band_envelope=envelope, comfort_margin_upper_K=upper))
    N = form.horizon
    fc = {p: np.ones(N + 1) for p in form.forecast_points}
    # occupied until the sample at index 2, unoccupied after: the change falls inside step 2
    fc["LowerSetp[1]"] = np.array([294.15, 294.15, 294.15, 288.15, 288.15, 288.15, 294.15])
    fc["UpperSetp[1]"] = np.array([297.15, 297.15, 297.15, 303.15, 303.15, 303.15, 297.15])
    return form.step_data(np.array([[293.0, 0.0, 0.0, 0.0]]), np.zeros((1, 2)), np.zeros((0, 1)), fc)


def test_envelope_bounds_each_step_by_the_tighter_end() -> None:
    plain, env = _data(False), _data(True)
    lo_fc = np.array([294.15, 294.15, 294.15, 288.15, 288.15, 288.15, 294.15])
    hi_fc = np.array([297.15, 297.15, 297.15, 303.15, 303.15, 303.15, 297.15])
    np.testing.assert_allclose(plain.y_lo[:, 0], lo_fc[1:])
    np.testing.assert_allclose(env.y_lo[:, 0], np.maximum(lo_fc[1:], lo_fc[:-1]))
    np.testing.assert_allclose(env.y_hi[:, 0], np.minimum(hi_fc[1:], hi_fc[:-1]))
    assert env.y_lo[2, 0] == pytest.approx(294.15) and plain.y_lo[2, 0] == pytest.approx(288.15)
    # only the comfort bounds: the power floors are unchanged
    np.testing.assert_allclose(env.y_lo[:, 1:], plain.y_lo[:, 1:])
    # the margin still shrinks the enveloped band
    np.testing.assert_allclose(_data(True, 0.1).y_lo[:, 0], env.y_lo[:, 0] + 0.1)


def test_upper_margin_apart_from_the_lower_one() -> None:
    env = _data(True)
    both = _data(True, 0.02, 0.06)
    np.testing.assert_allclose(both.y_lo[:, 0], env.y_lo[:, 0] + 0.02)
    np.testing.assert_allclose(both.y_hi[:, 0], env.y_hi[:, 0] - 0.06)
    np.testing.assert_allclose(_data(True, 0.05).y_hi[:, 0], env.y_hi[:, 0] - 0.05)  # default: the same margin


def test_bad_band_options_name_the_field() -> None:
    with pytest.raises(ProblemError, match="band_envelope: expected a bool"):
        Weights(band_envelope=1)  # type: ignore[arg-type]
    with pytest.raises(ProblemError, match="comfort_margin_upper_K: expected a non-negative"):
        Weights(comfort_margin_upper_K=-0.1)
