"""Closed loop on the embedded bestest_air: formulation, runner, artefacts and injected faults."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest

from cases.client import BoptestClient, BoptestConnectionError
from cases.emulators import make_emulator
from cases.server import BoptestServer
from qpmpc import ARXModel, MPCController, ProblemError, Status
from qpmpc.loop import (
    Weights,
    formulate,
    load_run,
    make_planner,
    plot_run,
    run_baseline,
    run_closed_loop,
)
from qpmpc.solution import Solution

CASE = "bestest_air"
Y = ("zon_reaTRooAir_y", "fcu_reaPCoo_y", "fcu_reaPFan_y", "fcu_reaPHea_y")
D = ("TDryBul", "HGloHor")
PERIOD = "peak_heat_day"


def _model() -> ARXModel:
    """A plausible (not fitted) ARX model: supply air warms the zone, heating power follows TSup·fan."""
    A = np.zeros((1, 4, 4))
    A[0, 0, 0] = 0.95
    B = np.zeros((1, 4, 2))
    B[0, 0] = [0.03, 1.0]  # TSup (K), fan (1)
    B[0, 3] = [150.0, 800.0]  # heating power (W)
    B[0, 2, 1] = 50.0  # fan power
    C = np.zeros((1, 4, 2))
    C[0, 0, 0] = 0.02
    e = np.array([-0.03 * 290.0 - 0.02 * 270 + 0.05 * 293.0, 0.0, 0.0, -150.0 * 293.0])
    return ARXModel(A, B, C, e)


@pytest.fixture(scope="module")
def form():
    return formulate(CASE, Y, None, D, horizon=6, electricity_price="dynamic")


def _controller(form, planner: str = "qp-clarabel") -> MPCController:
    return MPCController(make_planner(planner, form.problem(_model())), safe_input=form.u_min)


# ----------------------------------------------------------------------------- formulation
def test_formulation_costs_and_bounds_follow_the_forecast(form) -> None:
    N = form.horizon
    fc = {p: np.arange(N + 1, dtype=float) + 1.0 for p in form.forecast_points}
    fc["LowerSetp[1]"] = np.full(N + 1, 290.0)
    fc["UpperSetp[1]"] = np.full(N + 1, 297.0)
    data = form.step_data(np.array([[293.0, 100.0, 50.0, 2000.0]]), np.zeros((1, 2)), np.zeros((0, 2)), fc)
    np.testing.assert_allclose(data.y_past, [[293.0, 0.1, 0.05, 2.0]])
    k = 900.0 / 3.6e6
    pc = form.outputs.index("fcu_reaPCoo_y")
    assert form.price_points[form.power_indices.index(pc)] == "PriceElectricPowerDynamic"
    # powers enter the QP in kW: cost per kW is 1000x the cost per W
    assert form.output_scale[pc] == 1e-3 and form.output_scale[0] == 1.0
    np.testing.assert_allclose(data.c_y[:, pc], (np.arange(N) + 1.0) * k * 1e3)
    np.testing.assert_allclose(data.d_forecast[:, 0], np.arange(N) + 1.0)
    m = form.weights.comfort_margin_K
    np.testing.assert_allclose(data.y_lo[:, 0], 290.0 + m)
    np.testing.assert_allclose(data.y_hi[:, 0], 297.0 - m)
    floors = [j for j, s in enumerate(form.soft) if s.kind == "power_floor"]
    assert np.all(data.y_lo[:, floors] == 0) and np.all(np.isinf(data.y_hi[:, floors]))
    # the floor penalty beats what negative power would earn
    assert np.all(data.gamma[:, floors] > data.c_y.max())


def test_formulation_payloads(form) -> None:
    p = form.advance_payload([400.0, 0.5])
    assert p == {"fcu_oveTSup_u": 313.15, "fcu_oveTSup_activate": 1.0, "fcu_oveFan_u": 0.5, "fcu_oveFan_activate": 1.0}
    assert form.release_payload() == {"fcu_oveTSup_activate": 0.0, "fcu_oveFan_activate": 0.0}
    with pytest.raises(ProblemError, match="u: expected 2 finite"):
        form.advance_payload([np.nan, 0.0])


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"outputs": ("zon_reaTRooAir_y", "nope_y")}, r"outputs: .*unknown \['nope_y'\]"),
        ({"outputs": ("fcu_reaPHea_y",)}, r"outputs: expected every zone temperature.*zon_reaTRooAir_y"),
        ({"disturbances": ("TDryBul", "TDryBul")}, "disturbances: expected distinct"),
        ({"horizon": 0}, "horizon: expected a positive integer"),
        ({"electricity_price": "cheap"}, "electricity_price: expected one of"),
        ({"weights": Weights(comfort=2.0), "step_s": -1.0}, "step_s: expected a positive"),
        (
            {"fixed_inputs": {"fcu_oveFann_u": 0.4}},
            r"fixed_inputs: expected names of bestest_air's inputs, got unknown 'fcu_oveFann_u'",
        ),
        ({"fixed_inputs": {"fcu_oveFan_u": 0.4}}, r"fixed_inputs: 'fcu_oveFan_u' is also a planned input"),
        (
            {"inputs": ("fcu_oveTSup_u",), "fixed_inputs": {"fcu_oveFan_u": 2.0}},
            r"fixed_inputs: expected fcu_oveFan_u in \[0.0, 1.0\] \(1\), got 2.0",
        ),
    ],
)
def test_formulation_validates(kw: dict[str, Any], match: str) -> None:
    with pytest.raises(ProblemError, match=match):
        formulate(CASE, **kw)


def test_weights_validate() -> None:
    with pytest.raises(ProblemError, match="comfort: expected a non-negative"):
        Weights(comfort=-1.0)


def test_forecast_missing_point_is_named(form) -> None:
    with pytest.raises(ProblemError, match="forecast: expected point 'TDryBul'"):
        form.step_data(np.zeros((1, 4)), np.zeros((1, 2)), np.zeros((0, 2)), {})


# --------------------------------------------------------------------------------- runner
def test_fixed_inputs_are_sent_on_every_step_and_released_by_the_fallback() -> None:
    f = formulate(CASE, Y, ("fcu_oveTSup_u",), D, horizon=4, fixed_inputs={"fcu_oveFan_u": 0.4})
    assert f.fixed_inputs == (("fcu_oveFan_u", 0.4),)
    assert f.advance_payload([300.0]) == {"fcu_oveFan_u": 0.4, "fcu_oveFan_activate": 1.0,
                                          "fcu_oveTSup_u": 300.0, "fcu_oveTSup_activate": 1.0}
    assert f.release_payload() == {"fcu_oveTSup_activate": 0.0, "fcu_oveFan_activate": 0.0}
    m = _model()
    model = ARXModel(m.A, m.B[:, :, :1], m.C, m.e)  # TSup only; the fan is held
    emu = Faulty(make_emulator(CASE))
    ctl = MPCController(make_planner("qp-clarabel", f.problem(model)), safe_input=f.u_min)
    res = run_closed_loop(emu, f, ctl, time_period=PERIOD, steps=4)
    assert res.completed and res.fallbacks == 0
    assert all(p["fcu_oveFan_u"] == 0.4 and p["fcu_oveFan_activate"] == 1.0 for p in emu.payloads)


def test_baseline_run_reports_the_emulators_own_kpis(form) -> None:
    res = run_baseline(make_emulator(CASE), form, time_period=PERIOD, steps=8)
    emu = make_emulator(CASE)
    emu.set_step(900.0)
    emu.set_scenario({"time_period": PERIOD, "electricity_price": "dynamic"})
    for _ in range(8):
        emu.advance({})
    want = emu.get_kpis()
    assert {k: v for k, v in res.kpis.items() if k != "time_rat"} == {k: v for k, v in want.items() if k != "time_rat"}
    assert res.source == ["baseline"] * 8 and res.fallbacks == 0
    assert np.all(np.diff(res.time_s) == 900.0)


def test_mpc_run_artefacts_round_trip(form, tmp_path) -> None:
    res = run_closed_loop(make_emulator(CASE), form, _controller(form), time_period=PERIOD, steps=12, name="toy qp")
    assert res.completed and res.source == ["solution"] * 12 and res.fallbacks == 0
    assert res.y.shape == (13, 4) and res.u.shape == (12, 2) and res.lower.shape == (13, 1)
    assert np.all((res.u >= form.u_min - 1e-9) & (res.u <= form.u_max + 1e-9))
    assert np.all(res.solve_time_s > 0) and np.all(res.step_time_s >= res.solve_time_s)
    res.save(tmp_path / "run")
    back = load_run(tmp_path / "run")
    np.testing.assert_allclose(back.y, res.y)
    np.testing.assert_allclose(back.u, res.u)
    np.testing.assert_allclose(back.objective, res.objective)
    assert back.source == res.source and back.kpis == json.loads(json.dumps(res.kpis))
    png = plot_run([res, back], tmp_path / "control.png")
    assert png.stat().st_size > 10_000


def test_planner_names_are_checked(form) -> None:
    with pytest.raises(ProblemError, match="name: expected 'qp-<backend>'"):
        make_planner("adam", form.problem(_model()))


# ------------------------------------------------------------------------- injected faults
class FailingPlanner:
    """Wraps a planner; returns an error status at the given steps."""

    def __init__(self, inner: Any, fail: set[int]) -> None:
        self.inner, self.fail, self.problem, self.k = inner, fail, inner.problem, 0

    def solve(self, data):  # type: ignore[no-untyped-def]
        sol = self.inner.solve(data)
        self.k += 1
        if self.k - 1 in self.fail:
            nan = np.full_like(sol.u, np.nan)
            return Solution(Status.ERROR, math.nan, nan, np.full_like(sol.y, np.nan), sol.slack, 0, 0, 0, 0,
                            math.nan, math.nan, "injected", sol.z, sol.dual, "injected failure")
        return sol


class Faulty:
    """Emulator proxy injecting NaN measurements and lost connections at chosen calls."""

    def __init__(self, inner: Any, nan_at: set[int] = frozenset(), lose_forecast: set[int] = frozenset(),
                 lose_advance: dict[int, int] | None = None) -> None:
        self.inner, self.nan_at, self.lose_forecast = inner, nan_at, lose_forecast
        self.lose_advance = dict(lose_advance or {})
        self.n_adv = self.n_fc = 0
        self.payloads: list[dict[str, float]] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def get_forecast(self, *a: Any) -> Any:
        self.n_fc += 1
        if self.n_fc - 1 in self.lose_forecast:
            raise BoptestConnectionError("GET /forecast: connection lost (injected)", url="http://test/forecast")
        return self.inner.get_forecast(*a)

    def advance(self, u: Any = None) -> Any:
        k = self.n_adv
        if self.lose_advance.get(k, 0) > 0:
            self.lose_advance[k] -= 1
            raise BoptestConnectionError("POST /advance: connection lost (injected)", url="http://test/advance")
        self.n_adv += 1
        self.payloads.append(dict(u or {}))
        out = dict(self.inner.advance(u))
        if k in self.nan_at:
            out["zon_reaTRooAir_y"] = math.nan
        return out


def test_solver_failures_fall_back_to_the_shifted_plan_then_the_case_controller(form) -> None:
    ctl = _controller(form)
    ctl.solver = FailingPlanner(ctl.solver, fail={2, 3} | set(range(6, 6 + form.horizon + 2)))
    emu = Faulty(make_emulator(CASE))
    res = run_closed_loop(emu, form, ctl, time_period=PERIOD, steps=20, retry_wait_s=0.0)
    assert res.completed and res.steps == 20
    assert res.source[2:4] == ["shifted", "shifted"]
    assert res.source[6:6 + form.horizon - 1] == ["shifted"] * (form.horizon - 1)
    assert res.source[6 + form.horizon - 1:6 + form.horizon + 2] == ["safe"] * 3
    assert res.source[-1] == "solution"
    assert res.fallbacks == 2 + form.horizon + 2 == res.faults["solver_fallback"]
    # the safe default hands the inputs back to the case's own controller
    safe = [emu.payloads[t] for t, s in enumerate(res.source) if s == "safe"]
    assert all(p == form.release_payload() for p in safe)
    assert res.summary()["sources"] == {"solution": 20 - res.fallbacks, "shifted": form.horizon + 1, "safe": 3}


def test_nan_measurement_falls_back_and_the_history_recovers(form) -> None:
    emu = Faulty(make_emulator(CASE), nan_at={4})
    res = run_closed_loop(emu, form, _controller(form), time_period=PERIOD, steps=10)
    assert res.completed and res.faults["nan_measurement"] == 1
    assert res.source[5] == "shifted" and res.faults["data_fallback"] == 1
    assert res.source[6:] == ["solution"] * 4
    assert math.isnan(res.y[5, 0])


def test_lost_connections_are_retried_or_bridged(form) -> None:
    emu = Faulty(make_emulator(CASE), lose_forecast={3, 4, 5, 6, 7}, lose_advance={5: 2})
    res = run_closed_loop(emu, form, _controller(form), time_period=PERIOD, steps=10, retries=3, retry_wait_s=0.0)
    assert res.completed and res.steps == 10
    # forecast lost 5 times in a row at step 3: retried 3 times, then the previous forecast is shifted
    assert res.faults["forecast_connection_error"] == 5 and res.faults["forecast_reused"] == 1
    assert res.faults["advance_connection_error"] == 2
    assert np.all(np.diff(res.time_s) == 900.0)
    assert res.source == ["solution"] * 10


def test_a_permanently_lost_connection_ends_the_run_with_its_record(form) -> None:
    emu = Faulty(make_emulator(CASE), lose_advance={4: 100})
    res = run_closed_loop(emu, form, _controller(form), time_period=PERIOD, steps=10, retries=2, retry_wait_s=0.0)
    assert not res.completed and res.steps == 4
    assert "advance failed after 2 retries" in res.messages[-1]


def test_closed_loop_over_real_http_matches_embedded(form) -> None:
    local = run_closed_loop(make_emulator(CASE), form, _controller(form), time_period=PERIOD, steps=6)
    with BoptestServer(port=0, quiet=True) as srv, BoptestClient(srv.url, testcase=CASE) as client:
        remote = run_closed_loop(client, form, _controller(form), time_period=PERIOD, steps=6)
    np.testing.assert_allclose(remote.y, local.y, rtol=1e-12)
    np.testing.assert_allclose(remote.u, local.u, rtol=1e-9)
    for k, v in local.kpis.items():
        if k != "time_rat" and v is not None:  # time_rat is wall time
            assert remote.kpis[k] == pytest.approx(v, rel=1e-9)


def test_scaling_leaves_the_problem_unchanged(form) -> None:
    """The scaled QP's plan and objective equal those of the problem in physical units."""
    from qpmpc import MPCProblem, MPCSolver, SolverOptions, StepData

    emu = make_emulator(CASE)
    emu.set_step(900.0)
    state = emu.set_scenario({"time_period": PERIOD, "electricity_price": "dynamic"})["time_period"]
    fc = emu.get_forecast(list(form.forecast_points), form.forecast_horizon_s, 900.0)
    y = np.array([[state[n] for n in Y]])
    data = form.step_data(y, np.array([[293.0, 0.2]]), np.zeros((0, 2)), fc)
    opts = SolverOptions(eps_abs=1e-9, eps_rel=1e-9)
    scaled = MPCSolver(form.problem(_model()), "clarabel", options=opts).solve(data)
    s = form.output_scale
    pb = form.problem(_model())
    phys_pb = MPCProblem(_model(), pb.horizon, pb.soft_outputs, R=pb.R, gamma=pb.gamma, rho=pb.rho,
                         u_min=pb.u_min, u_max=pb.u_max, y_lo=pb.y_lo, y_hi=pb.y_hi)
    soft_s = s[list(pb.soft_outputs)]
    phys = MPCSolver(phys_pb, "clarabel", options=opts).solve(
        StepData(y, data.u_past, data.d_forecast, data.d_past, c_y=data.c_y * s, y_lo=data.y_lo / soft_s,
                 y_hi=data.y_hi / soft_s, gamma=data.gamma * soft_s))
    np.testing.assert_allclose(scaled.u, phys.u, atol=1e-5)
    np.testing.assert_allclose(scaled.y / s, phys.y, rtol=1e-6, atol=1e-3)
    assert scaled.objective == pytest.approx(phys.objective, rel=1e-4, abs=1e-10)


def test_comfort_offset_shifts_the_band_the_model_must_respect(form) -> None:
    N = form.horizon
    fc = {p: np.ones(N + 1) for p in form.forecast_points}
    fc["LowerSetp[1]"] = np.full(N + 1, 290.0)
    fc["UpperSetp[1]"] = np.full(N + 1, 297.0)
    args = (np.array([[293.0, 0.0, 0.0, 0.0]]), np.zeros((1, 2)), np.zeros((0, 2)), fc)
    plain = form.step_data(*args)
    shifted = form.step_data(*args, comfort_offset=[0.7])
    np.testing.assert_allclose(shifted.y_lo[:, 0], plain.y_lo[:, 0] + 0.7)
    np.testing.assert_allclose(shifted.y_hi[:, 0], plain.y_hi[:, 0] + 0.7)
    np.testing.assert_allclose(shifted.y_lo[:, 1:], plain.y_lo[:, 1:])
    with pytest.raises(ProblemError, match="comfort_offset: expected 1 finite"):
        form.step_data(*args, comfort_offset=[0.1, 0.2])


def test_offset_free_run(form) -> None:
    res = run_closed_loop(make_emulator(CASE), form, _controller(form), time_period=PERIOD, steps=6, offset_gain=0.5)
    assert res.completed and res.source == ["solution"] * 6
    with pytest.raises(ProblemError, match="offset_gain: expected a number in"):
        run_closed_loop(make_emulator(CASE), form, _controller(form), time_period=PERIOD, steps=2, offset_gain=2.0)


def test_a_planner_that_raises_is_one_bad_step(form) -> None:
    class Crashing:
        def __init__(self, inner: Any) -> None:
            self.inner, self.problem, self.k = inner, inner.problem, 0

        def solve(self, data):  # type: ignore[no-untyped-def]
            self.k += 1
            if self.k == 3:
                raise RuntimeError("solver library crashed (injected)")
            return self.inner.solve(data)

    ctl = _controller(form)
    ctl.solver = Crashing(ctl.solver)
    res = run_closed_loop(make_emulator(CASE), form, ctl, time_period=PERIOD, steps=6)
    assert res.completed and res.source[2] == "shifted" and res.source[3:] == ["solution"] * 3
    assert any("planner raised RuntimeError: solver library crashed" in m for m in res.messages)


def test_run_from_a_start_time(form) -> None:
    res = run_closed_loop(
        make_emulator(CASE), form, _controller(form), start_time_s=10 * 86400.0, warmup_s=3600.0, steps=3
    )
    assert res.completed and res.time_s[0] == 10 * 86400.0 and res.steps == 3
    assert res.scenario["start_time_s"] == 10 * 86400.0
    with pytest.raises(ProblemError, match="steps: expected a number of steps"):
        run_closed_loop(make_emulator(CASE), form, _controller(form), start_time_s=0.0, warmup_s=0.0)
    with pytest.raises(ProblemError, match="start_time_s: expected a start time"):
        run_closed_loop(make_emulator(CASE), form, _controller(form), steps=2)


def test_loop_sqp_settings_are_made_in_one_place() -> None:
    from qpmpc.loop.planners import LOOP_SQP, loop_sqp

    assert loop_sqp() == LOOP_SQP
    tr = loop_sqp(0.05, max_iter=2)
    assert (tr.max_iter, tr.trust_radius, tr.trust_relative, tr.trust_adapt) == (2, 0.05, True, True)
    assert tr.tol_decrease == LOOP_SQP.tol_decrease
    with pytest.raises(ProblemError):
        loop_sqp(-0.1)


# ---------------------------------------------------------------------- clock disturbances
DC = ("TDryBul", "tod_sin", "HGloHor", "tod_cos")  # clock columns between forecast points
CLOCK_COLS = [1, 3]


def _clock(t: Any) -> np.ndarray:
    """The documented formula: sin/cos(2π (t mod 86400) / 86400)."""
    phase = 2.0 * np.pi * (np.asarray(t, dtype=float) % 86400.0) / 86400.0
    return np.column_stack([np.sin(phase), np.cos(phase)])


def _clock_model() -> ARXModel:
    """:func:`_model` with lag-3 disturbances and the zone warmed a little by day (``tod_sin``)."""
    m = _model()
    C = np.zeros((3, 4, 4))
    C[0, 0, 0] = 0.02
    C[0, 0, 1] = 0.01
    return ARXModel(m.A, m.B, C, m.e)


@pytest.fixture(scope="module")
def clock_form():
    return formulate(CASE, Y, None, DC, horizon=6, electricity_price="dynamic")


class Recording:
    """Wraps a planner and keeps every step's data."""

    def __init__(self, inner: Any) -> None:
        self.inner, self.problem, self.data = inner, inner.problem, []

    def solve(self, data):  # type: ignore[no-untyped-def]
        self.data.append(data)
        return self.inner.solve(data)


def test_clock_disturbances_are_derived_from_the_forecast_times(clock_form) -> None:
    f = clock_form
    N = f.horizon
    assert f.clock_disturbances == ("tod_sin", "tod_cos") and f.disturbances == DC
    assert "tod_sin" not in f.forecast_points and "tod_cos" not in f.forecast_points and "TDryBul" in f.forecast_points
    fc = {p: np.arange(N + 1, dtype=float) + 1.0 for p in f.forecast_points}
    fc["LowerSetp[1]"], fc["UpperSetp[1]"] = np.full(N + 1, 290.0), np.full(N + 1, 297.0)
    fc["time"] = 341 * 86400.0 + 5.5 * 3600.0 + 900.0 * np.arange(N + 1)  # 05:30, 05:45, 06:00, ...
    data = f.step_data(np.array([[293.0, 100.0, 50.0, 2000.0]]), np.zeros((1, 2)), np.zeros((1, 4)), fc)
    np.testing.assert_allclose(data.d_forecast[:, CLOCK_COLS], _clock(fc["time"][:N]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(data.d_forecast[2, CLOCK_COLS], [1.0, 0.0], atol=1e-12)  # 06:00
    np.testing.assert_array_equal(data.d_forecast[:, [0, 2]], np.column_stack([fc["TDryBul"][:N], fc["HGloHor"][:N]]))
    np.testing.assert_array_equal(f.disturbance_forecast(fc), data.d_forecast)
    np.testing.assert_array_equal(f.disturbance_forecast(fc, steps=1), data.d_forecast[:1])
    no_time = {k: v for k, v in fc.items() if k != "time"}
    with pytest.raises(ProblemError, match=r"forecast: expected point 'time' \(the start times the clock disturbances "
                                           r"\['tod_sin', 'tod_cos'\] are derived from\)"):
        f.step_data(np.zeros((1, 4)), np.zeros((1, 2)), np.zeros((1, 4)), no_time)
    with pytest.raises(ProblemError, match=r"forecast\['time'\]: expected at least 7 values"):
        f.step_data(np.zeros((1, 4)), np.zeros((1, 2)), np.zeros((1, 4)), {**fc, "time": fc["time"][:3]})


def test_unknown_disturbance_names_are_named() -> None:
    with pytest.raises(
        ProblemError,
        match=r"disturbances: expected names of bestest_air's forecast points or clock signals "
        r"\['tod_sin', 'tod_cos'\], got unknown \['tod_tan'\]",
    ):
        formulate(CASE, Y, None, ("TDryBul", "tod_tan"))
    with pytest.raises(ProblemError, match="disturbances: expected distinct"):
        formulate(CASE, Y, None, ("tod_sin", "tod_sin"))


class _NoTime:
    """Emulator proxy whose forecasts lack BOPTEST's ``time`` entry."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def get_forecast(self, *a: Any) -> Any:
        return {k: v for k, v in self.inner.get_forecast(*a).items() if k != "time"}


class _BadTime(_NoTime):
    """Emulator proxy whose third forecast has a non-finite ``time`` entry."""

    calls = 0

    def get_forecast(self, *a: Any) -> Any:
        fc = dict(self.inner.get_forecast(*a))
        self.calls += 1
        if self.calls == 3:
            fc["time"] = [math.nan] * len(fc["time"])
        return fc


def test_a_forecast_without_valid_times_makes_a_clock_model_fall_back_not_crash(clock_form) -> None:
    f = clock_form
    ctl = MPCController(make_planner("qp-clarabel", f.problem(_clock_model())), safe_input=f.u_min)
    res = run_closed_loop(_BadTime(make_emulator(CASE)), f, ctl, time_period=PERIOD, steps=5)
    assert res.completed
    assert res.faults["invalid_forecast"] == 1
    assert res.source[2] != "solution" and res.source.count("solution") == 4


@pytest.mark.parametrize("proxy", ["faulty", "no_time"])
def test_closed_loop_feeds_the_clock_of_each_horizon(clock_form, proxy: str) -> None:
    f = clock_form
    rec = Recording(make_planner("qp-clarabel", f.problem(_clock_model())))
    ctl = MPCController(rec, safe_input=f.u_min)
    if proxy == "faulty":  # the forecasts of steps 3 and 4 are lost and bridged by the previous one, shifted
        emu: Any = Faulty(make_emulator(CASE), lose_forecast=set(range(3, 11)))
    else:
        emu = _NoTime(make_emulator(CASE))
    res = run_closed_loop(emu, f, ctl, time_period=PERIOD, steps=8, retries=3, retry_wait_s=0.0)
    assert res.completed and res.source == ["solution"] * 8
    assert res.faults["forecast_reused"] == (2 if proxy == "faulty" else 0)
    assert len(rec.data) == 8
    N = f.horizon
    for k, data in enumerate(rec.data):
        starts = res.time_s[k] + f.step_s * np.arange(N)  # start times of the horizon's steps
        np.testing.assert_allclose(np.asarray(data.d_forecast)[:, CLOCK_COLS], _clock(starts), rtol=0, atol=1e-12)
        # the lag history: the previous steps' clock, exact from the first step on (rows oldest first)
        d_past = np.asarray(data.d_past)
        assert d_past.shape[0] == 2
        past = res.time_s[k] - f.step_s * np.arange(d_past.shape[0], 0, -1)
        np.testing.assert_allclose(d_past[:, CLOCK_COLS], _clock(past), atol=1e-12)
    # the weather columns are the emulator's forecast
    ref = make_emulator(CASE)
    ref.set_step(900.0)
    ref.set_scenario({"time_period": PERIOD, "electricity_price": "dynamic"})
    fc = ref.get_forecast(["TDryBul", "HGloHor"], f.forecast_horizon_s, 900.0)
    np.testing.assert_allclose(np.asarray(rec.data[0].d_forecast)[:, [0, 2]],
                               np.column_stack([fc["TDryBul"][:N], fc["HGloHor"][:N]]))


def test_history_keeps_no_unknown_disturbances_after_a_bad_first_forecast() -> None:
    """A first step without a valid forecast (NaN disturbance) leaves the disturbance lags empty,
    so the next step stands in its own forecast for them instead of NaN."""
    from qpmpc.loop.runner import _History

    h = _History(1, 1, 3, np.zeros(1), np.zeros(1), 2)
    h.push_ud(np.zeros(1), np.full(2, np.nan), 0.0)
    d_next = np.array([1.0, 2.0])
    _, _, d = h.arrays(np.zeros(1), d_next, 3, 900.0)
    assert np.array_equal(d, np.tile(d_next, (2, 1)))
    h.push_ud(np.zeros(1), d_next, 900.0)
    assert np.array_equal(np.array(h.d), np.tile(d_next, (2, 1)))
