"""Boundary-data pipeline against BOPTEST's own forecasts and weather-station outputs."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from cases.boundary import YEAR_S, BoundaryData, forecast_times
from cases.specs import DATA_DIR, WEATHER_POINTS, get_spec

CASES = ("bestest_air", "multizone_office_simple_air")


def _table(path: Path) -> dict[str, np.ndarray]:
    with path.open() as fh:
        rows = list(csv.reader(fh))
    data = np.array([[float(x) for x in r] for r in rows[1:]])
    return {h: data[:, i] for i, h in enumerate(rows[0])}


@pytest.fixture(scope="module", params=CASES)
def bd(request: pytest.FixtureRequest) -> BoundaryData:
    return BoundaryData.for_case(request.param)


def test_grid_steps() -> None:
    assert BoundaryData.for_case("bestest_air").grid_step_s == 600.0
    assert BoundaryData.for_case("multizone_office_simple_air").grid_step_s == 900.0


def test_deterministic_weather_forecasts_denver() -> None:
    """BOPTEST's hourly TDryBul / HGloHor forecasts for DRYCOLD, 1000 issue times x 49 leads."""
    bd = BoundaryData.for_case("bestest_air")
    ref = np.load(DATA_DIR / "weather_check" / "deterministic_forecasts.npz")
    for point, tol in (("TDryBul", 1e-9), ("HGloHor", 1e-8)):
        issue = ref[point + "_issue_time_s"]
        times = issue[:, None] + 3600.0 * np.arange(49)[None, :]
        got = bd.lookup(point, times.ravel()).reshape(times.shape)
        assert np.max(np.abs(got - ref[point])) < tol, point
        fc = bd.forecast([point], float(issue[7]), 48 * 3600.0, 3600.0)
        assert np.max(np.abs(np.array(fc[point]) - ref[point][7])) < tol


def test_put_forecast_all_reference(bd: BoundaryData) -> None:
    """``put_forecast_all.csv``: every forecast point, horizon 7200 s, interval 1800 s, t = 0."""
    ref = _table(DATA_DIR / bd.case / "reference" / "put_forecast_all.csv")
    fc = bd.forecast(list(bd.point_names), 0.0, 7200.0, 1800.0)
    assert fc["time"] == [0, 1800, 3600, 5400, 7200]
    assert set(fc) == set(ref)
    for p in bd.point_names:
        got, exp = np.array(fc[p]), ref[p]
        assert np.all(np.abs(got - exp) <= 1e-9 * np.maximum(1.0, np.abs(exp))), p


def test_put_forecast_one_reference(bd: BoundaryData) -> None:
    ref = _table(DATA_DIR / bd.case / "reference" / "put_forecast_one.csv")
    fc = bd.forecast(["EmissionsElectricPower"], 0.0, 7200.0, 1800.0)
    assert list(fc) == ["time", "EmissionsElectricPower"]
    assert fc["EmissionsElectricPower"] == ref["EmissionsElectricPower"].tolist()


# Max deviation of the reader curve from the weather-station references (500 points,
# 8 significant digits, linearly re-interpolated from 30-s samples): the references' own
# resolution, except radiation near sunrise/sunset (interpolation of a kinked curve).
STATION_TOL = {"TDryBul": 1e-3, "TDewPoi": 1e-3, "TWetBul": 1e-3, "TBlaSky": 1e-3,
               "relHum": 1e-4, "nTot": 1e-4, "nOpa": 1e-4, "winSpe": 1e-3, "winDir": 1e-3,
               "HGloHor": 0.01, "HDirNor": 0.03, "HDifHor": 0.005, "HHorIR": 0.002,
               "ceiHei": 4.0, "pAtm": 1e-9, "lat": 1e-7, "lon": 1e-7, "cloTim": 0.01,
               "solTim": 0.01, "solDec": 1e-6, "solHouAng": 1e-5, "solZen": 1e-5,
               "solAlt": 1e-5}


@pytest.mark.parametrize("which", ["results_initialize_initial", "results_initialize_advance"])
def test_weather_station_measurements(bd: BoundaryData, which: str) -> None:
    """All 23 weather-station outputs of the real emulator over days 0-1.5 (both climates)."""
    spec = get_spec(bd.case)
    ref = _table(DATA_DIR / bd.case / "reference" / f"{which}.csv")
    t = ref["time"]
    assert set(STATION_TOL) == set(WEATHER_POINTS)
    for p, tol in STATION_TOL.items():
        got = bd.weather_measured(p, t)
        err = np.max(np.abs(got - ref[spec.weather_measurement(p)]))
        assert err <= tol, (p, err)


def test_forecast_time_vector_semantics(bd: BoundaryData) -> None:
    assert bd.forecast(["TDryBul"], 100.0, 0.0, 3600.0)["time"] == [100]
    fc = bd.forecast(["TDryBul"], 0.0, 5000.0, 1800.0)
    assert fc["time"] == [0, 1800, 3600]  # floor(horizon/interval) + 1 points
    assert fc["time"] == forecast_times(0.0, 5000.0, 1800.0).tolist()
    assert all(isinstance(x, int) for x in fc["time"])
    with pytest.raises(ValueError, match="horizon"):
        bd.forecast(["TDryBul"], 0.0, -1.0, 1.0)
    with pytest.raises(ValueError, match="interval"):
        bd.forecast(["TDryBul"], 0.0, 10.0, 0.0)
    with pytest.raises(ValueError, match="'nope'"):
        bd.forecast(["nope"], 0.0, 10.0, 1.0)


def test_year_end_wraps(bd: BoundaryData) -> None:
    """Requests crossing the year end wrap to its start (BOPTEST's data manager): times past
    31 536 000 s read the start of the grid, the year end itself reads the grid's last row."""
    names = list(bd.point_names)
    late = bd.forecast(names, YEAR_S - 3600.0, 9000.0, 1800.0)
    early = bd.forecast(names, 0.0, 5400.0, 1800.0)
    assert late["time"][-1] == YEAR_S + 5400
    for p in names:
        np.testing.assert_allclose(late[p][3:], early[p][1:], rtol=1e-9, atol=1e-9)
    end = bd.forecast(["TDryBul", "cloTim"], YEAR_S, 0.0, 1.0)  # starts in the next year
    assert end["cloTim"] == [0.0]
    assert late["cloTim"][2] == YEAR_S


def test_zero_order_hold_and_occupancy_artefact() -> None:
    """bestest_air: occupied band over [08:00, 18:10) as in BOPTEST's CSV (docs/boptest.md §2.1)."""
    bd = BoundaryData.for_case("bestest_air")
    t = np.array([28799.0, 28800.0, 18 * 3600.0 + 300.0, 18 * 3600.0 + 600.0])
    assert bd.lookup_zoh("LowerSetp[1]", t).tolist() == [288.15, 294.15, 294.15, 288.15]
    assert bd.lookup("Occupancy[1]", t).tolist() == [0.0, 2.0, 2.0, 0.0]
    fc = bd.forecast(["UpperCO2[1]"], 28200.0, 1200.0, 300.0)
    assert fc["UpperCO2[1]"] == [1500.0, 1500.0, 894.0, 894.0, 894.0]
    with pytest.raises(ValueError, match="non-weather"):
        bd.lookup_zoh("TDryBul", t)


def test_multizone_setpoints_gains_occupancy() -> None:
    """Rebuilt from sim.csv (docs/boptest.md §2.3 item 4); values of docs/boptest.md §2.2."""
    bd = BoundaryData.for_case("multizone_office_simple_air")
    noon, night = np.array([13.5 * 3600.0]), np.array([2 * 3600.0])
    for z in ("cor", "eas", "nor", "sou", "wes"):
        assert bd.lookup(f"LowerSetp[{z}]", noon)[0] == 293.15
        assert bd.lookup(f"LowerSetp[{z}]", night)[0] == 285.15
        assert bd.lookup(f"UpperSetp[{z}]", night)[0] == 303.15
        assert bd.lookup(f"UpperCO2[{z}]", night)[0] == 894.0
    assert bd.lookup("Occupancy[cor]", noon)[0] == 49.0
    assert bd.lookup("Occupancy[cor]", night)[0] == 2.0
    assert bd.lookup("Occupancy[nor]", noon)[0] == 10.0
    assert bd.lookup("InternalGainsRad[cor]", night)[0] == pytest.approx(393.8688)
    assert bd.lookup("InternalGainsRad[cor]", noon)[0] == pytest.approx(7877.376)
    prices = bd.lookup("PriceElectricPowerConstant", np.array([0.0, 1e7]))
    assert prices.tolist() == [0.094, 0.094]


def test_weather_point_validation(bd: BoundaryData) -> None:
    with pytest.raises(ValueError, match="weather point"):
        bd.weather_measured("LowerSetp[1]", [0.0])
    assert set(WEATHER_POINTS) <= set(bd.point_names)


def test_uncertain_temperature_error_statistics() -> None:
    """AR(1) Gaussian error of docs/boptest.md §1.5.7 (forecast = deterministic - error)."""
    from cases.boundary import UNCERTAINTY_PARAMS, uncertain_forecast

    det = np.full(26, 270.0)
    errs = np.array([det - uncertain_forecast("TDryBul", "medium", det, 24 * 3600.0, s)
                     for s in range(3000)])
    prm = UNCERTAINTY_PARAMS["medium"]
    assert abs(errs[:, 0].mean() - prm["F0"]) < 4 * prm["K0"] / np.sqrt(3000)
    assert errs[:, 0].std() == pytest.approx(prm["K0"], rel=0.06)
    resid = errs[:, 1:] - prm["F"] * errs[:, :-1]
    assert resid.std() == pytest.approx(prm["K"], rel=0.03)
    np.testing.assert_array_equal(errs[5], det - uncertain_forecast("TDryBul", "medium", det,
                                                                      24 * 3600.0, 5))


def test_uncertain_solar_bounds_and_night() -> None:
    from cases.boundary import uncertain_forecast

    bd = BoundaryData.for_case("bestest_air")
    hours = np.arange(0.0, 49 * 3600.0 + 0.1, 3600.0)
    det = bd.lookup("HGloHor", hours)
    for seed in (1, 2, 3):
        fc = uncertain_forecast("HGloHor", "high", det, 48 * 3600.0, seed)
        assert np.all(fc[det == 0.0] == 0.0)
        assert np.all(fc >= 0.2 * det - 1e-12) and np.all(fc <= 2.0 * det + 1e-12)
    with pytest.raises(ValueError, match="level"):
        uncertain_forecast("HGloHor", "extreme", det, 48 * 3600.0, 1)
    with pytest.raises(ValueError, match="shape"):
        uncertain_forecast("TDryBul", "low", det, 24 * 3600.0, 1)


@pytest.mark.parametrize("period", ["peak_heat_day", "typical_cool_day"])
def test_weather_station_over_scenario_periods(bd: BoundaryData, period: str) -> None:
    """Dry bulb (and, multizone, global horizontal) over 9 days of each reference period.

    Checks the Modelica Akima rule (exact-zero degenerate test in the file's units) where the
    hourly data have equal consecutive slopes: scipy's Akima is off by up to 0.38 K there.
    """
    spec = get_spec(bd.case)
    ref = _table(DATA_DIR / bd.case / "reference" / f"results_{period}.csv")
    t = ref["time"]
    err = np.abs(bd.weather_measured("TDryBul", t) - ref[spec.weather_measurement("TDryBul")])
    assert err.max() < 1e-3
    key = spec.weather_measurement("HGloHor")
    if key in ref:
        assert np.abs(bd.weather_measured("HGloHor", t) - ref[key]).max() < 0.05
