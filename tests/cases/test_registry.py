"""The public case registry: specs from plain mappings and TOML files, read by every consumer."""

from __future__ import annotations

import copy

import pytest

from cases.registry import CaseError, load_case_file, register_case, spec_from_mapping, unregister_case
from cases.specs import get_spec, list_cases

BASE = {
    "name": "toy_zone", "area_m2": 50.0, "step_s": 900.0, "emulator": "tests.cases.toy_emulator:make_toy",
    "inputs": {"oveTSet_u": {"unit": "K", "min": 288.15, "max": 300.15, "description": "zone set-point"}},
    "measurements": {"reaTZon_y": {"unit": "K"}, "reaPEle_y": {"unit": "W"}},
    "forecast_points": {"TDryBul": {"unit": "K"}, "HGloHor": {"unit": "W/m2"}, "LowerSetp[z]": {"unit": "K"},
                        "UpperSetp[z]": {"unit": "K"},
                        "PriceElectricPowerConstant": {"unit": "EUR/kWh"}},
    "control_inputs": ["oveTSet_u"], "disturbances": ["TDryBul"],
    "powers": {"ElectricPower": ["reaPEle_y"]}, "prices": {"ElectricPower": "PriceElectricPowerConstant"},
    "comfort": [{"zone": "z", "measurement": "reaTZon_y", "lower_bound": "LowerSetp[z]",
                 "upper_bound": "UpperSetp[z]"}],
    "start_window_days": [10, 40],
}

TOML = """
name = "toy_file"
area_m2 = 50.0
control_inputs = ["oveTSet_u"]
disturbances = ["TDryBul"]
start_window_days = [10, 40]
[inputs.oveTSet_u]
unit = "K"
min = 288.15
max = 300.15
[measurements]
reaTZon_y = { unit = "K" }
reaPEle_y = { unit = "W" }
[forecast_points]
TDryBul = { unit = "K" }
HGloHor = { unit = "W/m2" }
"LowerSetp[z]" = { unit = "K" }
"UpperSetp[z]" = { unit = "K" }
Price = { unit = "EUR/kWh" }
[powers]
ElectricPower = ["reaPEle_y"]
[prices]
ElectricPower = "Price"
[[comfort]]
zone = "z"
measurement = "reaTZon_y"
lower_bound = "LowerSetp[z]"
upper_bound = "UpperSetp[z]"
"""


@pytest.fixture
def toy():
    spec = register_case(BASE)
    yield spec
    unregister_case(spec.name)


def test_registered_case_is_read_by_spec_lookup_emulators_and_formulation(toy) -> None:
    from cases.emulators import available_emulators, make_emulator
    from qpmpc.loop.formulation import formulate

    assert "toy_zone" in list_cases() and get_spec("toy_zone") is toy
    assert toy.outputs == ("reaTZon_y", "reaPEle_y") and toy.comfort[0].co2_measurement is None
    assert toy.start_window_s == (9 * 86400.0, 40 * 86400.0)
    assert "toy_zone" in available_emulators()
    emu = make_emulator("toy_zone")
    assert emu.get_name() == {"name": "toy_zone"}
    f = formulate("toy_zone", horizon=4)
    assert f.price_points == ("PriceElectricPowerConstant",)
    assert [s.kind for s in f.soft] == ["comfort", "power_floor"]


def test_data_generation_starts_in_the_case_window(toy) -> None:
    from surrogates.data import GenerationConfig

    starts = GenerationConfig("toy_zone", n_trajectories=6, n_steps=96, warmup_s=86400.0).start_times()
    assert (starts >= 9 * 86400.0).all() and (starts + 96 * 900.0 <= 40 * 86400.0).all()


def test_builtin_names_and_duplicates_are_refused(toy) -> None:
    with pytest.raises(CaseError, match="already registered"):
        register_case(BASE)
    with pytest.raises(CaseError, match="built-in"):
        register_case({**BASE, "name": "bestest_air"})


@pytest.mark.parametrize("edit, match", [
    (lambda d: d["measurements"].update(reaPEle_y={"unit": "kW"}),
     r"powers.ElectricPower: expected 'reaPEle_y' in 'W'"),
    (lambda d: d["forecast_points"].update({"LowerSetp[z]": {"unit": "degC"}}), r"comfort\[0\].lower_bound.*'K'"),
    (lambda d: d["inputs"].update(bad={"unit": "K", "min": 0, "max": 1}), r"inputs.bad: expected an input name"),
    (lambda d: d.pop("prices"), r"prices: expected a value"),
    (lambda d: d["forecast_points"].pop("HGloHor"), r"forecast_points: expected \['TDryBul', 'HGloHor'\]"),
    (lambda d: d["prices"].update(ElectricPower="Nope"), r"prices.ElectricPower.constant: expected a forecast point"),
    (lambda d: d["comfort"][0].update(co2_measurement="reaTZon_y"), r"both co2_measurement and co2_upper_bound"),
    (lambda d: d.update(emulator="no-colon"), r"emulator: expected 'package.module:factory'"),
    (lambda d: d.update(start_window_days=[40, 10]), r"start_window_days: expected 1 <= first <= last"),
])
def test_malformed_specs_name_the_field(edit, match) -> None:
    d = copy.deepcopy(BASE)
    edit(d)
    with pytest.raises(CaseError, match=match):
        spec_from_mapping(d)


def test_case_file_registers_and_reports_bad_toml(tmp_path) -> None:
    p = tmp_path / "case.toml"
    p.write_text(TOML)
    try:
        spec = load_case_file(p)
        assert get_spec("toy_file") is spec and spec.price_point("ElectricPower", "highly_dynamic") == "Price"
    finally:
        unregister_case("toy_file")
    p.write_text(TOML + "\nnot toml = = 1\n")
    with pytest.raises(CaseError, match="invalid TOML"):
        load_case_file(p)
    with pytest.raises(CaseError, match="expected a readable TOML file"):
        load_case_file(tmp_path / "missing.toml")


def test_case_files_reach_worker_processes_and_leave_with_unregister(tmp_path) -> None:
    import os
    import subprocess
    import sys

    from cases.registry import CASE_FILES_ENV

    p = tmp_path / "case.toml"
    p.write_text(TOML)
    load_case_file(p)
    try:
        assert str(p.resolve()) in os.environ[CASE_FILES_ENV]
        code = "from cases.specs import list_cases; print(list_cases()[-1])"
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                             env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}).stdout
        assert out.strip() == "toy_file"
    finally:
        unregister_case("toy_file")
    assert str(p.resolve()) not in os.environ.get(CASE_FILES_ENV, "")
