"""End to end: the embedded ``multizone_office_simple_air`` behind the BOPTEST-compatible server."""

from __future__ import annotations

import math

import pytest

from cases.client import BoptestClient
from cases.emulators import make_emulator
from cases.interface import BoptestWarning
from cases.server import BoptestServer

CASE = "multizone_office_simple_air"
FAST = {"retries": 0, "timeout_s": 30.0, "connect_timeout_s": 2.0}


def test_end_to_end_embedded_multizone_matches_in_process() -> None:
    """Remote client over real HTTP answers exactly as the in-process emulator does."""
    local = make_emulator(CASE)
    with BoptestServer(port=0) as srv:  # default factory: cases.emulators.make_emulator
        with BoptestClient(srv.url, **FAST) as client:
            assert CASE in client.get_testcases()
        with BoptestClient(srv.url, testcase=CASE, **FAST) as remote:
            assert remote.get_name() == local.get_name() == {"name": CASE}
            assert remote.get_inputs() == local.get_inputs()
            assert remote.get_measurements() == local.get_measurements()
            assert remote.get_forecast_points() == local.get_forecast_points()
            assert remote.set_step(1800) == local.set_step(1800)
            start, warmup = 5 * 86400.0 + 7 * 3600.0, 6 * 3600.0
            args = (start, warmup, start + 4 * 1800.0)
            assert remote.initialize(*args) == local.initialize(*args)
            u = {"hvac_oveAhu_TSupSet_u": 400.0, "hvac_oveAhu_TSupSet_activate": 1}
            with pytest.warns(BoptestWarning, match="above maximum"):
                got = remote.advance(u)
            with pytest.warns(BoptestWarning, match="above maximum"):
                want = local.advance(u)
            assert got == want and remote.last_message == local.last_message
            u = {"hvac_oveZonActCor_yDam_u": 0.8, "hvac_oveZonActCor_yDam_activate": 1,
                 "hvac_oveAhu_TSupSet_activate": 0}
            assert remote.advance(u) == local.advance(u)
            points = ["hvac_reaZonCor_TZon_y", "hvac_oveZonActCor_yDam_u", "time"]
            assert remote.get_results(points, -math.inf, math.inf) == local.get_results(
                points, -math.inf, math.inf)
            fc = ["TDryBul", "LowerSetp[cor]", "InternalGainsRad[eas]", "PriceElectricPowerDynamic"]
            assert remote.get_forecast(fc, 7200, 1800) == local.get_forecast(fc, 7200, 1800)
            while remote.advance({}):
                pass
            assert remote.last_message == "End of test case scenario time period reached."
            while local.advance({}):
                pass
            got_k, want_k = remote.get_kpis(), local.get_kpis()
            assert {k: v for k, v in got_k.items() if k != "time_rat"} == {
                k: v for k, v in want_k.items() if k != "time_rat"}
            assert got_k["pgas_tot"] is None and got_k["ener_tot"] > 0.0
