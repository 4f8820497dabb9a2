"""Tests of the reduced-order ``multizone_office_simple_air`` physics and its embedded emulator.

Contracts are checked against BOPTEST's vendored references (``cases/data/<case>/reference``),
never against snapshots of our own output. The accuracy bounds are the calibrated ones of
``docs/calibration/multizone_office_simple_air.md`` with a small margin.
"""

from __future__ import annotations

import csv
import json
import warnings

import numpy as np
import pytest

from cases.boundary import BoundaryData
from cases.emulators import make_emulator
from cases.emulators.base import EmbeddedEmulator
from cases.emulators.multizone_office_simple_air import (
    CHILLER_TABLE_PATH,
    INPUTS,
    MEASUREMENTS,
    PARAMS_PATH,
    PRIOR_PARAMS,
    ROW,
    ZONES,
    MultizoneBatch,
    MultizoneModel,
    MultizoneParams,
    MultizonePhysics,
    chiller_cop,
    load_calibrated_params,
)
from cases.interface import BoptestWarning
from cases.specs import DATA_DIR, get_spec

CASE = "multizone_office_simple_air"
REF = DATA_DIR / CASE / "reference"
CAP = {"cor": "Cor", "eas": "Eas", "nor": "Nor", "sou": "Sou", "wes": "Wes"}
#: Per-zone temperature RMSE bound (K) on the vendored reference series (issue target 0.8 K).
RMSE_BOUND_K = 0.8
#: Bound on the heat-pump energy error over the 9-day peak-heat reference series.
HEAT_ENERGY_REL = 0.25


@pytest.fixture(scope="module")
def bd() -> BoundaryData:
    return BoundaryData.for_case(CASE)


_SIMS: dict[str, tuple[dict[str, np.ndarray], dict[str, np.ndarray]]] = {}


def _reference_run(bd: BoundaryData, name: str
                   ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(reference series, baseline simulation over its span), cached per module run."""
    if name not in _SIMS:
        ref = _read_series(name)
        _SIMS[name] = (ref, _run(bd, float(ref["time"][0]), float(ref["time"][-1])))
    return _SIMS[name]


def _read_series(name: str) -> dict[str, np.ndarray]:
    with (REF / f"{name}.csv").open() as fh:
        rows = list(csv.reader(fh))
    data = np.array([[float(v) for v in r] for r in rows[1:]])
    return {h: data[:, i] for i, h in enumerate(rows[0])}


def _read_keys(name: str) -> dict[str, float]:
    with (REF / name).open() as fh:
        rows = list(csv.reader(fh))[1:]
    return {k: (float(v) if v != "" else float("nan")) for k, v in rows}


def _run(bd: BoundaryData, t0: float, t1: float, step: float = 86400.0,
         overrides: dict[str, float] | None = None) -> dict[str, np.ndarray]:
    ph = MultizonePhysics()
    first = ph.reset(t0, bd)
    parts = []
    t = t0
    while t < t1 - 1e-6:
        parts.append(ph.simulate(t, min(t + step, t1), overrides or {}, bd))
        t = min(t + step, t1)
    return {k: np.concatenate([[first[k]]] + [p[k] for p in parts]) for k in parts[0]}


# ------------------------------------------------------------------------------ points
def test_points_match_boptest_payloads() -> None:
    meas = json.loads((DATA_DIR / CASE / "get_measurements.json").read_text())
    inputs = json.loads((DATA_DIR / CASE / "get_inputs.json").read_text())
    assert tuple(meas) == MEASUREMENTS and len(MEASUREMENTS) == 66
    assert set(INPUTS) == {k for k in inputs if k.endswith("_u")} and len(INPUTS) == 29
    emu = make_emulator(CASE)
    assert emu.get_measurements() == meas
    assert emu.get_inputs() == inputs
    fc = json.loads((DATA_DIR / CASE / "get_forecast_points.json").read_text())
    assert emu.get_forecast_points() == fc and len(fc) == 62
    kpis = json.loads((DATA_DIR / CASE / "kpis.json").read_text())
    assert {k: tuple(v) for k, v in kpis.items()} == dict(get_spec(CASE).kpi_signals)
    assert all(s in MEASUREMENTS for v in kpis.values() for s in v)


def test_reset_and_simulate_return_every_point(bd: BoundaryData) -> None:
    ph = MultizonePhysics()
    first = ph.reset(3600.0, bd)
    assert set(first) == {"time", *MEASUREMENTS, *INPUTS}
    out = ph.simulate(3600.0, 3600.0 + 95.0, {}, bd)
    assert out["time"].tolist() == [3600.0 + 95.0 / 3, 3600.0 + 2 * 95.0 / 3, 3695.0]
    for k in (*MEASUREMENTS, *INPUTS):
        assert out[k].shape == (3,) and np.all(np.isfinite(out[k])), k
    with pytest.raises(ValueError, match="t0_s"):
        ph.simulate(0.0, 100.0, {}, bd)
    with pytest.raises(RuntimeError, match="reset"):
        MultizonePhysics().simulate(0.0, 30.0, {}, bd)


def test_params_defaults_are_the_calibrated_file() -> None:
    stored = json.loads(PARAMS_PATH.read_text())["params"]
    defaults = MultizoneParams().to_dict()
    assert {k: defaults[k] for k in stored} == pytest.approx(stored)
    # fields the file does not hold yet take their priors
    assert {k: v for k, v in defaults.items() if k not in stored} == pytest.approx(
        {k: PRIOR_PARAMS[k] for k in defaults if k not in stored})
    assert load_calibrated_params() == MultizoneParams()
    with pytest.raises(ValueError, match="unknown"):
        MultizoneParams.from_dict({"no_such_parameter": 1.0})


# ------------------------------------------------------------------------------ baseline vs BOPTEST
def test_initial_values_match_reference() -> None:
    """``initialize(43200, 43200)`` (12-h cold start) vs BOPTEST's ``initial_values.csv``."""
    ref = _read_keys("initial_values.csv")
    emu = make_emulator(CASE)
    got = emu.initialize(43200, 43200)
    assert set(got) == set(ref)
    for z in ZONES:
        c = CAP[z]
        assert got[f"hvac_reaZon{c}_TZon_y"] == pytest.approx(ref[f"hvac_reaZon{c}_TZon_y"],
                                                              abs=1.0)
        for sp in ("TZonCooSet", "TZonHeaSet"):
            key = f"hvac_oveZonSup{c}_{sp}_u"
            assert got[key] == ref[key]
        assert got[f"hvac_reaZon{c}_CO2Zon_y"] == pytest.approx(
            ref[f"hvac_reaZon{c}_CO2Zon_y"], rel=0.15)
    for key, tol in (("hvac_oveAhu_yFan_u", 0.03), ("hvac_oveAhu_yOA_u", 0.01),
                     ("hvac_oveAhu_yRet_u", 0.01), ("hvac_reaAhu_dp_sup_y", 1.0),
                     ("hvac_oveAhu_TSupSet_u", 0.0), ("hvac_oveAhu_yPumHea_u", 0.0),
                     ("hvac_reaAhu_TSup_y", 0.5), ("hvac_reaAhu_TMix_y", 0.5),
                     ("heaPum_reaTSup_y", 0.0)):
        assert got[key] == pytest.approx(ref[key], abs=tol), key
    assert got["hvac_reaAhu_PFanSup_y"] == pytest.approx(ref["hvac_reaAhu_PFanSup_y"], rel=0.15)
    assert got["hvac_reaAhu_V_flow_sup_y"] == pytest.approx(ref["hvac_reaAhu_V_flow_sup_y"],
                                                           rel=0.1)
    # all measurements, also the weather station, are finite
    assert all(np.isfinite(v) for v in got.values())


@pytest.mark.parametrize("name", ["results_initialize_advance", "results_peak_heat_day",
                                  "results_typical_cool_day"])
def test_baseline_zone_temperatures_follow_reference(bd: BoundaryData, name: str) -> None:
    """Per-zone RMSE on BOPTEST's baseline reference series (500-point resamples)."""
    ref, sim = _reference_run(bd, name)
    t = ref["time"]
    zones = [z for z in ZONES if f"hvac_reaZon{CAP[z]}_TZon_y" in ref]
    assert len(zones) >= 3
    for z in zones:
        key = f"hvac_reaZon{CAP[z]}_TZon_y"
        rmse = float(np.sqrt(np.mean((np.interp(t, sim["time"], sim[key]) - ref[key]) ** 2)))
        assert rmse <= RMSE_BOUND_K, (z, rmse)
    # weather station: the smooth reader curve at the same times
    for key in ("weaSta_reaWeaTDryBul_y", "weaSta_reaWeaHGloHor_y"):
        tol = 0.1 if "TDry" in key else 1.0
        assert np.max(np.abs(np.interp(t, sim["time"], sim[key]) - ref[key])) < tol


def test_baseline_heat_pump_energy_on_peak_heat_reference(bd: BoundaryData) -> None:
    ref, sim = _reference_run(bd, "results_peak_heat_day")
    t = ref["time"]
    key = "heaPum_reaPHeaPum_y"
    e_sim = np.trapezoid(np.interp(t, sim["time"], sim[key]), t)
    e_ref = np.trapezoid(ref[key], t)
    assert abs(e_sim / e_ref - 1.0) <= HEAT_ENERGY_REL
    # the chiller is idle in the heating reference and dominant in the cooling one
    assert np.max(sim["chi_reaPChi_y"]) < 2000.0
    cool, sim_c = _reference_run(bd, "results_typical_cool_day")
    tc = cool["time"]
    e_ref_c = np.trapezoid(cool["chi_reaPChi_y"], tc)
    e_sim_c = np.trapezoid(np.interp(tc, sim_c["time"], sim_c["chi_reaPChi_y"]), tc)
    assert 0.5 < e_sim_c / e_ref_c < 1.5


def test_short_window_kpis_match_reference() -> None:
    """KPIs after ``initialize(43200, 43200)`` + one 24-h advance vs ``kpis_initialize_advance``."""
    ref = _read_keys("kpis_initialize_advance.csv")
    emu = make_emulator(CASE)
    emu.initialize(43200, 43200)
    emu.set_step(86400)
    emu.advance({})
    k = emu.get_kpis()
    assert k["idis_tot"] == ref["idis_tot"] == 0.0
    assert k["pgas_tot"] is None and k["pdih_tot"] is None
    assert k["ener_tot"] == pytest.approx(ref["ener_tot"], rel=0.3)
    assert k["tdis_tot"] == pytest.approx(ref["tdis_tot"], abs=0.6)


# ------------------------------------------------------------------------------ API semantics
def test_forecasts_are_what_is_then_simulated() -> None:
    """Gains, comfort bounds and weather in the forecast are those the emulator then uses."""
    emu = make_emulator(CASE)
    emu.initialize(20 * 86400.0, 86400.0)
    emu.set_step(1800)
    names = ["TDryBul", "LowerSetp[nor]", "UpperSetp[nor]", "LowerSetp[cor]",
             "InternalGainsLat[cor]", "Occupancy[sou]"]
    fc = emu.get_forecast(names, 86400.0, 1800.0)
    for _ in range(48):
        emu.advance({})
    t = np.asarray(fc["time"], dtype=float)
    res = emu.get_results(["weaSta_reaWeaTDryBul_y", "hvac_oveZonSupNor_TZonHeaSet_u",
                           "hvac_oveZonSupNor_TZonCooSet_u", "hvac_oveZonSupCor_TZonHeaSet_u"],
                          t[0], t[-1])
    rt = np.asarray(res["time"])
    idx = np.searchsorted(rt, t)
    assert np.all(rt[idx] == t)
    # measured weather = forecast weather at multiples of 1800 s
    assert np.allclose(np.asarray(res["weaSta_reaWeaTDryBul_y"])[idx], fc["TDryBul"], atol=1e-6)
    # baseline zone set points = comfort bounds outside the 30-min warm-up window
    tod = np.mod(t, 86400.0)
    normal = (tod < 19800.0) | (tod >= 21600.0)
    for key, point in (("hvac_oveZonSupNor_TZonHeaSet_u", "LowerSetp[nor]"),
                       ("hvac_oveZonSupNor_TZonCooSet_u", "UpperSetp[nor]"),
                       ("hvac_oveZonSupCor_TZonHeaSet_u", "LowerSetp[cor]")):
        assert np.array_equal(np.asarray(res[key])[idx][normal], np.asarray(fc[point])[normal])
    # occupancy is the integer part of the gain schedule times 0.05 person/m2
    occ = np.asarray(fc["Occupancy[sou]"])
    assert np.all(occ == np.floor(occ)) and occ.max() == 10.0


def test_overrides_drive_the_hvac() -> None:
    emu = make_emulator(CASE)
    emu.initialize(10 * 86400.0 + 36000.0, 86400.0)  # 10:00, heating season
    emu.set_step(900)
    base = emu.advance({})
    assert base["hvac_reaAhu_V_flow_sup_y"] > 1.0 and base["heaPum_reaPHeaPum_y"] > 0.0
    # closing one damper stops its flow; the others keep theirs
    s = emu.advance({"hvac_oveZonActNor_yDam_u": 0.0, "hvac_oveZonActNor_yDam_activate": 1})
    assert s["hvac_reaZonNor_V_flow_y"] == 0.0 and s["hvac_oveZonActNor_yDam_u"] == 0.0
    assert s["hvac_reaZonSou_V_flow_y"] > 0.0
    # full reheat in the south zone heats its discharge air above the AHU supply
    s = emu.advance({"hvac_oveZonActSou_yReaHea_u": 1.0, "hvac_oveZonActSou_yReaHea_activate": 1})
    assert s["hvac_reaZonSou_TSup_y"] > s["hvac_reaAhu_TSup_y"] + 5.0
    # fan off: no flow, no fan power (the sticky damper override stays)
    s = emu.advance({"hvac_oveAhu_yFan_u": 0.0, "hvac_oveAhu_yFan_activate": 1})
    assert s["hvac_reaAhu_V_flow_sup_y"] == 0.0 and s["hvac_reaAhu_PFanSup_y"] == 0.0
    # more fan speed (with all dampers commanded open) -> more pressure, flow and power
    opened = {f"hvac_oveZonAct{c}_yDam_{k}": v for c in CAP.values()
              for k, v in (("u", 1.0), ("activate", 1))}
    lo = emu.advance({**opened, "hvac_oveAhu_yFan_u": 0.5})
    hi = emu.advance({**opened, "hvac_oveAhu_yFan_u": 1.0})
    for key in ("hvac_reaAhu_dp_sup_y", "hvac_reaAhu_V_flow_sup_y", "hvac_reaAhu_PFanSup_y"):
        assert hi[key] > lo[key] > 0.0
    # clipping to the BOPTEST bounds with a warning
    with pytest.warns(BoptestWarning, match="above maximum"):
        s = emu.advance({"hvac_oveAhu_TSupSet_u": 400.0, "hvac_oveAhu_TSupSet_activate": 1})
    assert s["hvac_oveAhu_TSupSet_u"] == 313.15
    # deactivated: the baseline is back in charge
    off = {k.replace("_u", "_activate"): 0 for k in INPUTS}
    s = emu.advance(off)
    assert s["hvac_oveAhu_TSupSet_u"] == 285.15 and s["hvac_reaZonNor_V_flow_y"] > 0.0


def test_cooling_coil_and_economiser_in_summer() -> None:
    emu = make_emulator(CASE)
    emu.initialize(199 * 86400.0 + 54000.0, 2 * 86400.0)  # peak cool day, 15:00
    s = emu.advance({})
    assert s["chi_reaPChi_y"] > 1000.0 and s["hvac_oveAhu_yCoo_u"] > 0.0
    assert s["hvac_reaAhu_TSup_y"] < s["hvac_reaAhu_TMix_y"]
    s = emu.advance({"hvac_oveAhu_yCoo_u": 0.0, "hvac_oveAhu_yCoo_activate": 1})
    assert s["chi_reaPChi_y"] == 0.0
    # the coil section lags (coil_time_constant_s): the supply air rises towards the mixed air
    gap = s["hvac_reaAhu_TMix_y"] - s["hvac_reaAhu_TSup_y"]
    assert gap > 0.0
    for _ in range(3):
        s = emu.advance({"hvac_oveAhu_yCoo_u": 0.0, "hvac_oveAhu_yCoo_activate": 1})
    assert 0.0 <= s["hvac_reaAhu_TMix_y"] - s["hvac_reaAhu_TSup_y"] < 0.2 * gap


def test_static_coil_without_lag() -> None:
    params = MultizoneParams.from_dict({"coil_time_constant_s": 0.0})
    emu = EmbeddedEmulator(MultizonePhysics(params))
    emu.initialize(199 * 86400.0 + 54000.0, 2 * 86400.0)  # peak cool day, 15:00
    s = emu.advance({"hvac_oveAhu_yCoo_u": 0.0, "hvac_oveAhu_yCoo_activate": 1})
    assert s["chi_reaPChi_y"] == 0.0
    assert s["hvac_reaAhu_TSup_y"] == pytest.approx(s["hvac_reaAhu_TMix_y"])


def test_results_do_not_depend_on_the_control_step(bd: BoundaryData) -> None:
    t0 = 30 * 86400.0 + 5 * 3600.0
    a = _run(bd, t0, t0 + 4 * 3600.0, step=900.0)
    b = _run(bd, t0, t0 + 4 * 3600.0, step=3600.0)
    for k in a:
        np.testing.assert_allclose(a[k], b[k], rtol=1e-9, atol=1e-9, err_msg=k)


def test_embedded_scenario_runs_through_the_emulator() -> None:
    emu = make_emulator(CASE)
    assert isinstance(emu, EmbeddedEmulator)
    emu.set_step(86400)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        emu.set_scenario({"time_period": "typical_cool_day", "electricity_price": "dynamic"})
    assert emu.time == 137 * 86400.0 and emu.end_time == 151 * 86400.0
    emu.advance({})
    k = emu.get_kpis()
    assert k["ener_tot"] > 0.0 and k["cost_tot"] > 0.0 and k["pele_tot"] > 0.0


@pytest.mark.parametrize("variant", [
    {"heating_flow_hysteresis_k": 0.0},
    {"heating_flow_hysteresis_k": 0.5},
    {"duct_pressure_reset_gain_pa_s": 0.0, "box_control_dp_pa": 0.0},
    {"reheat_valve_quick_fraction": 0.104, "heating_flow_hysteresis_k": 0.5},
    {"co2_infiltration_factor": 0.3, "co2_interzone_factor": 2.0},
], ids=["default", "hysteresis", "static-c2-sqrt-boxes", "quick-valve-hysteresis", "co2-exchange"])
def test_batch_buildings_equal_single_buildings(bd: BoundaryData, variant: dict) -> None:
    """Each building of a lockstep batch gives exactly (bit for bit) the values of one
    MultizonePhysics driven through the same calls: winter night (warm-up, setback), summer
    afternoon (cooling coil, economiser), a spring morning; no override, then per-building
    overrides of a subset of the inputs including the fan speed, then other values (default
    C1, the heating-airflow hysteresis, the static C2 reset with pressure-dependent boxes)."""
    params = MultizoneParams.from_dict(variant)
    starts = np.array([10 * 86400.0 + 4 * 3600.0, 199 * 86400.0 + 13 * 3600.0, 100 * 86400.0 + 8 * 3600.0])
    rng = np.random.default_rng(11)
    spec = get_spec(CASE)
    keys = [k for k in INPUTS if rng.uniform() < 0.5] + ["hvac_oveAhu_yFan_u"]
    keys = sorted(set(keys))
    lo = np.array([spec.inputs[k].minimum for k in keys])
    hi = np.array([spec.inputs[k].maximum for k in keys])
    plan = [{}] * 3 + [dict(zip(keys, rng.uniform(lo, hi, size=(len(starts), len(keys))).T)) for _ in range(3)]
    batch = MultizoneBatch(bd, params)
    rows = [batch.reset(starts)[None]]
    rows.append(batch.simulate(starts + 2 * 3600.0, {})[1])
    t = starts + 2 * 3600.0
    for ov in plan:
        times, r = batch.simulate(t + 900.0, ov)
        np.testing.assert_array_equal(times[:, -1], t + 900.0)
        rows.append(r)
        t = times[:, -1]
    got = np.concatenate(rows)  # (samples, B, 72)
    assert got.shape == (1 + 240 + 6 * 30, 3, len(ROW))
    for b, s0 in enumerate(starts):
        ph = MultizonePhysics(params)
        init = ph.reset(s0, bd)
        want = [np.array([[init[n] for n in ROW]])]
        res = ph.simulate(s0, s0 + 2 * 3600.0, {}, bd)
        want.append(np.stack([res[n] for n in ROW], axis=1))
        t0 = s0 + 2 * 3600.0
        for ov in plan:
            res = ph.simulate(t0, t0 + 900.0, {k: float(v[b]) for k, v in ov.items()}, bd)
            want.append(np.stack([res[n] for n in ROW], axis=1))
            t0 += 900.0
        np.testing.assert_array_equal(got[:, b], np.concatenate(want), err_msg=f"building {b}")
    # the overrides reached the model, and the buildings differ from one another
    fan = got[-1, :, ROW.index("hvac_oveAhu_yFan_u")]
    np.testing.assert_array_equal(fan, plan[-1]["hvac_oveAhu_yFan_u"])
    assert np.ptp(got[-1, :, ROW.index("hvac_reaZonCor_TZon_y")]) > 1.0


def test_batch_rejects_bad_calls(bd: BoundaryData) -> None:
    batch = MultizoneBatch(bd)
    with pytest.raises(RuntimeError, match="reset"):
        batch.simulate(900.0, {})
    batch.reset(np.array([0.0, 900.0]))
    with pytest.raises(ValueError, match="different numbers of samples"):
        batch.simulate(np.array([900.0, 3600.0]), {})
    with pytest.raises(ValueError, match="after the current ones"):
        batch.simulate(np.array([900.0, 900.0]), {})
    with pytest.raises(ValueError, match=r"overrides\['hvac_oveAhu_yFan_u'\]: expected a float or shape \(2,\)"):
        batch.simulate(np.array([1800.0, 2700.0]), {"hvac_oveAhu_yFan_u": np.zeros(3)})
    with pytest.raises(ValueError, match="expected '_u' inputs"):
        batch.simulate(np.array([1800.0, 2700.0]), {"nope_u": 1.0})


@pytest.mark.parametrize(("u", "heating", "cooling", "economiser"), [
    (0.75, 0.5, 0.0, False),   # heating valve over [0.5, 1]
    (0.5, 0.0, 0.0, False),    # the fan-start reset point: the heating end of the dead band
    (0.25, 0.0, 0.0, False),   # dead band
    (-0.25, 0.0, 0.0, True),   # economiser over [-0.5, 0]
    (-0.75, 0.0, 0.5, True),   # cooling valve over [-1, -0.5], outdoor air fully open
])
def test_c3_signal_split_follows_boptest(u: float, heating: float, cooling: float, economiser: bool) -> None:
    """C3's PI output ``u`` (supply air at its set point, so ``u = k * I``) maps onto the AHU
    heating valve, dead band, economiser and cooling valve as BOPTEST's SupplyAirTemperature."""
    model = MultizoneModel(load_calibrated_params())
    weather = {"TDryBul": np.array([288.15]), "TDewPoi": np.array([280.15]), "winSpe": np.array([0.0])}
    gains = {f"InternalGains{q}[{z}]": np.zeros(1) for q in ("Con", "Rad", "Lat") for z in ZONES}

    def ahu(i_sup: float) -> dict[str, float]:
        st = model.initial_state(2 * 86400.0 + 10 * 3600.0)  # 2 January, 10:00, occupied
        st.mode = 0
        st.t_sup = 285.15  # at the 12 degC set point
        st.i_sup = i_sup
        return model.outputs_at_state(st, weather, gains, {})

    out = ahu(u / 0.01)
    assert out["hvac_oveAhu_TSupSet_u"] == pytest.approx(285.15)
    assert out["hvac_oveAhu_yHea_u"] == pytest.approx(heating)
    assert out["hvac_oveAhu_yCoo_u"] == pytest.approx(cooling)
    minimum = ahu(0.25 / 0.01)["hvac_oveAhu_yOA_u"]
    assert (out["hvac_oveAhu_yOA_u"] > minimum + 0.1) is economiser
    # a fresh state (the fan off before) starts the loop at the reset point
    assert model.initial_state(0.0).i_sup == pytest.approx(0.5 / 0.01)


def test_reheat_valve_start_delays_the_valve_not_the_airflow() -> None:
    """At the same state (north zone 3 K below its set point, heating loop output 0.7) a valve
    start ``s`` gives the valve ``(y_h - s) / (1 - s)`` and leaves the heating airflow."""
    weather = {k: np.array([v]) for k, v in (("TDryBul", 268.15), ("TDewPoi", 263.15),
                                               ("winSpe", 0.0))}
    gains = {g: np.zeros(1) for g in
             (f"InternalGains{q}[{z}]" for q in ("Con", "Rad", "Lat") for z in ZONES)}

    def north(valve_start: float) -> dict[str, float]:
        model = MultizoneModel(MultizoneParams.from_dict({"reheat_valve_start": valve_start}))
        st = model.initial_state(2 * 86400.0 + 10 * 3600.0)   # 2 January, 10:00, occupied
        st.mode = 0
        st.x[2] = 290.15
        st.i_hea[2] = 4.0
        return model.outputs_at_state(st, weather, gains, {})

    a, b = north(0.0), north(0.5)
    assert a["hvac_oveZonActNor_yReaHea_u"] == pytest.approx(0.7)
    assert b["hvac_oveZonActNor_yReaHea_u"] == pytest.approx((0.7 - 0.5) / 0.5)
    assert a["hvac_oveZonActNor_yDam_u"] == b["hvac_oveZonActNor_yDam_u"] == pytest.approx(0.3)


def test_chiller_capacity_limits_the_coil_load() -> None:
    ov = {"hvac_oveAhu_yCoo_u": 1.0, "hvac_oveAhu_yCoo_activate": 1,
          "hvac_oveAhu_yFan_u": 1.0, "hvac_oveAhu_yFan_activate": 1}

    def chiller_load_w(capacity_w: float) -> float:
        params = MultizoneParams.from_dict({"chiller_capacity_w": capacity_w})
        emu = EmbeddedEmulator(MultizonePhysics(params))
        emu.initialize(199 * 86400.0 + 54000.0, 86400.0)  # peak cool day, 15:00
        s = emu.advance(ov)
        return s["chi_reaFloSup_y"] * 995.0 * 4184.0 * 5.0   # V_chw rho_w c_w dT_chw

    assert chiller_load_w(0.0) > 101e3
    assert chiller_load_w(101e3) == pytest.approx(101e3, rel=1e-9)


def test_chiller_cop_follows_the_york_table() -> None:
    """The COP curve reproduces every cell of BOPTEST's chiller table (16 leaving-water x
    condenser-air temperatures) to the rounding of its powers, the emulator evaluates it at 6 degC
    leaving water, and its chiller power is the chiller load times ``1 / COP`` at the outdoor
    temperature of the sample."""
    tab = json.loads(CHILLER_TABLE_PATH.read_text())
    cop_tab = -np.asarray(tab["q_w"], float) / np.asarray(tab["p_w"], float)
    t_chw, t_con = np.meshgrid(tab["t_chw_leaving_k"], tab["t_condenser_entering_k"], indexing="ij")
    np.testing.assert_allclose(chiller_cop(t_con, t_chw), cop_tab, rtol=1e-4)
    assert chiller_cop(306.3) == chiller_cop(306.3, 279.15)   # the default: the 6 degC set point
    assert chiller_cop(306.3) < chiller_cop(297.04) < chiller_cop(288.15)   # falls with T_out
    ov = {"hvac_oveAhu_yCoo_u": 0.6, "hvac_oveAhu_yCoo_activate": 1,
          "hvac_oveAhu_yFan_u": 1.0, "hvac_oveAhu_yFan_activate": 1}
    emu = make_emulator(CASE)
    emu.initialize(199 * 86400.0 + 54000.0, 86400.0)  # peak cool day, 15:00
    s = emu.advance(ov)
    q_chi = s["chi_reaFloSup_y"] * 995.0 * 4184.0 * 5.0
    assert q_chi > 10e3
    assert s["chi_reaPChi_y"] == pytest.approx(q_chi / chiller_cop(s["weaSta_reaWeaTDryBul_y"]), rel=1e-9)


def test_heating_airflow_hysteresis_holds_the_box_until_half_a_kelvin_above_set_point(
        ) -> None:
    """C1 as Buildings ``RoomVAV``: the box goes to the heating airflow (0.3) below the heating
    set point and back to its minimum only 0.5 K above it (BOPTEST's south zone in
    ``results_set_scenario`` switches 0.30 -> 0.174 at 20.5 degC, 0.174 -> 0.30 at 20.0 degC)."""
    model = MultizoneModel(MultizoneParams.from_dict({"heating_flow_hysteresis_k": 0.5}))
    st = model.initial_state(2 * 86400.0 + 10 * 3600.0)   # 2 January, 10:00, occupied
    st.mode = 0
    weather = {k: np.array([v]) for k, v in (("TDryBul", 268.15), ("TDewPoi", 263.15),
                                               ("winSpe", 0.0))}
    gains = {g: np.zeros(1) for g in
             (f"InternalGains{q}[{z}]" for q in ("Con", "Rad", "Lat") for z in ZONES)}
    dam = "hvac_oveZonActSou_yDam_u"

    def damper(t_zone: float, on: float) -> float:
        s = st.copy()
        s.x[3] = t_zone
        s.hea_flow[3] = on
        return model.outputs_at_state(s, weather, gains, {})[dam]

    r_min = 1.5 * 0.11028 / 0.94795
    assert damper(292.9, 0.0) == pytest.approx(0.3)       # below 20 degC: heating airflow
    assert damper(293.5, 1.0) == pytest.approx(0.3)       # 20.35 degC, was heating: held
    assert damper(293.5, 0.0) == pytest.approx(r_min)     # 20.35 degC, was not: minimum
    assert damper(293.7, 1.0) == pytest.approx(r_min)     # 20.55 degC: released
    # default (0): the heating airflow follows the heating loop output, the flag is unused
    legacy = MultizoneModel(MultizoneParams.from_dict({"heating_flow_hysteresis_k": 0.0}))
    s = st.copy()
    s.x[3] = 293.5
    s.hea_flow[3] = 1.0
    assert legacy.outputs_at_state(s, weather, gains, {})[dam] == pytest.approx(r_min)
    s.x[3] = 292.9
    assert legacy.outputs_at_state(s, weather, gains, {})[dam] == pytest.approx(0.3)


@pytest.mark.parametrize("field, value, match", [
    ("coil_time_constant_s", -1.0, "coil_time_constant_s: expected a number >= 0"),
    ("reheat_time_constant_s", float("nan"), "reheat_time_constant_s: expected a number >= 0"),
    ("chiller_capacity_w", -5.0, "chiller_capacity_w: expected a number >= 0"),
    ("reheat_valve_start", 1.0, r"reheat_valve_start: expected a heating-loop output in \[0, 1\)"),
    ("heating_flow_hysteresis_k", -0.1, r"heating_flow_hysteresis_k: expected a temperature difference in \[0, 5\] K"),
    ("duct_pressure_reset_gain_pa_s", -0.5, r"duct_pressure_reset_gain_pa_s: expected a rate in \[0, 100\] Pa/s"),
    ("box_control_dp_pa", 500.0, r"box_control_dp_pa: expected a duct pressure in \[0, 410\] Pa"),
    ("box_overflow_per_pa", float("nan"), r"box_overflow_per_pa: expected a flow fraction per Pa"),
    ("reheat_valve_quick_fraction", 1.5,
     r"reheat_valve_quick_fraction: expected a share of the reheat capacity in \[0, 1\]"),
    ("reheat_valve_quick_signal", 0.0, r"reheat_valve_quick_signal: expected a valve signal in \(0, 1\]"),
    ("co2_infiltration_factor", -0.1, r"co2_infiltration_factor: expected a factor in \[0, 10\]"),
    ("co2_interzone_factor", float("nan"), r"co2_interzone_factor: expected a factor in \[0, 10\]"),
])
def test_params_reject_out_of_range_values(field: str, value: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        MultizoneParams.from_dict({field: value})


def test_duct_pressure_starts_at_410_pa_and_is_reset_down(bd: BoundaryData) -> None:
    """C2 as in BOPTEST's ``results_initialize_initial``: the duct-pressure set point is 410 Pa
    when the fan starts and falls to 50 Pa within ~25 min; BOPTEST's May mornings
    (``results_typical_cool_day``) start the fan at 1-2 kW for the same reason."""
    t0, t1 = 133 * 86400.0, 133 * 86400.0 + 7 * 3600.0   # 13 May, night to 07:00
    a = _run(bd, t0, t1, step=3600.0)
    dp = a["hvac_reaAhu_dp_sup_y"]
    first = int(np.argmax(dp > 0.0))        # the fan starts (warm-up or 06:00)
    assert first > 0 and np.all(dp[:first] == 0.0)
    assert 390.0 < dp[first] <= 410.0 and a["hvac_reaAhu_PFanSup_y"][first] > 2000.0
    t = a["time"] - a["time"][first]
    run = (t >= 0.0) & (dp > 0.0)
    assert np.all(np.diff(dp[run][: int(np.argmin(dp[run] > 50.0 + 1e-9)) + 1]) < 0.0)
    assert dp[np.argmin(np.abs(t - 600.0))] > 150.0
    assert np.all(dp[(t >= 1800.0) & (dp > 0.0)] == pytest.approx(50.0))
    # gain 0: the static reset alone, 50 Pa from the start
    ph = MultizonePhysics(MultizoneParams.from_dict({"duct_pressure_reset_gain_pa_s": 0.0}))
    ph.reset(t0, bd)
    b = ph.simulate(t0, t1, {}, bd)["hvac_reaAhu_dp_sup_y"]
    assert np.all(b[b > 0.0] == pytest.approx(50.0)) and np.any(b > 0.0)


def test_pressure_independent_boxes_above_50_pa() -> None:
    """Above ``box_control_dp_pa`` the boxes hold their flow set point plus an excess that
    grows with the duct pressure (BOPTEST: 1.58 x the 0.3 set point at 360 Pa, not the
    2.8 x of a pressure-dependent damper); the fan curve is met at the solved pressure."""
    def run(params: MultizoneParams, fan: float) -> dict[str, float]:
        emu = EmbeddedEmulator(MultizonePhysics(params))
        emu.initialize(10 * 86400.0 + 36000.0, 86400.0)   # January, 10:00
        dam = {f"hvac_oveZonAct{c}_yDam_{k}": v for c in CAP.values()
               for k, v in (("u", 0.3), ("activate", 1))}
        return emu.advance({**dam, "hvac_oveAhu_yFan_u": fan, "hvac_oveAhu_yFan_activate": 1})

    p = MultizoneParams()
    s = run(p, 0.817)
    dp, v = s["hvac_reaAhu_dp_sup_y"], s["hvac_reaAhu_V_flow_sup_y"]
    assert 250.0 < dp < 410.0
    assert dp + p.fan_k_s_pa_s2_m6 * v * v == pytest.approx(0.817 ** 2 * p.fan_dp0_pa)
    ratio = s["hvac_reaZonSou_V_flow_y"] / (0.3 * 0.94795)
    want = np.sqrt(p.box_control_dp_pa / p.dp_nominal_pa) + p.box_overflow_per_pa * (
        dp - p.box_control_dp_pa) / 0.3 * min(0.3 / (1.5 * 0.11028 / 0.94795), 1.0)
    assert ratio == pytest.approx(want) and 1.3 < ratio < 1.7
    # box_control_dp_pa = 0: pressure-dependent dampers at every pressure (sqrt law)
    q = MultizoneParams.from_dict({"box_control_dp_pa": 0.0})
    s = run(q, 0.817)
    ratio = s["hvac_reaZonSou_V_flow_y"] / (0.3 * 0.94795)
    assert ratio == pytest.approx(np.sqrt(s["hvac_reaAhu_dp_sup_y"] / q.dp_nominal_pa)) and ratio > 1.8


@pytest.mark.parametrize("quick", [0.0, 0.104])
def test_reheat_valve_characteristic(quick: float) -> None:
    """Reheat heat ``k_rh Q_rh,des f(y)`` with ``f(y) = (1 - b) y + b (1 - exp(-y / y_q))``
    (BOPTEST: 0.16 ``Q_rh,des`` already at a valve signal of 0.005-0.01); ``b = 0`` linear."""
    params = MultizoneParams.from_dict({"reheat_valve_quick_fraction": quick})

    def heat(valve: float) -> float:
        emu = EmbeddedEmulator(MultizonePhysics(params))
        emu.initialize(10 * 86400.0 + 36000.0, 86400.0)   # January, 10:00
        emu.set_step(7200.0)                               # >> reheat_time_constant_s
        s = emu.advance({"hvac_oveZonActSou_yReaHea_u": valve,
                         "hvac_oveZonActSou_yReaHea_activate": 1})
        return 1.2 * 1006.0 * s["hvac_reaZonSou_V_flow_y"] * (
            s["hvac_reaZonSou_TSup_y"] - s["hvac_reaAhu_TSup_y"])

    def f(y: float) -> float:
        return (1.0 - quick) * y + quick * (1.0 - np.exp(-y / params.reheat_valve_quick_signal))

    q_des = params.reheat_gain * 6.87e3
    assert heat(0.0) == pytest.approx(0.0, abs=1.0)
    for y in (0.01, 0.2):
        assert heat(y) == pytest.approx(q_des * f(y), rel=2e-3)
    if quick > 0.0:
        assert heat(0.01) > 8.0 * 0.01 * q_des


def test_zone_heating_loops_do_not_ring_after_the_morning_start(bd):
    """Issue 20: an occupied January day under baseline control, after 08:00 the 15-min
    zone-temperature differences stay small in every zone (BOPTEST: std 0.024-0.026 K on the
    zones of ``results_peak_heat_day``; the earlier model's reheat-lag limit cycle: 0.21-0.37 K)."""
    ph = MultizonePhysics()
    t0 = 14 * 86400.0
    ph.reset(t0, bd)
    out = ph.simulate(t0, t0 + 2 * 86400.0, {}, bd)
    t = out["time"]
    on_grid = t % 900.0 == 0.0
    tq = t[on_grid][1:]
    day2 = (tq >= t0 + 86400.0) & (tq % 86400.0 >= 8 * 3600.0) & (tq % 86400.0 < 19 * 3600.0)
    for z in CAP.values():
        d = np.diff(out[f"hvac_reaZon{z}_TZon_y"][on_grid])
        assert np.std(d[day2]) < 0.1, f"zone {z}: std of 15-min differences {np.std(d[day2]):.3f} K"


def test_co2_exchange_factors_move_only_the_co2(bd: BoundaryData) -> None:
    """The CO2 air-exchange factors leave temperatures and powers bit for bit unchanged (CO2 does
    not feed back); less core-perimeter exchange raises the occupied core CO2 and lowers the
    perimeter's, less infiltration raises the night CO2 of every zone."""
    t0, t1 = 190 * 86400.0, 191 * 86400.0

    def run(**kw: float) -> dict[str, np.ndarray]:
        ph = MultizonePhysics(MultizoneParams.from_dict(
            {**MultizoneParams().to_dict(), "co2_infiltration_factor": 1.0,
             "co2_interzone_factor": 1.0, **kw}))
        ph.reset(t0 - 86400.0, bd)
        ph.simulate(t0 - 86400.0, t0, {}, bd)
        return ph.simulate(t0, t1, {}, bd)

    base, iso, tight = run(), run(co2_interzone_factor=0.05), run(co2_infiltration_factor=0.2)
    for k in base:
        if "CO2" not in k:
            assert np.array_equal(base[k], iso[k]) and np.array_equal(base[k], tight[k]), k
    tod = (base["time"] % 86400.0) / 3600.0
    day, night = (tod >= 12.0) & (tod < 17.0), tod < 5.0
    assert iso["hvac_reaZonCor_CO2Zon_y"][day].mean() > base["hvac_reaZonCor_CO2Zon_y"][day].mean() + 5.0
    assert iso["hvac_reaZonSou_CO2Zon_y"][day].mean() < base["hvac_reaZonSou_CO2Zon_y"][day].mean()
    for c in CAP.values():
        k = f"hvac_reaZon{c}_CO2Zon_y"
        assert tight[k][night].mean() > base[k][night].mean() + 5.0
