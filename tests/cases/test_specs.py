"""CaseSpec contracts against BOPTEST's configuration and reference payloads."""

from __future__ import annotations

import dataclasses
import json

import pytest

from cases.specs import DATA_DIR, WEATHER_POINTS, get_spec, list_cases

CASES = ("bestest_air", "multizone_office_simple_air")


def test_list_and_unknown() -> None:
    assert list_cases() == CASES
    with pytest.raises(ValueError, match="bestest_air.*multizone_office_simple_air.*'nope'"):
        get_spec("nope")


@pytest.mark.parametrize("case", CASES)
def test_spec_matches_boptest_metadata(case: str) -> None:
    spec = get_spec(case)
    d = DATA_DIR / case
    cfg = json.loads((d / "config.json").read_text())
    assert (spec.name, spec.area_m2, spec.step_s) == (cfg["name"], cfg["area"], cfg["step"])
    assert dict(spec.days) == json.loads((d / "days.json").read_text())
    inputs = json.loads((d / "get_inputs.json").read_text())
    assert dict(spec.inputs_payload) == inputs
    for name, meta in inputs.items():
        if name.endswith("_u"):
            i = spec.inputs[name]
            assert (i.unit, i.minimum, i.maximum, i.description) == (
                meta["Unit"], meta["Minimum"], meta["Maximum"], meta["Description"])
            assert inputs[i.activate]["Description"] == "Activation for " + meta["Description"]
    assert list(spec.measurements) == list(json.loads((d / "get_measurements.json").read_text()))
    assert list(spec.forecast_points) == list(
        json.loads((d / "get_forecast_points.json").read_text()))
    assert set(WEATHER_POINTS) <= set(spec.forecast_points)
    for p in WEATHER_POINTS:
        assert spec.weather_measurement(p) in spec.measurements
    kpis = json.loads((d / "kpis.json").read_text())
    assert {k: list(v) for k, v in spec.kpi_signals.items()} == kpis
    for c in spec.comfort:
        assert c.measurement in spec.measurements and c.co2_measurement in spec.measurements
        for b in (c.lower_bound, c.upper_bound, c.co2_upper_bound):
            assert b in spec.forecast_points
    assert all(o in spec.measurements for o in spec.outputs)
    assert all(d in spec.forecast_points for d in spec.disturbances)
    assert all(o in spec.outputs for o in spec.output_bounds)
    for sigs in spec.power_signals.values():
        assert all(s in spec.measurements and spec.measurements[s].unit == "W" for s in sigs)


def test_counts_and_control_inputs() -> None:
    b, m = get_spec("bestest_air"), get_spec("multizone_office_simple_air")
    assert (len(b.inputs), len(b.measurements), len(b.forecast_points)) == (4, 31, 36)
    assert (len(m.inputs), len(m.measurements), len(m.forecast_points)) == (29, 66, 62)
    assert b.control_inputs == ("fcu_oveTSup_u", "fcu_oveFan_u")
    assert len(m.control_inputs) == 12 and m.control_inputs[-2:] == (
        "hvac_oveAhu_yHea_u", "hvac_oveAhu_yCoo_u")
    assert "hvac_oveZonActCor_yDam_u" in m.control_inputs
    assert b.power_signals == {"ElectricPower": ("fcu_reaPCoo_y", "fcu_reaPFan_y"),
                               "GasPower": ("fcu_reaPHea_y",)}
    assert m.zones == ("cor", "eas", "nor", "sou", "wes")
    assert b.comfort[0].lower_bound == "LowerSetp[1]"


def test_frozen() -> None:
    spec = get_spec("bestest_air")
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.area_m2 = 1.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        spec.days["x"] = 1  # type: ignore[index]
