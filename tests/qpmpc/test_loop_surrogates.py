"""Closed loop with trained surrogates: every planner of every model kind, the side-by-side
comparison, the benchmark tables and ``qpmpc run`` (tiny data and networks).

The surrogates reach the closed loop as planning models (``surrogates.pipeline.planning_model``),
the composition the command line does."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

from cases.emulators import make_emulator  # noqa: E402
from qpmpc.cli.closed_loop import Settings, tables  # noqa: E402
from qpmpc.controller import MPCController  # noqa: E402
from qpmpc.loop import run_closed_loop  # noqa: E402
from qpmpc.loop.benchmark import DEFAULT_PLANNER, PLANNERS, SideBySide, run_case, speedup_min  # noqa: E402
from qpmpc.loop.pipeline import PlanningModel, build_controller, formulation_for  # noqa: E402
from qpmpc.loop.planners import loop_sqp  # noqa: E402
from qpmpc.sqp import SQPOptions  # noqa: E402
from surrogates import (  # noqa: E402
    GenerationConfig,
    Surrogate,
    SurrogateConfig,
    TrainConfig,
    generate_dataset,
)
from surrogates.pipeline import fixed_inputs_of, planning_model, predictor_for  # noqa: E402

CASE = "bestest_air"
PERIOD = "peak_heat_day"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):  # type: ignore[no-untyped-def]
    from concurrent.futures import ThreadPoolExecutor

    cfg = GenerationConfig(CASE, n_trajectories=4, n_steps=80, step_s=900.0, warmup_s=0.0, hold_steps=(1, 3),
                           fractions=(0.5, 0.25))
    with ThreadPoolExecutor(1) as ex:
        return generate_dataset(cfg, tmp_path_factory.mktemp("data"), executor=ex, progress=False)


@pytest.fixture(scope="module")
def surrogates(dataset):  # type: ignore[no-untyped-def]
    out = {
        "linear": Surrogate(SurrogateConfig("linear", lags=(1, 2, 2))).fit(
            dataset, TrainConfig(progress=False, device="cpu", closed_form=True)
        )
    }
    small = TrainConfig(epochs=2, progress=False, device="cpu", batch_size=64, patience=None)
    out["mlp"] = Surrogate(SurrogateConfig("mlp", lags=(1, 2, 2), hidden=16, layers=2)).fit(dataset, small)
    out["lstm"] = Surrogate(
        SurrogateConfig("lstm", lags=(1, 2, 2), hidden=8, lstm_hidden=8, enc_layers=1, dec_layers=1)
    ).fit(dataset, small)
    return out


@pytest.mark.parametrize("kind", ["linear", "mlp", "lstm"])
def test_every_planner_drives_the_loop(kind, surrogates) -> None:  # type: ignore[no-untyped-def]
    sur = planning_model(surrogates[kind])
    assert isinstance(sur, PlanningModel)
    f = formulation_for(sur, CASE, horizon=4, electricity_price="dynamic")
    for planner in PLANNERS[kind]:
        ctl = build_controller(planner, f, sur, sqp=SQPOptions(max_iter=3))
        res = run_closed_loop(make_emulator(CASE), f, ctl, time_period=PERIOD, steps=3, name=planner)
        assert res.completed and res.steps == 3, planner
        assert all(s in ("solution", "shifted") for s in res.source), (planner, res.source, res.messages)
        assert np.isfinite(res.objective[0]), planner
        assert np.all((res.u >= f.u_min - 1e-9) & (res.u <= f.u_max + 1e-9)), planner


def test_qp_planner_needs_a_linear_model(surrogates) -> None:  # type: ignore[no-untyped-def]
    mlp = planning_model(surrogates["mlp"])
    f = formulation_for(mlp, CASE)
    with pytest.raises(ValueError, match="qp-clarabel.*'mlp' surrogate"):
        build_controller("qp-clarabel", f, mlp)


@pytest.mark.parametrize("kind", ["mlp", "lstm"])
def test_float32_planning_follows_float64(kind, surrogates) -> None:  # type: ignore[no-untyped-def]
    """The float32 predictor drives the same SQP loop to the same inputs (up to float32 rounding)."""
    sur = surrogates[kind]
    f = formulation_for(planning_model(sur), CASE, horizon=4, electricity_price="dynamic")
    runs = {}
    for precision in ("float64", "float32"):
        ctl = build_controller("sqp-clarabel", f, planning_model(sur, precision), sqp=SQPOptions(max_iter=3))
        assert ctl.solver.model.inner.dtype == precision
        runs[precision] = run_closed_loop(make_emulator(CASE), f, ctl, time_period=PERIOD, steps=3, name=precision)
        assert runs[precision].completed and all(s == "solution" for s in runs[precision].source), runs[
            precision
        ].messages
    span = f.u_max - f.u_min
    assert np.max(np.abs(runs["float32"].u - runs["float64"].u) / span) < 1e-3
    with pytest.raises(ValueError, match="precision: expected one of"):
        planning_model(sur, "float16")


def test_side_by_side_linear_qp_is_never_beaten(surrogates) -> None:  # type: ignore[no-untyped-def]
    """On the linear model the QP is the global optimum: no baseline finds a lower objective."""
    pred = predictor_for(surrogates["linear"])
    sur = planning_model(surrogates["linear"], predictor=pred)
    f = formulation_for(sur, CASE, horizon=6, electricity_price="dynamic")
    planners = {p: build_controller(p, f, sur).solver for p in PLANNERS["linear"]}
    sbs = SideBySide(planners, driver="qp-clarabel", model=f.scaled(pred))
    run_closed_loop(make_emulator(CASE), f, MPCController(sbs, safe_input=f.u_min), time_period=PERIOD, steps=8)
    J = {k: np.array(v) for k, v in sbs.objectives.items()}
    for base in ("gdm", "slsqp"):
        assert np.all(J["qp-clarabel"] <= J[base] + 1e-6 * np.abs(J[base]) + 1e-12), base
    shares = sbs.shares()
    assert shares["qp-clarabel"]["le_best_paper"] == 1.0
    assert shares["qp-clarabel"]["within_1e-6_of_best"] >= 0.85  # OSQP may be a hair lower within its tolerance
    assert all(len(v) == 8 for v in sbs.times.values())


def test_benchmark_case_tables(surrogates, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    s = Settings(cases=(CASE,), period={CASE: PERIOD}, days=3 / 96, price="dynamic", kinds=("linear", "mlp"),
                 data={CASE: (4, 80)}, epochs={"linear": 1, "mlp": 2}, hidden=16, models_dir=tmp_path / "m",
                 out_dir=tmp_path / "out", quick=True, offset_gain=0.3, precision="float32")
    models = {k: planning_model(surrogates[k], s.precision) for k in s.kinds}
    res = run_case(CASE, models, period=PERIOD, steps=s.steps, price=s.price, out_dir=s.out_dir,
                   offset_gain=s.offset_gain, sqp=loop_sqp(s.trust_radius), progress=False)
    rows = {(r["model"], r["solver"]) for r in res["rows"]}
    assert rows == {("linear", p) for p in PLANNERS["linear"]} | {("mlp", p) for p in PLANNERS["mlp"]} | {
        ("—", "baseline")
    }
    assert set(res["side_by_side"]) == {"linear", "mlp"}
    x = speedup_min([res])
    assert math.isfinite(x) and x > 0
    text = tables([res], "test", s, 1.0)
    assert "surrogate arithmetic float32" in text and "paper:" not in text
    ref = {CASE: {("linear", "gdm"): (1.0, 2.0, 3.0)}}
    assert "| linear | GDM |" in tables([res], "test", s, 1.0, ref) and "| 1 / 2 / 3 |" in tables(
        [res], "test", s, 1.0, ref
    )
    assert "| linear | QP-Clarabel |" in text and text.rstrip().endswith(f"qp_speedup_vs_paper_solvers_min={x:.1f}")
    assert Path(res["plot"]).exists()
    assert (tmp_path / "out" / "runs" / CASE / "mlp-sqp-osqp" / "steps.csv").exists()


def test_speedup_min_times_the_default_planner_against_the_better_baseline() -> None:
    def v(t: float, le: float, J: float = 1.0) -> dict[str, float]:
        return {"time_median_s": t, "le_best_paper": le, "objective_mean": J}

    # mlp: SLSQP is the better baseline (lowest objective on most steps) though GDM is faster;
    # the slow SQP-OSQP does not count, the default planner does
    res = {"side_by_side": {
        "mlp": {"gdm": v(1.0, 0.2), "slsqp": v(4.0, 0.8), "sqp-osqp": v(2.0, 1.0),
                DEFAULT_PLANNER["mlp"]: v(0.02, 1.0)},
        "linear": {"gdm": v(3.0, 0.5, 2.0), "slsqp": v(6.0, 0.5, 1.0), DEFAULT_PLANNER["linear"]: v(0.01, 1.0)}}}
    assert speedup_min([res]) == pytest.approx(min(4.0 / 0.02, 6.0 / 0.01))
    assert math.isnan(speedup_min([{"side_by_side": {"mlp": {"gdm": v(1.0, 1.0)}}}]))


def test_qpmpc_run_command(surrogates, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    from qpmpc.cli import main

    model = surrogates["linear"].save(tmp_path / "lin.pt")
    out = tmp_path / "run"
    code = main(["run", "--model", str(model), "--days", "0.05", "--out", str(out), "--quiet", "--horizon", "4",
                 "--precision", "float32"])
    text = capsys.readouterr().out
    assert code == 0
    assert "discomfort (Kh/zone)" in text and "baseline" in text and f"plot: {out / 'control.png'}" in text
    assert (out / "mpc" / "run.json").exists() and (out / "baseline" / "steps.csv").exists()
    assert main(["run", "--model", str(tmp_path / "missing.pt")]) == 2
    assert "--model: expected a saved surrogate file" in capsys.readouterr().err


def test_default_surrogate_is_trained_once_and_cached(dataset, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from surrogates.pipeline import default_surrogate

    a = default_surrogate(CASE, tmp_path, kind="mlp", lags=(1, 2, 2), dataset=dataset, epochs=1, progress=False)
    cached = tmp_path / f"{CASE}-mlp-1-2-2.pt"
    assert cached.exists() and a.config.kind == "mlp"
    b = default_surrogate(CASE, tmp_path, kind="mlp", lags=(1, 2, 2), progress=False)  # loads, no data needed
    x = np.zeros((1, 4)), np.zeros((1, 2)), np.zeros((1, 8)), np.full((3, 2), 0.5), np.zeros((3, 8))
    np.testing.assert_allclose(a.predict(*x), b.predict(*x))


def test_surrogates_trained_with_the_clock_run_in_the_loop(dataset, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """A model whose disturbances include tod_sin/tod_cos needs nothing special: the loop derives them."""
    from qpmpc.cli import main
    from surrogates import with_time_of_day

    tod = with_time_of_day(dataset)
    lin = Surrogate(SurrogateConfig("linear", lags=(1, 2, 2))).fit(
        tod, TrainConfig(progress=False, device="cpu", closed_form=True)
    )
    mlp = Surrogate(SurrogateConfig("mlp", lags=(1, 2, 2), hidden=16, layers=2)).fit(
        tod, TrainConfig(epochs=1, progress=False, device="cpu", batch_size=64, patience=None))
    f = formulation_for(planning_model(mlp), CASE, horizon=4, electricity_price="dynamic")
    assert f.clock_disturbances == ("tod_sin", "tod_cos") and f.disturbances[-2:] == ("tod_sin", "tod_cos")
    ctl = build_controller("sqp-clarabel", f, planning_model(mlp))
    seen = []
    inner = ctl.solver

    class Recording:
        problem = inner.problem

        def solve(self, data):  # type: ignore[no-untyped-def]
            seen.append(np.asarray(data.d_forecast))
            return inner.solve(data)

    ctl.solver = Recording()
    res = run_closed_loop(make_emulator(CASE), f, ctl, time_period=PERIOD, steps=3)
    assert res.completed and res.fallbacks == 0 and len(seen) == 3
    for k, d in enumerate(seen):
        phase = 2 * np.pi * ((res.time_s[k] + f.step_s * np.arange(f.horizon)) % 86400.0) / 86400.0
        np.testing.assert_allclose(d[:, -2:], np.column_stack([np.sin(phase), np.cos(phase)]), rtol=0, atol=1e-12)
    model = lin.save(tmp_path / "lin-tod.pt")
    code = main(
        [
            "run",
            "--model",
            str(model),
            "--days",
            "0.03",
            "--out",
            str(tmp_path / "run"),
            "--quiet",
            "--horizon",
            "4",
            "--no-baseline",
            "--no-plot",
        ]
    )
    text = capsys.readouterr().out
    assert code == 0 and 'fallbacks 0 {"solution": 3}' in text, text


def test_formulation_for_holds_what_the_surrogates_data_held() -> None:
    from types import SimpleNamespace

    Y = ("zon_reaTRooAir_y", "fcu_reaPCoo_y", "fcu_reaPFan_y", "fcu_reaPHea_y")
    D = ("TDryBul", "HGloHor")
    meta = {"dataset": {"generation": {"fixed_inputs": {"fcu_oveFan_u": 0.7}}}}
    sur = SimpleNamespace(output_names_=Y, input_names_=("fcu_oveTSup_u",), disturbance_names_=D, metadata_=meta)
    assert formulation_for(planning_model(sur), CASE).fixed_inputs == (("fcu_oveFan_u", 0.7),)
    assert fixed_inputs_of(SimpleNamespace(metadata_={"dataset": {"generation": {}}})) == {}
    assert fixed_inputs_of(SimpleNamespace()) == {}
