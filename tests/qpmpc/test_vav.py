"""The multizone VAV actuator map (qpmpc.vav), its formulation and the multizone default controller."""

from __future__ import annotations

import numpy as np
import pytest

from qpmpc.errors import ProblemError
from qpmpc.vav import ZONES, VAVMap, fit_capacities, fit_zone_arx

CASE = "multizone_office_simple_air"
N = len(ZONES)
NIGHT = 40 * 86400.0 + 3 * 3600.0  # 03:00, outside occupancy
NOON = 40 * 86400.0 + 12 * 3600.0
LO, HI = np.full(N, 293.15), np.full(N, 297.15)


@pytest.fixture(scope="module")
def data():
    from surrogates.control_data_mz import generate_vav_dataset

    return generate_vav_dataset(n_trajectories=5, n_steps=64, seed=3, warmup_s=3600.0)


def _set_points(out):
    th = np.array([out[f"hvac_oveZonSup{z}_TZonHeaSet_u"] for z in ZONES])
    tc = np.array([out[f"hvac_oveZonSup{z}_TZonCooSet_u"] for z in ZONES])
    return th, tc


def test_names_and_cost_are_physical():
    m = VAVMap()
    assert len(m.input_names) == 2 * N and m.zone_outputs[0] == "hvac_reaZonCor_TZon_y"
    c = m.input_cost([NOON, NIGHT], [273.15, 273.15], [0.1, 0.1], 900.0)
    # occupied: price x hours / COP, the fan runs anyway; at night the fan's share is added
    assert c[0, 0] == pytest.approx(0.1 * 0.25 / float(m.hp_cop(273.15)))
    assert c[1, 0] > c[0, 0]
    assert (c[:, :N] > 0).all() and (c[:, N:] > 0).all()
    # outdoor air well below the zones: pre-cooling is priced at the coil's share only
    warm, cold = m.input_cost([NIGHT, NIGHT], [296.15, 283.15], [0.1, 0.1], 900.0)[:, N]
    assert cold < warm
    with pytest.raises(ProblemError, match="fan_speed"):
        VAVMap(fan_speed=1.5)
    with pytest.raises(ProblemError, match="heat_capacity_kw"):
        VAVMap(heat_capacity_kw=(1.0, 2.0))


@pytest.mark.parametrize("seed", range(5))
def test_never_heats_and_cools_a_zone_at_once(seed):
    """Set points keep the dead band for any plan; one AHU mode at a time outside occupancy."""
    m = VAVMap()
    rng = np.random.default_rng(seed)
    for t_s in (NOON, NIGHT):
        u = rng.uniform(0.0, 10.0, 2 * N) * (rng.uniform(size=2 * N) < 0.6)
        tp = rng.uniform(290.0, 300.0, N)
        out = m.payload(u, t_s, tp, LO, HI)
        if out.get("hvac_oveZonSupCor_TZonHeaSet_activate", 0.0) == 1.0:
            th, tc = _set_points(out)
            assert (tc - th >= m.dead_band_K - 1e-9).all()
        if out.get("hvac_oveAhu_TSupSet_activate") == 1.0:
            assert out["hvac_oveAhu_TSupSet_u"] in (m.t_sup_heat, m.t_sup_cool)
        # every signal of the map is in every payload (BOPTEST keeps an override until released)
        assert all(n[:-2] + "_activate" in out for n in m.case_inputs)


def test_occupied_set_points_follow_the_plan_inside_the_band():
    m = VAVMap(heat_margin_K=0.1, cool_margin_K=0.1)
    u = np.zeros(2 * N)
    u[0] = 5.0  # heat the core only
    out = m.payload(u, NOON, np.full(N, 294.0), LO, HI)
    th, tc = _set_points(out)
    assert th[0] == pytest.approx(294.0) and th[1:] == pytest.approx(LO[1:] + 0.1)
    assert tc == pytest.approx(HI - 0.1)
    assert out["hvac_oveAhu_yFan_activate"] == 0.0  # the baseline's fan schedule in occupancy
    # nothing planned at night: every override released
    assert all(v == 0.0 for v in m.payload(np.zeros(2 * N), NIGHT, LO, LO - 8, HI + 6).values())


def test_co2_soft_bound_opens_the_damper():
    m = VAVMap(co2_margin_ppm=100.0, co2_damper_min=0.3)
    meas = {f"hvac_reaZon{z}_CO2Zon_y": 500.0 for z in ZONES}
    meas["hvac_reaZonEas_CO2Zon_y"] = m.co2_limit_ppm - 50.0
    out = m.payload(np.zeros(2 * N), NOON, LO + 0.5, LO, HI, measurements=meas)
    assert out["hvac_oveZonActEas_yDam_activate"] == 1.0
    assert out["hvac_oveZonActEas_yDam_u"] == pytest.approx(0.3 + 0.7 * 0.5)
    assert out["hvac_oveZonActCor_yDam_activate"] == 0.0


def test_preheat_on_the_emulator_delivers_heat_and_no_cooling():
    """One step of the inverse map on the emulator: the planned heating is delivered, towards the plan."""
    from cases.emulators import make_emulator

    m = VAVMap()
    emu = make_emulator(CASE)
    emu.set_step(900.0)
    state = emu.initialize(NIGHT, 3600.0)
    tz = np.array([state[o] for o in m.zone_outputs])
    u = np.zeros(2 * N)
    u[:N] = 5.0
    state = emu.advance(m.payload(u, float(state["time"]), tz + 1.0, LO - 8.0, HI + 6.0))
    q = m.delivered_kw(state)
    t1 = np.array([state[o] for o in m.zone_outputs])
    assert (q[:N] > 0.5).all() and (q[N:] == 0.0).all()
    assert (t1 > tz).all()
    # released: the baseline's off mode delivers nothing
    state = emu.advance(m.release_payload())
    state = emu.advance(m.release_payload())
    assert np.nan_to_num(m.delivered_kw(state)).sum() < 0.5


def test_zone_arx_predicts_held_out_data(data):
    """The fitted MIMO ARX's one-step error on the held-out trajectory is below 0.5 K (mean absolute)."""
    model = fit_zone_arx(data, lags=(3, 3, 2))
    k = data.split.index("val")
    Y, U, D = (np.asarray(a[k]) for a in (data.y, data.u, data.d))
    dists = VAVMap().disturbances
    D = D[:, [data.disturbance_names.index(n) for n in dists]]
    err = []
    for t in range(2, U.shape[0]):
        y = (sum(model.A[i] @ Y[t - i] for i in range(3)) + sum(model.B[i] @ U[t - i] for i in range(3))
             + sum(model.C[i] @ D[t - i] for i in range(2)) + model.e)
        err.append(y - Y[t + 1])
    mae = np.abs(np.array(err)).mean(axis=0)
    assert mae.shape == (N,) and (mae < 0.5).all(), mae
    # heating raises and cooling lowers each zone's temperature
    for z in range(N):
        assert model.B[0, z, z] > 0 and model.B[0, z, N + z] < 0
    with pytest.raises(ProblemError, match="lags"):
        fit_zone_arx(data, lags=(0, 1, 1))


def test_capacities_come_from_the_data(data):
    m = fit_capacities(data)
    assert all(c > 0 for c in m.heat_capacity_kw + m.preheat_capacity_kw)
    assert m.heat_capacity_kw[0] > m.heat_capacity_kw[1]  # the core is the largest zone


def test_qp_never_plans_heating_and_cooling_of_one_zone(data):
    from cases.emulators import make_emulator
    from qpmpc.loop.formulation import Weights, formulate

    m = fit_capacities(data)
    model = fit_zone_arx(data, lags=(2, 2, 1))
    f = formulate(CASE, m.zone_outputs, None, m.disturbances, horizon=8, electricity_price="dynamic",
                  weights=Weights(comfort_margin_K=0.05), actuator=m)
    assert f.inputs == m.input_names and not f.power_indices
    with pytest.raises(ProblemError, match="inputs"):
        formulate(CASE, m.zone_outputs, ("a",), m.disturbances, actuator=m)
    emu = make_emulator(CASE)
    emu.set_step(900.0)
    state = emu.initialize(40 * 86400.0 + 5 * 3600.0, 3600.0)
    fc = emu.get_forecast(list(f.forecast_points), f.forecast_horizon_s, 900.0)
    y = np.array([state[o] for o in m.zone_outputs])
    d0 = f.disturbance_forecast(fc, steps=1)[0]
    data_step = f.step_data(np.tile(y, (2, 1)), np.zeros((1, 2 * N)), np.zeros((0, len(d0))), fc)
    from qpmpc.loop.planners import make_planner

    sol = make_planner("qp-clarabel", f.problem(model)).solve(data_step)
    u = np.asarray(sol.u)
    assert np.minimum(u[:, :N], u[:, N:]).max() < 1e-4
    assert (u <= np.asarray(data_step.u_max) + 1e-6).all()


def test_multizone_default_runs_a_day_without_fallbacks(data):
    from cases.emulators import make_emulator
    from qpmpc.loop.defaults import MULTIZONE_CONFIG, build_default
    from qpmpc.loop.runner import run_closed_loop

    built = build_default(data, electricity_price="dynamic", config=MULTIZONE_CONFIG)
    res = run_closed_loop(make_emulator(CASE), built.formulation, built.controller, start_time_s=40 * 86400.0,
                          warmup_s=3600.0, steps=96, estimator=built.estimator)
    s = res.summary()
    assert s["steps"] == 96 and s["fallbacks"] == 0
    assert np.isfinite(res.kpis["cost_tot"]) and np.isfinite(res.kpis["tdis_tot"])


def test_vav_map_is_an_actuator_map():
    from qpmpc.fancoil import FanCoil
    from qpmpc.loop.formulation import ActuatorMap, formulate

    assert isinstance(VAVMap(), ActuatorMap)
    with pytest.raises(ProblemError, match="actuator"):
        formulate(CASE, actuator=FanCoil())


def test_monotone_fit_keeps_non_negative_power_lags(data):
    model = fit_zone_arx(data, lags=(3, 3, 2), monotone=True)
    for z in range(N):
        assert (model.B[:, z, z] >= 0).all() and model.B[0, z, z] > 0
        assert np.allclose(model.B[:, z, N + z], -model.B[:, z, z])


def test_doctests():
    import doctest

    import qpmpc.vav

    result = doctest.testmod(qpmpc.vav)
    assert result.attempted > 0 and result.failed == 0
