"""Physical behaviour of the embedded emulators under any admissible input (not only the baseline).

Contracts: with random admissible inputs every output stays finite and every power and flow is
non-negative; the heat an emulator reports delivering to its zones is the change of the heat stored
in its thermal network (the difference of two runs that differ only in the delivered heat, over
one or a few samples, where the envelope losses of the two runs hardly differ); each input moves
the quantity it acts on in the physical direction.
"""

from __future__ import annotations

import numpy as np
import pytest

from cases.boundary import BoundaryData
from cases.emulators.bestest_air import BestestAirPhysics
from cases.emulators.multizone_office_simple_air import MultizonePhysics
from cases.specs import get_spec

BESTEST = "bestest_air"
MZ = "multizone_office_simple_air"
JAN = 10 * 86400.0 + 9 * 3600.0      # 10 January, 09:00
JUL = 190 * 86400.0 + 13 * 3600.0    # 9 July, 13:00
RHO, CP = 1.2, 1006.0
ZONES = ("Cor", "Eas", "Nor", "Sou", "Wes")


@pytest.fixture(scope="module")
def boundaries() -> dict[str, BoundaryData]:
    return {c: BoundaryData.for_case(c) for c in (BESTEST, MZ)}


def _physics(case: str):
    return BestestAirPhysics() if case == BESTEST else MultizonePhysics()


def _warm(case: str, bd: BoundaryData, t: float):
    """Physics after 2 h of baseline control ending at ``t``."""
    ph = _physics(case)
    ph.reset(t - 7200.0, bd)
    ph.simulate(t - 7200.0, t, {}, bd)
    return ph


@pytest.mark.parametrize("case", [BESTEST, MZ])
@pytest.mark.parametrize("t0", [JAN, JUL])
def test_random_admissible_inputs_keep_outputs_finite_and_powers_non_negative(case, t0, boundaries):
    bd = boundaries[case]
    spec = get_spec(case)
    rng = np.random.default_rng(20)
    ph = _warm(case, bd, t0)
    names = list(spec.inputs)
    t = t0
    for _ in range(24):
        chosen = [n for n in names if rng.random() < 0.6]
        ov = {n: float(rng.uniform(spec.inputs[n].minimum, spec.inputs[n].maximum)) for n in chosen}
        out = ph.simulate(t, t + 900.0, ov, bd)
        t += 900.0
        for k, v in out.items():
            assert np.all(np.isfinite(v)), f"{k} not finite under {ov}"
            if "reaP" in k or "Flo" in k or "V_flow" in k:
                assert np.all(v >= -1e-9), f"{k} negative ({v.min()}) under {ov}"
            if "TZon" in k or "TRooAir" in k:
                assert np.all((v > 250.0) & (v < 340.0)), f"{k} out of range under {ov}"
            if "CO2" in k:
                assert np.all(v > 390.0), f"{k} below the outdoor level under {ov}"


def _stored_heat(ph) -> float:
    caps = ph.model.capacities_j_k
    return float(caps @ ph.state.x[:caps.size])


def test_bestest_delivered_heat_is_the_stored_heat_change(boundaries):
    bd = boundaries[BESTEST]
    runs = []
    for fan in (0.0, 0.8):
        ph = _warm(BESTEST, bd, JAN)
        ta0 = float(ph.simulate(JAN, JAN + 30.0, {}, bd)["zon_reaTRooAir_y"][-1])
        e0 = _stored_heat(ph)
        out = ph.simulate(JAN + 30.0, JAN + 60.0, {"fcu_oveFan_u": fan, "fcu_oveTSup_u": 308.15}, bd)
        # the unit's heat over the sample: m c_p (T_sup - T_a), T_a the mean over the sample
        ta = 0.5 * (ta0 + out["zon_reaTRooAir_y"][0])
        q = out["fcu_reaFloSup_y"][0] * CP * (out["fcu_oveTSup_u"][0] - ta)
        runs.append((_stored_heat(ph) - e0, q * 30.0))
    d_stored = runs[1][0] - runs[0][0]
    d_delivered = runs[1][1] - runs[0][1]
    assert d_delivered > 1e5
    assert d_stored == pytest.approx(d_delivered, rel=0.02)


def _mz_fixed(reheat: float) -> dict[str, float]:
    ov = {"hvac_oveAhu_yFan_u": 0.6, "hvac_oveAhu_yOA_u": 0.3, "hvac_oveAhu_yRet_u": 0.7,
          "hvac_oveAhu_yHea_u": 0.3, "hvac_oveAhu_yCoo_u": 0.0}
    for z in ZONES:
        ov[f"hvac_oveZonAct{z}_yDam_u"] = 0.5
        ov[f"hvac_oveZonAct{z}_yReaHea_u"] = reheat
    return ov


def test_multizone_delivered_heat_is_the_stored_heat_change(boundaries):
    bd = boundaries[MZ]
    runs = []
    for reheat in (0.0, 1.0):
        ph = _warm(MZ, bd, JAN)
        # the reheat lags its valve: hold the valve for 15 min, then balance over the next 5 min
        ph.simulate(JAN, JAN + 900.0, _mz_fixed(reheat), bd)
        prev = ph.simulate(JAN + 900.0, JAN + 930.0, _mz_fixed(reheat), bd)
        e0 = _stored_heat(ph)
        out = ph.simulate(JAN + 930.0, JAN + 1230.0, _mz_fixed(reheat), bd)
        # heat of the boxes over each sample, from the outputs at its start
        q = 0.0
        for z in ZONES:
            v = np.concatenate([prev[f"hvac_reaZon{z}_V_flow_y"], out[f"hvac_reaZon{z}_V_flow_y"][:-1]])
            td = np.concatenate([prev[f"hvac_reaZon{z}_TSup_y"], out[f"hvac_reaZon{z}_TSup_y"][:-1]])
            ta = np.concatenate([prev[f"hvac_reaZon{z}_TZon_y"], out[f"hvac_reaZon{z}_TZon_y"][:-1]])
            q += float(np.sum(RHO * CP * v * (td - ta)) * 30.0)
        runs.append((_stored_heat(ph) - e0, q))
    d_stored = runs[1][0] - runs[0][0]
    d_delivered = runs[1][1] - runs[0][1]
    assert d_delivered > 1e7
    assert d_stored == pytest.approx(d_delivered, rel=0.03)


# (case, start, fixed overrides, input, low, high, measurement, expected sign of the change)
#: the AHU held open-loop (else the baseline supply loop answers a heating input with cooling)
_MZ_AHU = {"hvac_oveAhu_yFan_u": 0.6, "hvac_oveAhu_yOA_u": 0.3, "hvac_oveAhu_yRet_u": 0.7,
           "hvac_oveAhu_yHea_u": 0.0, "hvac_oveAhu_yCoo_u": 0.0,
           "hvac_oveAhu_yPumHea_u": 1.0, "hvac_oveAhu_yPumCoo_u": 1.0}
SIGNS = [
    (BESTEST, JAN, {"fcu_oveTSup_u": 308.15}, "fcu_oveFan_u", 0.1, 0.9, "zon_reaTRooAir_y", 1),
    (BESTEST, JAN, {"fcu_oveTSup_u": 308.15}, "fcu_oveFan_u", 0.1, 0.9, "fcu_reaPFan_y", 1),
    (BESTEST, JAN, {"fcu_oveFan_u": 0.5}, "fcu_oveTSup_u", 290.0, 310.0, "zon_reaTRooAir_y", 1),
    (BESTEST, JUL, {"fcu_oveFan_u": 0.5}, "fcu_oveTSup_u", 285.0, 295.0, "fcu_reaPCoo_y", -1),
    (BESTEST, JAN, {}, "con_oveTSetHea_u", 288.15, 296.15, "zon_reaTRooAir_y", 1),
    (BESTEST, JUL, {}, "con_oveTSetCoo_u", 296.15, 302.15, "zon_reaTRooAir_y", 1),
    (MZ, JAN, {**_MZ_AHU, "hvac_oveAhu_yHea_u": 0.5}, "hvac_oveZonActCor_yReaHea_u", 0.0, 1.0,
     "hvac_reaZonCor_TZon_y", 1),
    (MZ, JAN, {**_MZ_AHU, "hvac_oveAhu_yHea_u": 0.5}, "hvac_oveZonActCor_yReaHea_u", 0.0, 1.0,
     "heaPum_reaPHeaPum_y", 1),
    (MZ, JAN, _MZ_AHU, "hvac_oveAhu_yHea_u", 0.0, 1.0, "hvac_reaAhu_TSup_y", 1),
    (MZ, JUL, {**_MZ_AHU, "hvac_oveAhu_yOA_u": 1.0, "hvac_oveAhu_yRet_u": 0.0}, "hvac_oveAhu_yCoo_u",
     0.0, 1.0, "hvac_reaAhu_TSup_y", -1),
    (MZ, JUL, {**_MZ_AHU, "hvac_oveAhu_yOA_u": 1.0, "hvac_oveAhu_yRet_u": 0.0}, "hvac_oveAhu_yCoo_u",
     0.0, 1.0, "chi_reaPChi_y", 1),
    (MZ, JAN, {}, "hvac_oveAhu_yFan_u", 0.3, 0.9, "hvac_reaAhu_V_flow_sup_y", 1),
    (MZ, JAN, {}, "hvac_oveAhu_yFan_u", 0.3, 0.9, "hvac_reaAhu_PFanSup_y", 1),
    (MZ, JAN, {"hvac_oveAhu_yFan_u": 0.6}, "hvac_oveZonActNor_yDam_u", 0.2, 0.9,
     "hvac_reaZonNor_V_flow_y", 1),
    (MZ, JAN, {"hvac_oveAhu_yRet_u": 1.0}, "hvac_oveAhu_yOA_u", 0.1, 0.9, "hvac_reaAhu_TMix_y", -1),
    (MZ, JAN, {"hvac_oveAhu_yOA_u": 0.5}, "hvac_oveAhu_yRet_u", 0.1, 0.9, "hvac_reaAhu_TMix_y", 1),
    (MZ, JAN, {}, "hvac_oveAhu_dpSet_u", 100.0, 400.0, "hvac_reaAhu_dp_sup_y", 1),
    (MZ, JAN, {}, "hvac_oveAhu_TSupSet_u", 285.15, 300.15, "hvac_reaAhu_TSup_y", 1),
    (MZ, JAN, {}, "hvac_oveZonSupSou_TZonHeaSet_u", 290.15, 295.15, "hvac_reaZonSou_TZon_y", 1),
    (MZ, JUL, {}, "hvac_oveZonSupWes_TZonCooSet_u", 292.15, 298.15, "hvac_reaZonWes_TZon_y", 1),
    (MZ, JAN, {**_MZ_AHU, "hvac_oveAhu_yHea_u": 1.0}, "hvac_oveAhu_yPumHea_u", 0.0, 1.0,
     "hvac_reaAhu_TSup_y", 1),
]


@pytest.mark.parametrize(("case", "t0", "fixed", "name", "low", "high", "meas", "sign"), SIGNS,
                         ids=[f"{s[0][:4]}-{s[3]}-{s[6]}" for s in SIGNS])
def test_each_input_moves_its_quantity_in_the_physical_direction(case, t0, fixed, name, low, high,
                                                                  meas, sign, boundaries):
    bd = boundaries[case]
    ends = []
    for value in (low, high):
        ph = _warm(case, bd, t0)
        out = ph.simulate(t0, t0 + 1800.0, {**fixed, name: value}, bd)
        ends.append(float(np.mean(out[meas][-10:])))
    change = ends[1] - ends[0]
    assert sign * change > 0.0, f"{name} {low} -> {high}: {meas} {ends[0]} -> {ends[1]}"
