"""The fan-coil's map at full flow where electricity is paid for (FanCoil.full_flow_at_negative_price)."""

from __future__ import annotations

import numpy as np
import pytest

from qpmpc.errors import ProblemError
from qpmpc.fancoil import FanCoil
from qpmpc.loop import formulate

OUTS = ("zon_reaTRooAir_y", "fcu_reaPCoo_y", "fcu_reaPFan_y", "fcu_reaPHea_y")


@pytest.mark.parametrize("q", [[1.5, 0.0], [0.0, 2.0], [0.0, 0.0]])
def test_a_given_flow_delivers_the_same_power(q: list[float]) -> None:
    fc = FanCoil()
    least = fc.signals(q, 294.15, 294.35)
    t_sup, fan = fc.signals(q, 294.15, 294.35, fan=1.0)
    assert fan == 1.0 and fc.t_sup_min <= t_sup <= fc.t_sup_max
    net = q[0] - q[1]
    # the same net power over the step
    assert float(fc.step_energy_kw(t_sup, fan, 294.15, 294.35)) == pytest.approx(net, abs=1e-9)
    assert float(fc.step_energy_kw(*least, 294.15, 294.35)) == pytest.approx(net, rel=1e-6, abs=1e-9)
    assert fan >= least[1]


def test_beyond_the_supply_bounds_the_least_flow_map_is_kept() -> None:
    fc = FanCoil()
    cap = float(fc.capacity_kw(294.15)[0])
    assert fc.signals([0.9 * cap, 0.0], 294.15, fan=0.5) == fc.signals([0.9 * cap, 0.0], 294.15)
    with pytest.raises(ProblemError, match=r"fan: expected a flow in \(0, 1\]"):
        fc.signals([1.0, 0.0], 294.15, fan=0.0)
    with pytest.raises(ProblemError, match="full_flow_at_negative_price: expected a bool"):
        FanCoil(full_flow_at_negative_price=1)  # type: ignore[arg-type]


@pytest.mark.parametrize("price, full", [(-0.01, True), (0.0, False), (0.05, False)])
def test_formulation_runs_the_fan_at_full_flow_only_at_a_negative_price(price: float, full: bool) -> None:
    f = formulate("bestest_air", OUTS, None, ("TDryBul",), fan_coil=FanCoil(full_flow_at_negative_price=True),
                  electricity_price="highly_dynamic")
    y = np.array([294.15, 0.0, 0.0, 0.0])
    fc = {p: np.full(f.horizon + 1, price) for p in f.price_points}
    pay = f.advance_payload([1.0, 0.0], y, forecast=fc)
    assert (pay["fcu_oveFan_u"] == 1.0) is full
    assert f.inputs_from_signals([pay["fcu_oveTSup_u"], pay["fcu_oveFan_u"]], y).tolist() == pytest.approx([1.0, 0.0])
    # without the option (the default) the price changes nothing
    plain = formulate("bestest_air", OUTS, None, ("TDryBul",), fan_coil=FanCoil(), electricity_price="highly_dynamic")
    assert plain.advance_payload([1.0, 0.0], y, forecast=fc) == plain.advance_payload([1.0, 0.0], y)
