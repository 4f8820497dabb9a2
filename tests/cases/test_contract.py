"""check_emulator: passes on the embedded emulators and the toy case, names the problem of broken ones."""

from __future__ import annotations

import pytest

from cases.contract import check_emulator
from cases.registry import register_case, unregister_case
from tests.cases.test_registry import BASE
from tests.cases.toy_emulator import ToyEmulator


@pytest.fixture(scope="module", autouse=True)
def toy_case():
    register_case(BASE, replace=True)
    yield
    unregister_case(BASE["name"])


@pytest.mark.parametrize("case", ["bestest_air", "multizone_office_simple_air"])
def test_embedded_emulators_honour_the_contract(case: str) -> None:
    from cases.emulators import make_emulator

    report = check_emulator(make_emulator(case))
    assert report.ok, str(report)


def test_toy_emulator_honours_the_contract() -> None:
    report = check_emulator(ToyEmulator())
    assert report.ok, str(report)
    assert "honours the contract" in str(report)


class NoTime(ToyEmulator):
    def advance(self, u=None):
        s = super().advance(u)
        del s["time"]
        return s


class NoEcho(ToyEmulator):
    def _state(self, power):
        s = super()._state(power)
        del s["oveTSet_u"]
        return s


class WrongEcho(ToyEmulator):
    def _state(self, power):
        return {**super()._state(power), "oveTSet_u": 0.0}


class NoForecastTime(ToyEmulator):
    def get_forecast(self, point_names, horizon, interval):
        out = super().get_forecast(point_names, horizon, interval)
        del out["time"]
        return out


class NoEndTime(ToyEmulator):
    def initialize(self, start_time, warmup_period, final_time=None):
        s = super().initialize(start_time, warmup_period, final_time)
        del self.end_time
        return s

    def __getattr__(self, name):
        raise AttributeError(name)


class ScenarioList(ToyEmulator):
    def set_scenario(self, scenario):
        return [scenario]


class Silent(ToyEmulator):
    def advance(self, u=None):
        return super().advance({k: v for k, v in dict(u or {}).items() if k.startswith("oveTSet")})


class NoKpis(ToyEmulator):
    def get_kpis(self):
        return {"ener_tot": 1.0}


class MissingMethod:
    last_message = ""

    def get_name(self):
        return {"name": "toy_zone"}


@pytest.mark.parametrize("cls, match", [
    (NoTime, "advance(<overrides>): expected key 'time'"),
    (NoEcho, "expected the active input 'oveTSet_u' echoed back"),
    (WrongEcho, "expected 'oveTSet_u' echoed back within"),
    (NoForecastTime, "get_forecast(...): expected key 'time'"),
    (NoEndTime, "end_time: expected a number attribute"),
    (ScenarioList, "set_scenario(...): expected a mapping"),
    (Silent, "expected BoptestError(400) for an unknown input"),
    (NoKpis, "get_kpis(): expected keys"),
    (MissingMethod, "methods: expected every method of cases.interface.Emulator, missing ['get_version'"),
])
def test_broken_emulators_are_named(cls, match: str) -> None:
    report = check_emulator(cls())
    assert not report.ok
    assert any(match in p for p in report.problems), str(report)
