"""Tests of the reduced-order ``bestest_air`` physics (cases/emulators/bestest_air.py)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from cases.boundary import BoundaryData
from cases.emulators.bestest_air import (
    INPUTS,
    MEASUREMENTS,
    PARAMS_PATH,
    PRIOR_PARAMS,
    BestestAirModel,
    BestestAirParams,
    BestestAirPhysics,
    fan_power_w,
    load_calibrated_params,
)
from cases.specs import DATA_DIR

REF = DATA_DIR / "bestest_air" / "reference"
CP_AIR = 1006.0
#: Zone-temperature RMSE bound on the vendored reference series (target 0.5 K; the calibration
#: report docs/calibration/bestest_air.md gives 0.21 K on both series).
RMSE_BOUND_K = 0.3


@pytest.fixture(scope="module")
def bd() -> BoundaryData:
    return BoundaryData.for_case("bestest_air")


def _read_series(name: str) -> dict[str, np.ndarray]:
    with (REF / f"{name}.csv").open() as fh:
        rows = list(csv.reader(fh))
    data = np.array([[float(v) for v in r] for r in rows[1:]])
    return {h: data[:, i] for i, h in enumerate(rows[0])}


def _run(ph: BestestAirPhysics, bd: BoundaryData, t0: float, t1: float, step: float,
         overrides: dict[str, float] | None = None) -> dict[str, np.ndarray]:
    first = ph.reset(t0, bd)
    parts = []
    t = t0
    while t < t1 - 1e-6:
        parts.append(ph.simulate(t, min(t + step, t1), overrides or {}, bd))
        t = min(t + step, t1)
    return {k: np.concatenate([[first[k]]] + [p[k] for p in parts]) for k in parts[0]}


def test_measurement_points_match_boptest(bd: BoundaryData) -> None:
    payload = json.loads((DATA_DIR / "bestest_air" / "get_measurements.json").read_text())
    assert tuple(payload) == MEASUREMENTS
    assert len(MEASUREMENTS) == 31
    ph = BestestAirPhysics()
    first = ph.reset(0.0, bd)
    assert set(first) == {"time", *MEASUREMENTS, *INPUTS}
    out = ph.simulate(0.0, 900.0, {}, bd)
    assert set(out) == {"time", *MEASUREMENTS, *INPUTS}
    np.testing.assert_allclose(out["time"], 30.0 * np.arange(1, 31))
    for name in MEASUREMENTS:
        assert out[name].shape == (30,)
        assert np.all(np.isfinite(out[name]))
    np.testing.assert_allclose(out["zon_weaSta_reaWeaTDryBul_y"],
                               bd.weather_measured("TDryBul", out["time"]))
    # BOPTEST's state at t = 0 (results_initialize_initial): no demand -> supply 294.15 K, fan 0
    assert first["fcu_oveTSup_u"] == pytest.approx(294.15)
    assert first["fcu_oveFan_u"] == 0.0
    assert first["zon_reaCO2RooAir_y"] == 0.0
    assert first["zon_reaTRooAir_y"] == pytest.approx(293.15)


def test_fan_power_law() -> None:
    assert float(fan_power_w(1.0)) == pytest.approx(173.0, abs=0.5)
    assert float(fan_power_w(0.5)) == pytest.approx(21.6, abs=0.1)
    assert float(fan_power_w(0.0)) == 0.0


def test_heating_gas_and_cooling_electric(bd: BoundaryData) -> None:
    ph = BestestAirPhysics()
    ph.reset(28857600.0, bd)
    hot = ph.simulate(28857600.0, 28858500.0, {"fcu_oveFan_u": 1.0, "fcu_oveTSup_u": 313.15}, bd)
    q = 0.55 * CP_AIR * (313.15 - hot["zon_reaTRooAir_y"])
    np.testing.assert_allclose(hot["fcu_reaPHea_y"], q / 0.9, rtol=1e-12)
    np.testing.assert_allclose(hot["fcu_reaPCoo_y"], 0.0)
    np.testing.assert_allclose(hot["fcu_reaPFan_y"], fan_power_w(1.0))
    np.testing.assert_allclose(hot["fcu_reaFloSup_y"], 0.55)
    assert np.all(np.diff(hot["zon_reaTRooAir_y"]) > 0)
    cold = ph.simulate(28858500.0, 28859400.0, {"fcu_oveFan_u": 0.5, "fcu_oveTSup_u": 285.15}, bd)
    q = 0.275 * CP_AIR * (285.15 - cold["zon_reaTRooAir_y"])
    np.testing.assert_allclose(cold["fcu_reaPCoo_y"], -q / 3.0, rtol=1e-12)
    np.testing.assert_allclose(cold["fcu_reaPHea_y"], 0.0)
    np.testing.assert_allclose(cold["fcu_oveFan_u"], 0.5)
    np.testing.assert_allclose(cold["fcu_oveTSup_u"], 285.15)
    assert np.all(np.diff(cold["zon_reaTRooAir_y"]) < 0)


def test_set_point_override_is_followed(bd: BoundaryData) -> None:
    ph = BestestAirPhysics()
    t0 = 28857600.0  # day 334, 00:00
    ph.reset(t0, bd)
    out = ph.simulate(t0, t0 + 6 * 3600.0, {"con_oveTSetHea_u": 296.15}, bd)
    np.testing.assert_allclose(out["con_oveTSetHea_u"], 296.15)
    assert out["zon_reaTRooAir_y"][-1] == pytest.approx(296.15, abs=0.15)
    assert np.all(out["fcu_oveFan_u"] >= 0) and np.all(out["fcu_oveFan_u"] <= 1)


def test_baseline_thermostat_reaches_set_point(bd: BoundaryData) -> None:
    ph = BestestAirPhysics()
    t0 = 28857600.0 - 86400.0
    res = _run(ph, bd, t0, t0 + 86400.0 + 12 * 3600.0, 900.0)
    t_day = np.mod(res["time"], 86400.0)
    night = (t_day > 2 * 3600) & (t_day < 7 * 3600) & (res["time"] > t0 + 86400)
    work = (t_day > 10 * 3600) & (t_day <= 12 * 3600) & (res["time"] > t0 + 86400)
    # unoccupied heating set point 15 degC holds the zone above ~14.8 degC; occupied within 21..24
    assert np.min(res["zon_reaTRooAir_y"][night]) > 288.15 - 0.3
    assert np.all(res["zon_reaTRooAir_y"][work] > 294.15 - 0.3)
    assert np.all(res["zon_reaTRooAir_y"][work] < 297.15 + 0.3)
    np.testing.assert_allclose(res["con_oveTSetHea_u"][work], 294.15)
    np.testing.assert_allclose(res["con_oveTSetCoo_u"][work], 297.15)
    np.testing.assert_allclose(res["zon_reaPLig_y"][work], 566.4)


def test_chunking_does_not_change_results(bd: BoundaryData) -> None:
    a = _run(BestestAirPhysics(), bd, 12614400.0, 12614400.0 + 86400.0, 900.0)
    b = _run(BestestAirPhysics(), bd, 12614400.0, 12614400.0 + 86400.0, 3600.0 * 5)
    for k in ("zon_reaTRooAir_y", "fcu_reaPCoo_y", "fcu_reaPHea_y", "zon_reaCO2RooAir_y"):
        np.testing.assert_allclose(a[k], b[k], rtol=1e-9, atol=1e-7)


class _NoGains(BestestAirModel):
    def disturbances(self, time_s: np.ndarray, weather: dict[str, np.ndarray]) -> np.ndarray:  # type: ignore[override]
        d = super().disturbances(time_s, weather)
        d[:, 3:7] = 0.0  # convective, radiant, solar gains and occupants
        return d


def test_free_floating_zone_follows_envelope() -> None:
    """Fan off, no gains, constant weather: every temperature relaxes to the envelope's steady state."""
    model = _NoGains(BestestAirParams())
    st = model.initial_state(0.0)
    times = np.arange(1, 24 * 300 + 1) * 3600.0
    t_out = 268.15
    n = times.size + 1
    weather = {"TDryBul": np.full(n, t_out), "TBlaSky": np.full(n, t_out),
               "HDirNor": np.zeros(n), "HDifHor": np.zeros(n), "HGloHor": np.zeros(n),
               "solDec": np.zeros(n), "solHouAng": np.zeros(n)}
    out = model.run(st, times, weather, {"fcu_oveFan_u": 0.0})
    t_zone = out["zon_reaTRooAir_y"]
    # steady state of the linear network: T_out and the 10 degC ground, weighted by conductance
    u = np.array([t_out, t_out, t_out, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    x_ss = -np.linalg.solve(model._a[:5, :5], model._b[:5] @ u)  # noqa: SLF001 - checks the private network
    assert t_zone[-1] == pytest.approx(x_ss[0], abs=1e-3)
    assert t_out < x_ss[0] < 283.15
    assert np.all(np.diff(t_zone[24:]) < 1e-9)  # monotone cooling towards it
    np.testing.assert_allclose(out["fcu_reaPHea_y"], 0.0)
    np.testing.assert_allclose(out["fcu_reaPFan_y"], 0.0)
    # CO2 without occupants relaxes to the outdoor 400 ppm
    assert out["zon_reaCO2RooAir_y"][-1] == pytest.approx(400.0, abs=1e-6)


@pytest.mark.parametrize("name", ["results_peak_heat_day", "results_typical_cool_day"])
def test_baseline_matches_boptest_reference(bd: BoundaryData, name: str) -> None:
    ref = _read_series(name)
    res = _run(BestestAirPhysics(), bd, float(ref["time"][0]), float(ref["time"][-1]), 86400.0)
    t_ours = np.interp(ref["time"], res["time"], res["zon_reaTRooAir_y"])
    rmse = float(np.sqrt(np.mean((t_ours - ref["zon_reaTRooAir_y"]) ** 2)))
    assert rmse <= RMSE_BOUND_K
    co2 = np.interp(ref["time"], res["time"], res["zon_reaCO2RooAir_y"])
    assert float(np.sqrt(np.mean((co2 - ref["zon_reaCO2RooAir_y"]) ** 2))) < 15.0


def test_calibrated_params_are_the_default() -> None:
    assert Path(PARAMS_PATH).exists()
    p = load_calibrated_params()
    assert BestestAirParams() == p
    assert BestestAirPhysics().model.params == p
    assert BestestAirParams.from_dict(PRIOR_PARAMS) != p
    with pytest.raises(ValueError, match="unknown"):
        BestestAirParams.from_dict({"nope": 1.0})


def test_emulator_initial_state_matches_boptest() -> None:
    """``initialize(43200, 43200)`` through the emulator API against BOPTEST's initial_values.csv."""
    from cases.emulators import make_emulator

    with (REF / "initial_values.csv").open() as fh:
        ref = {r[0]: float(r[1]) for r in list(csv.reader(fh))[1:]}
    emu = make_emulator("bestest_air")
    got = emu.initialize(43200.0, 43200.0)
    assert got["zon_reaTRooAir_y"] == pytest.approx(ref["zon_reaTRooAir_y"], abs=0.2)
    assert got["zon_reaCO2RooAir_y"] == pytest.approx(ref["zon_reaCO2RooAir_y"], abs=5.0)
    for k in ("fcu_oveTSup_u", "fcu_oveFan_u", "con_oveTSetHea_u", "con_oveTSetCoo_u",
              "zon_reaPLig_y", "zon_reaPPlu_y", "zon_weaSta_reaWeaTDryBul_y",
              "zon_weaSta_reaWeaSolHouAng_y"):
        assert got[k] == pytest.approx(ref[k], rel=1e-4, abs=1e-6), k
