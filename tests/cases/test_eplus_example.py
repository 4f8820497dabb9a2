"""The EnergyPlus worked example of docs/bring-your-own-building.md, executed (skips without pyenergyplus)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from cases.eplus import CASE_FILE, pyenergyplus_available
from cases.registry import load_case_file, unregister_case

DOC = Path(__file__).resolve().parents[2] / "docs" / "bring-your-own-building.md"

needs_eplus = pytest.mark.skipif(not pyenergyplus_available(),
                                 reason="pyenergyplus is not installed (pip install 'qpmpc-buildings[energyplus]')")


def test_case_file_loads_without_energyplus() -> None:
    try:
        spec = load_case_file(CASE_FILE)
        assert spec.name == "eplus_office_small" and len(spec.comfort) == 5
        assert spec.price_point("ElectricPower", "dynamic") == "PriceElectricPowerDynamic"
    finally:
        unregister_case("eplus_office_small")


@needs_eplus
def test_adapter_honours_the_contract() -> None:
    from cases.contract import check_emulator
    from cases.eplus import office_small, register_office_small

    register_office_small()
    try:
        report = check_emulator(office_small())
        assert report.ok, str(report)
    finally:
        unregister_case("eplus_office_small")


@pytest.mark.slow
@needs_eplus
def test_worked_example_runs_from_the_idf_to_kpis(capsys) -> None:
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.DOTALL)
    code = next(b for b in blocks if "register_office_small" in b)
    scope: dict[str, object] = {}
    try:
        exec(compile(code, str(DOC), "exec"), scope)  # noqa: S102 - the documented example
    finally:
        unregister_case("eplus_office_small")
    out = capsys.readouterr().out
    assert "honours the contract" in out
    mpc, base = scope["mpc"], scope["base"]
    assert mpc.completed and base.completed and mpc.steps == base.steps == 96
    for key in ("ener_tot", "cost_tot", "tdis_tot"):
        assert mpc.kpis[key] is not None and base.kpis[key] is not None and base.kpis[key] >= 0
    assert base.kpis["ener_tot"] > 0
