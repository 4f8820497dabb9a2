"""BOPTEST semantics of EmbeddedEmulator, driven by a small deterministic test physics.

The physics here is a test double (a first-order zone with a proportional baseline
controller); the contracts checked are BOPTEST's (docs/boptest.md §1.5) and the key sets /
orders of BOPTEST's own reference payloads.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping

import numpy as np
import pytest

from cases.boundary import BoundaryData
from cases.emulators import available_emulators, make_emulator
from cases.emulators.base import CasePhysics, EmbeddedEmulator, sample_times
from cases.interface import BoptestError, BoptestWarning, Emulator
from cases.kpi import compute_kpis
from cases.specs import DATA_DIR, WEATHER_POINTS, get_spec

SPEC = get_spec("bestest_air")
REF = DATA_DIR / "bestest_air" / "reference"


class FirstOrderZone:
    """dT/dt = (T_out - T)/tau + gain * fan * (T_sup - T); powers from the fan and coil duty."""

    spec = SPEC
    tau_s = 20000.0
    gain = 1.0 / 1800.0

    def __init__(self) -> None:
        self.t_zone = 293.15
        self.time = 0.0

    @staticmethod
    def _baseline(t_zone: float, lo: float, hi: float) -> dict[str, float]:
        fan = min(max(0.5 * (lo - t_zone), 0.0) + max(0.5 * (t_zone - hi), 0.0), 1.0)
        return {"con_oveTSetHea_u": lo, "con_oveTSetCoo_u": hi, "fcu_oveFan_u": fan,
                "fcu_oveTSup_u": 313.15 if t_zone < lo else (285.15 if t_zone > hi else 294.15)}

    def _weather(self, times: np.ndarray, boundary: BoundaryData) -> dict[str, np.ndarray]:
        return {self.spec.weather_measurement(p): boundary.weather_measured(p, times)
                for p in WEATHER_POINTS}

    def reset(self, start_time_s: float, boundary: BoundaryData) -> dict[str, float]:
        self.t_zone, self.time = 293.15, float(start_time_s)
        t = np.array([float(start_time_s)])
        u = self._baseline(self.t_zone, float(boundary.lookup_zoh("LowerSetp[1]", t)[0]),
                           float(boundary.lookup_zoh("UpperSetp[1]", t)[0]))
        out = {m: 0.0 for m in self.spec.measurements}
        out.update({k: float(v[0]) for k, v in self._weather(t, boundary).items()})
        out.update({"zon_reaTRooAir_y": self.t_zone, "zon_reaCO2RooAir_y": 600.0})
        return {**out, **u}

    def simulate(self, t0_s: float, t1_s: float, overrides: Mapping[str, float],
                 boundary: BoundaryData) -> dict[str, np.ndarray]:
        assert abs(t0_s - self.time) < 1e-9  # chronological calls (test-double sanity)
        times = sample_times(t0_s, t1_s)
        starts = np.concatenate([[t0_s], times[:-1]])
        lo = boundary.lookup_zoh("LowerSetp[1]", starts)
        hi = boundary.lookup_zoh("UpperSetp[1]", starts)
        t_out = boundary.weather_measured("TDryBul", times)
        n = times.size
        cols = {k: np.empty(n) for k in ("zon_reaTRooAir_y", "fan", "tsup", "lo", "hi")}
        t_prev = t0_s
        for k in range(n):
            u = {**self._baseline(self.t_zone, lo[k], hi[k]), **overrides}
            dt = times[k] - t_prev
            self.t_zone += dt * ((t_out[k] - self.t_zone) / self.tau_s
                                 + self.gain * u["fcu_oveFan_u"] * (u["fcu_oveTSup_u"]
                                                                     - self.t_zone))
            cols["zon_reaTRooAir_y"][k] = self.t_zone
            cols["fan"][k], cols["tsup"][k] = u["fcu_oveFan_u"], u["fcu_oveTSup_u"]
            cols["lo"][k], cols["hi"][k] = u["con_oveTSetHea_u"], u["con_oveTSetCoo_u"]
            t_prev = times[k]
        self.time = float(t1_s)
        duty = cols["fan"] * (cols["tsup"] - cols["zon_reaTRooAir_y"]) * 550.0
        out = {m: np.zeros(n) for m in self.spec.measurements}
        out.update(self._weather(times, boundary))
        out.update({"time": times, "zon_reaTRooAir_y": cols["zon_reaTRooAir_y"],
                    "zon_reaCO2RooAir_y": np.full(n, 600.0),
                    "fcu_reaPHea_y": np.maximum(duty, 0.0) / 0.9,
                    "fcu_reaPCoo_y": np.maximum(-duty, 0.0) / 3.0,
                    "fcu_reaPFan_y": 173.0 * cols["fan"] ** 3,
                    "fcu_reaFloSup_y": 0.55 * cols["fan"],
                    "fcu_oveFan_u": cols["fan"], "fcu_oveTSup_u": cols["tsup"],
                    "con_oveTSetHea_u": cols["lo"], "con_oveTSetCoo_u": cols["hi"]})
        return out


class FakeClock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def _keys(path) -> list[str]:
    with path.open() as fh:
        return [r[0] for r in list(csv.reader(fh))[1:]]


@pytest.fixture()
def clock() -> FakeClock:
    return FakeClock()


@pytest.fixture()
def emu(clock: FakeClock) -> EmbeddedEmulator:
    return EmbeddedEmulator(FirstOrderZone(), clock=clock)


# ------------------------------------------------------------------------------ select state
def test_protocols_and_select_state(emu: EmbeddedEmulator) -> None:
    assert isinstance(emu, Emulator)
    assert isinstance(FirstOrderZone(), CasePhysics)
    assert emu.get_step() == 3600.0
    assert emu.get_scenario() == {"electricity_price": "constant", "time_period": None,
                                  "temperature_uncertainty": None, "solar_uncertainty": None,
                                  "seed": None}
    assert emu.time == 0.0
    assert emu.get_name() == {"name": "bestest_air"}
    assert emu.get_version() == {"version": "1.0.0-dev\n"}
    assert emu.get_results(["zon_reaTRooAir_y"], -math.inf, math.inf)["time"] == [0.0]


def test_metadata_payloads_are_boptest(emu: EmbeddedEmulator) -> None:
    import json
    d = DATA_DIR / "bestest_air"
    assert emu.get_inputs() == json.loads((d / "get_inputs.json").read_text())
    assert emu.get_measurements() == json.loads((d / "get_measurements.json").read_text())
    assert emu.get_forecast_points() == json.loads((d / "get_forecast_points.json").read_text())
    assert emu.last_message == "Queried the forecast points and their meta-data successfully."


# ------------------------------------------------------------------------------ initialize
def test_initialize_payload_warmup_and_kpi_window(emu: EmbeddedEmulator) -> None:
    y = emu.initialize(43200, 43200)
    assert list(y) == _keys(REF / "initial_values.csv")
    assert y["time"] == 43200.0
    assert all(y[k] == 0.0 for k in y if k.endswith("_activate"))
    assert emu.last_message == ("Test simulation initialized successfully to 43200.0s with "
                                "warmup period of 43200.0s.")
    res = emu.get_results(["zon_reaTRooAir_y", "fcu_oveFan_u"], 0, 43200)
    assert res["time"][0] == 0.0 and res["time"][-1] == 43200.0
    assert np.allclose(np.diff(res["time"]), 30.0) and len(res["time"]) == 1441
    kpis = emu.get_kpis()  # only the sample at the test start counts
    assert kpis["tdis_tot"] == 0.0 and kpis["ener_tot"] == 0.0
    p = y["fcu_reaPCoo_y"] + y["fcu_reaPFan_y"]
    assert kpis["pele_tot"] == pytest.approx(p / 48.0 / 1000.0, rel=1e-12)
    assert kpis["time_rat"] is None and kpis["pdih_tot"] is None


def test_initialize_warmup_clamped_at_zero(emu: EmbeddedEmulator) -> None:
    emu.initialize(3600, 7200)
    assert emu.get_results(["zon_reaTRooAir_y"], -math.inf, math.inf)["time"][0] == 0.0


@pytest.mark.parametrize("args, msg", [
    (("a", 0), "Invalid value a for parameter start_time. Value must be a float, integer, or "
               "string able to be converted to a float, but is <class 'str'>."),
    ((0, -1), "Invalid value -1.0 for parameter warmup_period. Value must not be negative."),
    ((-5, 0), "Invalid value -5.0 for parameter start_time. Value must not be negative."),
    ((-5, "b"), "Invalid value b for parameter warmup_period. Value must be a float, integer, "
                "or string able to be converted to a float, but is <class 'str'>."),
])
def test_initialize_validation(emu: EmbeddedEmulator, args, msg: str) -> None:
    with pytest.raises(BoptestError) as ei:
        emu.initialize(*args)
    assert ei.value.status == 400 and ei.value.message == msg


def test_initialize_resets_overrides_and_history(emu: EmbeddedEmulator) -> None:
    emu.advance({"fcu_oveFan_u": 1, "fcu_oveFan_activate": 1})
    y = emu.initialize(0, 0)
    assert y["fcu_oveFan_activate"] == 0.0
    y = emu.advance({})
    ref = EmbeddedEmulator(FirstOrderZone()).advance({})
    assert y == ref
    assert emu.get_results(["fcu_oveFan_u"], 0, 1e9)["time"][0] == 0.0


# ------------------------------------------------------------------------------ step
def test_step_get_set(emu: EmbeddedEmulator) -> None:
    assert emu.set_step("900") == {"step": 900.0}
    assert emu.last_message == "Control step set successfully."
    assert emu.get_step() == 900.0
    assert emu.set_step(0) == {"step": 0.0}
    with pytest.raises(BoptestError, match="Value must not be negative"):
        emu.set_step(-1)
    with pytest.raises(BoptestError) as ei:
        emu.set_step("x")
    assert ei.value.status == 400
    assert emu.get_step() == 0.0
    y = emu.advance({})  # zero step: time does not move
    assert y["time"] == 0.0


def test_sample_times_rule() -> None:
    assert sample_times(0.0, 3600.0).tolist() == list(np.arange(30.0, 3601.0, 30.0))
    assert sample_times(0.0, 45.0).tolist() == [45.0]          # int(45/30) = 1 interval
    assert sample_times(0.0, 20.0).tolist() == [20.0]          # < 30 s: end point only
    assert sample_times(0.0, 75.0).tolist() == [37.5, 75.0]    # int(75/30) = 2 intervals
    assert sample_times(5.0, 5.0).size == 0


# ------------------------------------------------------------------------------ advance
def test_advance_payload_keys_and_message(emu: EmbeddedEmulator) -> None:
    y = emu.advance({})
    assert list(y) == _keys(REF / "advance_no_data.csv")
    assert y["time"] == 3600.0
    assert emu.last_message == "Advanced simulation successfully from 0.0s to 3600.0s."
    assert len(emu.get_results(["zon_reaTRooAir_y"], 0, 3600)["time"]) == 121


@pytest.mark.parametrize("key", ["time", "nope_u", "zon_reaTRooAir_y"])
def test_advance_unknown_key(emu: EmbeddedEmulator, key: str) -> None:
    with pytest.raises(BoptestError) as ei:
        emu.advance({key: 1})
    assert (ei.value.status, ei.value.message) == (400, f"Unexpected input variable: {key}.")
    assert emu.time == 0.0


@pytest.mark.parametrize("value", [1.2, "1.2", "invalid", 2, [1]])
def test_advance_bad_activate(emu: EmbeddedEmulator, value) -> None:
    with pytest.raises(BoptestError) as ei:
        emu.advance({"fcu_oveFan_activate": value})
    assert ei.value.status == 400
    assert ei.value.message.startswith(f"Invalid value {value} and/or type {type(value)} for "
                                       "input fcu_oveFan_activate.")


@pytest.mark.parametrize("value, on", [(1, True), (1.0, True), ("1", True), (True, True),
                                       ("True", True), ("true", True), (0, False), ("0", False),
                                       (False, False), ("False", False), ("false", False)])
def test_advance_activate_values(emu: EmbeddedEmulator, value, on: bool) -> None:
    y = emu.advance({"fcu_oveFan_u": 0.7, "fcu_oveFan_activate": value})
    assert y["fcu_oveFan_activate"] == (1.0 if on else 0.0)
    assert (y["fcu_oveFan_u"] == 0.7) is on


def test_advance_bad_u(emu: EmbeddedEmulator) -> None:
    with pytest.raises(BoptestError) as ei:
        emu.advance({"fcu_oveFan_u": "abc", "fcu_oveFan_activate": 1})
    assert ei.value.message == ("Invalid value abc for input fcu_oveFan_u. Value must be a "
                                "float, integer, or string able to be converted to a float, "
                                "but is <class 'str'>.")
    assert emu.time == 0.0  # nothing applied
    with pytest.raises(BoptestError, match="Invalid value nan for input fcu_oveFan_u"):
        emu.advance({"fcu_oveFan_u": "nan"})


def test_advance_clips_with_warning(emu: EmbeddedEmulator) -> None:
    with pytest.warns(BoptestWarning) as rec:
        y = emu.advance({"fcu_oveTSup_u": 400, "fcu_oveTSup_activate": 1,
                         "fcu_oveFan_u": -1, "fcu_oveFan_activate": 1})
    # BOPTEST prepends each new warning: alert = message + ';' + alert
    msg = ("WARNING: value of -1.0 for fcu_oveFan_u is below minimum of 0.  Using 0. ;"
           "WARNING: value of 400.0 for fcu_oveTSup_u is above maximum of 313.15.  Using "
           "313.15. ;")
    assert emu.last_message == msg and str(rec[0].message) == msg
    assert y["fcu_oveTSup_u"] == 313.15 and y["fcu_oveFan_u"] == 0.0
    assert y["time"] == 3600.0


def test_override_needs_activate_and_is_sticky(clock: FakeClock) -> None:
    a = EmbeddedEmulator(FirstOrderZone(), clock=clock)
    b = EmbeddedEmulator(FirstOrderZone(), clock=clock)
    # a _u value with _activate 0 is ignored: same as no data (advance_false_overwrite case)
    assert a.advance({"fcu_oveFan_u": 1.0, "fcu_oveFan_activate": 0}) == b.advance({})
    # activate alone: uses the _u value sent earlier (FMU inputs keep their values)
    y = a.advance({"fcu_oveFan_activate": 1})
    assert y["fcu_oveFan_u"] == 1.0 and y["fcu_oveFan_activate"] == 1.0
    # omitted keys stay as they were: still overridden
    y = a.advance({})
    assert y["fcu_oveFan_u"] == 1.0
    fan = a.get_results(["fcu_oveFan_u"], 3600.0 + 1, 3 * 3600.0)["fcu_oveFan_u"]
    assert all(v == 1.0 for v in fan)
    # an override of exactly 0.0 is honoured
    y = a.advance({"fcu_oveFan_u": 0.0})
    assert y["fcu_oveFan_u"] == 0.0
    # JSON null values are skipped
    y = a.advance({"fcu_oveFan_u": None})
    assert y["fcu_oveFan_u"] == 0.0
    # deactivating returns to the baseline
    y = a.advance({"fcu_oveFan_activate": 0})
    assert y["fcu_oveFan_activate"] == 0.0
    assert a.get_results(["fcu_oveFan_activate"], 5 * 3600.0 + 1, 6 * 3600.0)[
        "fcu_oveFan_activate"] == [0.0] * 120


def test_end_of_scenario(emu: EmbeddedEmulator) -> None:
    emu.initialize(0, 0, final_time=5400)
    assert emu.advance({})["time"] == 3600.0
    assert emu.advance({})["time"] == 5400.0  # truncated to the end time
    assert emu.advance({}) == {}
    assert emu.last_message == "End of test case scenario time period reached."
    assert emu.scenario_end


def test_simulation_failure_is_500(emu: EmbeddedEmulator) -> None:
    def boom(*args, **kwargs):
        raise FloatingPointError("diverged")
    emu.physics.simulate = boom  # type: ignore[method-assign]
    with pytest.raises(BoptestError) as ei:
        emu.advance({})
    assert ei.value.status == 500
    assert ei.value.message == "Failed to advance simulation: diverged."
    assert "diverged" in ei.value.payload


# ------------------------------------------------------------------------------ results
def test_results_window_and_errors(emu: EmbeddedEmulator) -> None:
    emu.advance({})
    r = emu.get_results("zon_reaTRooAir_y", 900, 2700)
    assert r["time"][0] == 900.0 and r["time"][-1] == 2700.0 and len(r["time"]) == 61
    r = emu.get_results(["fcu_oveFan_u"], 899.9, 915.0)  # snapped inside the window
    assert r["time"] == [900.0]
    r = emu.get_results(["fcu_oveFan_u"], "-Infinity", "Infinity")
    assert len(r["time"]) == 121
    assert emu.get_results([], 0, 10) == {}
    assert emu.last_message == "Queried results data successfully for point names []."
    assert emu.get_results(["time"], 0, 60) == {"time": [0.0, 30.0, 60.0]}
    assert emu.get_results(["fcu_oveFan_u"], 2000, 1000) == {"fcu_oveFan_u": [], "time": []}
    with pytest.raises(BoptestError) as ei:  # no stored sample >= start: BOPTEST fails (500)
        emu.get_results(["fcu_oveFan_u"], 1e6, 2e6)
    assert ei.value.status == 500
    with pytest.raises(BoptestError) as ei:
        emu.get_results(["bad"], 0, 10)
    assert ei.value.message == ("Invalid point name bad in parameter point_names.  Check lists "
                                "of available inputs and measurements.")
    with pytest.raises(BoptestError, match="start_time"):
        emu.get_results(["fcu_oveFan_u"], "x", 10)


# ------------------------------------------------------------------------------ forecast
def test_forecast_matches_boundary_and_validates(emu: EmbeddedEmulator) -> None:
    emu.advance({})
    fc = emu.get_forecast(["TDryBul", "LowerSetp[1]"], 7200, 1800)
    assert fc == BoundaryData.for_case("bestest_air").forecast(
        ["TDryBul", "LowerSetp[1]"], 3600.0, 7200.0, 1800.0)
    assert fc["time"] == [3600, 5400, 7200, 9000, 10800]
    assert emu.last_message == "Queried the forecast data successfully."
    assert emu.get_forecast("TDryBul", 0, 3600)["time"] == [3600]
    with pytest.raises(BoptestError, match="horizon. Value must not be negative"):
        emu.get_forecast(["TDryBul"], -1, 3600)
    with pytest.raises(BoptestError, match="interval. Value must be positive"):
        emu.get_forecast(["TDryBul"], 10, 0)
    with pytest.raises(BoptestError) as ei:
        emu.get_forecast(["TDryBul", "x"], 10, 1)
    assert ei.value.message == ("Invalid point name(s) ['x'] in parameter point_names.  Check "
                                "list of available forecast points.")


# ------------------------------------------------------------------------------ scenario
def test_scenario_rules(emu: EmbeddedEmulator) -> None:
    out = emu.set_scenario({"electricity_price": "dynamic", "temperature_uncertainty": "low",
                            "seed": 5})
    assert out == {"electricity_price": "dynamic", "time_period": None,
                   "temperature_uncertainty": "low", "solar_uncertainty": None, "seed": 5}
    assert emu.last_message == "Test case scenario was set successfully."
    out = emu.set_scenario({})  # price kept, uncertainties and seed reset; payload echoes
    assert out == {"electricity_price": None, "time_period": None,
                   "temperature_uncertainty": None, "solar_uncertainty": None, "seed": None}
    assert emu.get_scenario() == {"electricity_price": "dynamic", "time_period": None,
                                  "temperature_uncertainty": None, "solar_uncertainty": None,
                                  "seed": None}
    assert emu.set_scenario({"solar_uncertainty": "none", "seed": 0})["seed"] is None
    assert emu.last_message == "Test case scenario was set successfully."
    assert emu.get_scenario()["solar_uncertainty"] is None
    emu.get_scenario()
    assert emu.last_message == "Queried current test case for scenario successfully."


@pytest.mark.parametrize("sc, fragment", [
    ({"electricity_price": "cheap"}, "Scenario parameter electricy_price is cheap"),
    ({"time_period": "summer"}, "Scenario parameter time_period is summer"),
    ({"temperature_uncertainty": "huge"}, "Scenario parameter temperature_uncertainty is huge"),
    ({"seed": "3"}, "seed"), ({"seed": 1.5}, "seed"), ({"seed": -1}, "seed"),
])
def test_scenario_validation(emu: EmbeddedEmulator, sc, fragment: str) -> None:
    with pytest.raises(BoptestError) as ei:
        emu.set_scenario(sc)
    assert ei.value.status == 400 and fragment in ei.value.message


def test_scenario_partial_application(emu: EmbeddedEmulator) -> None:
    with pytest.raises(BoptestError, match="peak_heat_day"):
        emu.set_scenario({"electricity_price": "highly_dynamic", "time_period": "bad"})
    assert emu.get_scenario()["electricity_price"] == "highly_dynamic"
    # time_period stored, but the failing later key prevents the initialisation
    with pytest.raises(BoptestError, match="temperature_uncertainty is bad"):
        emu.set_scenario({"time_period": "mix_day", "temperature_uncertainty": "bad"})
    assert emu.get_scenario()["time_period"] == "mix_day" and emu.time == 0.0


def test_scenario_time_period_initialises_test(emu: EmbeddedEmulator) -> None:
    emu.set_step(86400)
    out = emu.set_scenario({"time_period": "typical_heat_day"})
    start = (51 - 7) * 86400.0
    assert out["time_period"]["time"] == start and emu.time == start
    assert emu.start_time == start and emu.end_time == start + 14 * 86400.0
    assert emu.get_scenario()["time_period"] == "typical_heat_day"
    r = emu.get_results(["zon_reaTRooAir_y"], -math.inf, math.inf)
    assert r["time"][0] == start - 7 * 86400.0
    n = 0
    while emu.advance({}):
        n += 1
    assert n == 14 and emu.time == start + 14 * 86400.0


# ------------------------------------------------------------------------------ KPIs
def test_kpis_from_test_start_with_price_scenarios(emu: EmbeddedEmulator, clock) -> None:
    emu.initialize(86400, 86400)
    emu.set_step(1800)
    for _ in range(4):
        clock.now += 0.9  # 0.9 s of "controller" time between advances
        emu.advance({})
    kpis = emu.get_kpis()
    assert list(kpis) == ["tdis_tot", "idis_tot", "ener_tot", "cost_tot", "emis_tot",
                          "pele_tot", "pgas_tot", "pdih_tot", "time_rat"]
    assert kpis["time_rat"] == pytest.approx(0.9 / 1800)
    names = [s for v in SPEC.kpi_signals.values() for s in v]
    res = emu.get_results(names, 86400, math.inf)
    ref = compute_kpis(np.array(res["time"]), {k: np.array(v) for k, v in res.items()},
                       SPEC.kpi_signals, BoundaryData.for_case("bestest_air"), 48.0)
    for k in ("tdis_tot", "ener_tot", "cost_tot", "pele_tot", "pgas_tot"):
        assert kpis[k] == ref.totals[k]
    assert kpis["ener_tot"] > 0
    emu.set_scenario({"electricity_price": "highly_dynamic"})
    assert emu.get_kpis()["ener_tot"] == kpis["ener_tot"]
    assert emu.get_kpis_disaggregated()["ener"]["fcu_reaPHea_y"] >= 0.0


# ------------------------------------------------------------------------------ stop, registry
def test_stop(emu: EmbeddedEmulator) -> None:
    emu.stop()
    with pytest.raises(BoptestError):
        emu.advance({})


def test_registry_errors() -> None:
    with pytest.raises(ValueError, match="bestest_air"):
        make_emulator("nope")
    assert "multizone_office_simple_air" in available_emulators()


def test_uncertain_forecasts(emu: EmbeddedEmulator) -> None:
    """docs/boptest.md §1.5.7: seeded, fixed within the hour, 48-h limit, hourly-interval warning."""
    emu.set_step(300)
    emu.set_scenario({"temperature_uncertainty": "medium", "solar_uncertainty": "low",
                      "seed": 1})
    names = ["TDryBul", "HGloHor", "LowerSetp[1]"]
    f1 = emu.get_forecast(names, 24 * 3600, 3600)
    det = BoundaryData.for_case("bestest_air").forecast(names, 0.0, 24 * 3600.0, 3600.0)
    assert f1["LowerSetp[1]"] == det["LowerSetp[1]"]
    assert f1["TDryBul"] != det["TDryBul"]
    assert emu.get_forecast(names, 24 * 3600, 3600) == f1
    emu.advance({})  # +300 s, same hour: same hourly errors, interpolated at the new times
    f2 = emu.get_forecast(names, 24 * 3600, 3600)
    exp = np.interp(np.array(f2["time"][:24], float), np.array(f1["time"], float),
                    np.array(f1["TDryBul"]))
    np.testing.assert_allclose(f2["TDryBul"][:24], exp, rtol=0, atol=1e-9)
    assert emu.last_message == "Queried the forecast data successfully."
    emu.get_forecast(["TDryBul"], 3600, 1800)
    assert emu.last_message == ("Value 1800.0 for parameter interval. Note that error model "
                                "for temperature_uncertainty scenario validated at hourly "
                                "intervals.")
    with pytest.raises(BoptestError) as ei:
        emu.get_forecast(["TDryBul"], 49 * 3600, 3600)
    assert ei.value.message == ("Invalid value 176400.0 for parameter horizon. Value must <= "
                                "48 hours in a temperature_uncertainty scenario.")
    other = EmbeddedEmulator(FirstOrderZone())
    other.set_scenario({"temperature_uncertainty": "medium", "seed": 2})
    assert other.get_forecast(["TDryBul"], 24 * 3600, 3600)["TDryBul"] != f1["TDryBul"]


def test_non_finite_requests_fail_cleanly(emu: EmbeddedEmulator) -> None:
    """Where BOPTEST's simulator/forecaster would fail (500), never hang or exhaust memory."""
    with pytest.raises(BoptestError) as ei:
        emu.get_forecast(["TDryBul"], "Infinity", 3600)
    assert ei.value.status == 500
    with pytest.raises(BoptestError) as ei:
        emu.initialize("Infinity", 0)
    assert ei.value.status == 500
    emu.initialize(0, 0)
    emu.set_step("Infinity")
    with pytest.raises(BoptestError) as ei:
        emu.advance({})
    assert ei.value.status == 500 and emu.time == 0.0
