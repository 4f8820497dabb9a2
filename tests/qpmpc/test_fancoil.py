"""Delivered-power parametrisation of the fan-coil (qpmpc.fancoil) and its formulation."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from qpmpc.errors import ProblemError
from qpmpc.fancoil import POWER_INPUTS, FanCoil, fit_power_arx
from qpmpc.loop.formulation import formulate

OUTS = ("zon_reaTRooAir_y", "fcu_reaPCoo_y", "fcu_reaPFan_y", "fcu_reaPHea_y")


@pytest.mark.parametrize("q, t0, t1", [([2.0, 0.0], 294.15, 294.15), ([0.0, 1.5], 298.0, 297.0),
                                       ([3.0, 0.0], 291.0, 293.5), ([0.0, 0.0], 295.0, None)])
def test_signals_deliver_the_power(q, t0, t1):
    fc = FanCoil()
    t_sup, fan = fc.signals(q, t0, t1)
    assert fc.t_sup_min <= t_sup <= fc.t_sup_max and 0.0 <= fan <= 1.0
    got = float(fc.step_energy_kw(t_sup, fan, t0, t0 if t1 is None else t1))
    assert got == pytest.approx(q[0] - q[1], abs=1e-9)


def test_signals_saturate_beyond_capacity():
    fc = FanCoil()
    cap = fc.capacity_kw(294.15)
    t_sup, fan = fc.signals([cap[0] * 2, 0.0], 294.15)
    assert (t_sup, fan) == (fc.t_sup_max, 1.0)
    with pytest.raises(ProblemError, match="q_kw"):
        fc.signals([1.0], 294.15)


def test_step_energy_is_the_mean_of_an_exponential_approach():
    fc = FanCoil()
    tau, dt, t_sup, t0 = 600.0, 900.0, 313.15, 293.15
    s = np.linspace(0.0, dt, 20001)
    t_zone = t_sup - (t_sup - t0) * np.exp(-s / tau)
    exact = fc.mcp_kw_k * 0.4 * np.trapezoid(t_sup - t_zone, s) / dt
    assert float(fc.step_energy_kw(t_sup, 0.4, t0, t_zone[-1])) == pytest.approx(exact, rel=1e-6)


def test_fit_recovers_a_linear_plant_and_exact_power_rows():
    rng = np.random.default_rng(0)
    K, T = 6, 300
    y = np.zeros((K, T + 1, 4))
    u = np.zeros((K, T, 2))
    d = rng.normal(size=(K, T, 1))
    for k in range(K):
        y[k, 0, 0] = 294.0
        for t in range(T):
            qn = rng.uniform(-2, 3)
            u[k, t] = [max(qn, 0), max(-qn, 0)]
            y[k, t + 1, 0] = 0.9 * y[k, t, 0] + 0.5 * qn + 0.2 * d[k, t, 0] + 0.1 * 294.0
    ds = SimpleNamespace(y=y, u=u, d=d, split=("train",) * K, output_names=OUTS, input_names=POWER_INPUTS,
                         disturbance_names=("TDryBul",))
    m = fit_power_arx(ds, OUTS, ("TDryBul",), lags=(1, 1, 1), ridge=0.0)
    assert m.A[0, 0, 0] == pytest.approx(0.9, abs=1e-8)
    assert m.B[0, 0].tolist() == pytest.approx([0.5, -0.5], abs=1e-8)
    assert m.B[0, 3, 0] == pytest.approx(1000 / 0.9) and m.B[0, 1, 1] == pytest.approx(1000 / 3.0)


def test_formulation_maps_powers_to_boptest_signals():
    f = formulate("bestest_air", OUTS, None, ("TDryBul",), fan_coil=FanCoil())
    assert f.inputs == POWER_INPUTS and f.case_inputs == ("fcu_oveTSup_u", "fcu_oveFan_u")
    y = np.array([294.15, 0.0, 0.0, 0.0])
    pay = f.advance_payload([1.0, 0.0], y)
    assert pay["fcu_oveTSup_u"] == pytest.approx(313.15) and pay["fcu_oveFan_activate"] == 1.0
    back = f.inputs_from_signals([pay["fcu_oveTSup_u"], pay["fcu_oveFan_u"]], y)
    assert back.tolist() == pytest.approx([1.0, 0.0])
    with pytest.raises(ProblemError, match="y_now"):
        f.advance_payload([1.0, 0.0])
    with pytest.raises(ProblemError, match="inputs"):
        formulate("bestest_air", OUTS, ("fcu_oveTSup_u", "fcu_oveFan_u"), ("TDryBul",), fan_coil=FanCoil())


def test_negative_prices_are_floored_with_a_fan_coil():
    f = formulate("bestest_air", OUTS, None, ("TDryBul",), fan_coil=FanCoil(), electricity_price="highly_dynamic")
    N = f.horizon
    fc = {n: np.full(N + 1, 290.0) for n in f.forecast_points}
    fc.update({"LowerSetp[1]": np.full(N + 1, 294.15), "UpperSetp[1]": np.full(N + 1, 297.15),
               "PriceElectricPowerHighlyDynamic": np.full(N + 1, -0.02), "PriceGasPower": np.full(N + 1, 0.003)})
    data = f.step_data(np.full((1, 4), 295.0), np.zeros((1, 2)), np.zeros((0, 1)), fc)
    c = np.asarray(data.c_y)
    assert (c >= 0).all() and c[:, 3].min() > 0  # gas still priced, the negative electricity price floored
    plain = formulate(
        "bestest_air", OUTS, ("fcu_oveTSup_u", "fcu_oveFan_u"), ("TDryBul",), electricity_price="highly_dynamic"
    )
    assert (np.asarray(plain.step_data(np.full((1, 4), 295.0), np.zeros((1, 2)), np.zeros((0, 1)), fc).c_y) < 0).any()
