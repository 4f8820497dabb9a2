"""The ``qpmpc`` command line: help texts, usage errors, collect -> train -> evaluate, serve, run and bench."""

from __future__ import annotations

import importlib.util
import json
import math
import socket
import subprocess
import sys
import time
from dataclasses import fields
from pathlib import Path

import pytest

from qpmpc.cli import build_parser, main

HEAVY = ("torch", "cvxpy", "clarabel", "requests", "flask", "surrogates", "cases")
COMMANDS = ("demo", "backends", "collect", "train", "evaluate", "surrogates", "bench", "run", "serve")


def _usage_error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err


# ----------------------------------------------------------------------------- help and imports
def test_help_of_every_command_exits_0_and_imports_nothing_heavy() -> None:
    """``qpmpc --help`` and ``qpmpc <command> --help`` in a fresh interpreter: exit 0, light imports."""
    code = f"""
import contextlib, io, json, sys
from qpmpc.cli import main
heavy = {HEAVY!r}
# no command's help imports surrogates or cases: handlers import what they need
allowed = {{}}
out = {{}}
extra = [["bench", "closed-loop", "--help"], ["bench", "kpis", "--help"], ["surrogates", "table", "--help"]]
for argv in [["--help"]] + [[c, "--help"] for c in {COMMANDS!r}] + extra:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        try:
            rc = main(argv)
        except SystemExit as exc:
            rc = exc.code
    loaded = [m for m in heavy if m in sys.modules and m not in allowed.get(argv[0], ())]
    out[" ".join(argv)] = [rc, loaded, len(buf.getvalue())]
print(json.dumps(out))
"""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    results = json.loads(res.stdout.strip().splitlines()[-1])
    for argv, (rc, loaded, chars) in results.items():
        assert rc in (0, None), f"qpmpc {argv}: exit code {rc}"
        assert loaded == [], f"qpmpc {argv} imported {loaded}"
        assert chars > 100, f"qpmpc {argv}: no help text"


def test_help_shows_defaults_and_an_example(capsys: pytest.CaptureFixture[str]) -> None:
    for cmd in ("collect", "train", "evaluate", "serve", "demo"):
        with pytest.raises(SystemExit) as exc:
            main([cmd, "--help"])
        assert exc.value.code == 0
        text = capsys.readouterr().out
        assert f"qpmpc {cmd}" in text and "example" in text
        assert "default" in text
    with pytest.raises(SystemExit):
        main(["bench", "--help"])
    assert "closed-loop" in capsys.readouterr().out


def test_cli_defaults_agree_with_the_config_dataclasses() -> None:
    pytest.importorskip("torch")
    from qpmpc.cli.data import _generation_defaults
    from qpmpc.cli.models import _model_defaults
    from surrogates import GenerationConfig, SurrogateConfig, TrainConfig

    for cls, mine in ((GenerationConfig, _generation_defaults()), (SurrogateConfig, _model_defaults()),
                      (TrainConfig, _model_defaults())):
        for f in fields(cls):
            if f.name in mine and not (cls is SurrogateConfig and f.name == "seed"):
                assert mine[f.name] == f.default, (cls.__name__, f.name)


# -------------------------------------------------------------------------------- usage errors
@pytest.mark.parametrize(("argv", "flag", "expected"), [
    (["collect", "--trajectories", "0"], "--trajectories", "expected an integer >= 1, received '0'"),
    (["collect", "--steps", "x"], "--steps", "received 'x'"),
    (["collect", "--hold", "5", "2"], "--hold", "MIN <= MAX, received 5 2"),
    (["collect", "--warmup-days", "-1"], "--warmup-days", "non-negative"),
    (["collect", "--fractions", "0.9", "0.5"], "--fractions", "received 0.9 0.5"),
    (["collect", "--url", "ftp://host"], "--url", "http"),
    (["collect", "--timeout-s", "5"], "--timeout-s", "only applies with --url"),
    (["collect", "--case", "no_such_case"], "--case", "'no_such_case'"),
    (["train", "--data", "x", "--kind", "gru"], "--kind", "invalid choice: 'gru'"),
    (["train", "--data", "x", "--lags", "1", "0", "1"], "--lags", "received '0'"),
    (["train", "--data", "x", "--lr", "-1"], "--lr", "expected a positive number, received '-1'"),
    (["train", "--data", "no/such/dir"], "--data", "'no/such/dir' (not found)"),
    (["train", "--data", "x", "--kind", "mlp", "--adam"], "--adam", "--kind linear"),
    (["evaluate", "--data", "no/such.npz", "m.pt"], "MODEL.pt", "'m.pt' (not found)"),
    (["evaluate", "m.pt", "--horizon", "0"], "--horizon", "received '0'"),
    (["demo", "--zones", "0"], "--zones", "received '0'"),
    (["demo", "--backend", "nope", "--steps", "1"], "--backend", "'nope'"),
    (["serve", "--port", "eighty"], "--port", "'eighty'"),
    (["serve", "--max-tests", "0", "--port", "0"], "max_tests", "0"),
])
def test_bad_values_are_usage_errors_naming_the_flag(capsys: pytest.CaptureFixture[str], argv: list[str],
                                                     flag: str, expected: str) -> None:
    err = _usage_error(capsys, argv)
    assert flag in err and expected in err, err
    assert f"qpmpc {argv[0]}" in err


def test_missing_command_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert "command" in _usage_error(capsys, [])


# ----------------------------------------------------------------------- collect, train, evaluate
TINY = ["--case", "bestest_air", "--trajectories", "3", "--steps", "20", "--warmup-days", "0",
        "--fractions", "0.34", "0.33", "--workers", "1", "--quiet"]


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    pytest.importorskip("torch")
    out = tmp_path_factory.mktemp("cli") / "data"
    assert main(["collect", *TINY, "--out", str(out)]) == 0
    return out


def test_collect_writes_a_resumable_dataset(dataset_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from surrogates import TrajectoryDataset

    assert (dataset_dir / "dataset.npz").is_file() and (dataset_dir / "generation.json").is_file()
    assert len(list((dataset_dir / "trajectories").glob("traj_*.npz"))) == 3
    ds = TrajectoryDataset.load(dataset_dir / "dataset.npz")
    assert ds.y.shape[:2] == (3, 21) and sorted(ds.split) == ["test", "train", "val"]
    assert main(["collect", *TINY, "--out", str(dataset_dir)]) == 0  # resumes: nothing left to do
    out = capsys.readouterr().out
    assert f"dataset: {dataset_dir / 'dataset.npz'}" in out
    assert "3 trajectories x 20 steps of 3600 s (train 1, val 1, test 1)" in out
    assert "inputs 2: fcu_oveTSup_u, fcu_oveFan_u" in out
    err = _usage_error(capsys, ["collect", *TINY, "--steps", "30", "--out", str(dataset_dir)])  # last --steps wins
    assert "--out" in err and "different config" in err


def test_collect_time_of_day_records_the_clock(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("torch")
    import numpy as np

    from cases.specs import get_spec
    from surrogates import TrajectoryDataset

    out = tmp_path / "tod"
    assert main(["collect", *TINY, "--steps", "4", "--time-of-day", "--out", str(out)]) == 0
    ds = TrajectoryDataset.load(out / "dataset.npz")
    assert ds.disturbance_names == tuple(get_spec("bestest_air").disturbances) + ("tod_sin", "tod_cos")
    phase = 2 * np.pi * (ds.time_s[:, :-1] % 86400.0) / 86400.0
    np.testing.assert_allclose(ds.d[..., -2:], np.stack([np.sin(phase), np.cos(phase)], axis=-1), atol=1e-15)
    assert "tod_sin, tod_cos" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["collect", "--help"])
    assert "--time-of-day" in capsys.readouterr().out


def test_collect_extra_disturbances_records_forecast_points(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("torch")
    import numpy as np

    from cases.boundary import BoundaryData
    from cases.specs import get_spec
    from surrogates import TrajectoryDataset

    out = tmp_path / "sun"
    assert main(["collect", *TINY, "--steps", "4", "--extra-disturbances", "TBlaSky", "solZen", "--time-of-day",
                 "--out", str(out)]) == 0
    ds = TrajectoryDataset.load(out / "dataset.npz")
    assert ds.disturbance_names == tuple(get_spec("bestest_air").disturbances) + (
        "TBlaSky",
        "solZen",
        "tod_sin",
        "tod_cos",
    )
    assert ds.units["TBlaSky"] == "K" and ds.units["solZen"] == "rad"
    bd = BoundaryData.for_case("bestest_air")
    for j, name in ((-4, "TBlaSky"), (-3, "solZen")):  # the case's forecast of the point at each step start
        np.testing.assert_allclose(ds.d[..., j], bd.lookup(name, ds.time_s[:, :-1].ravel()).reshape(ds.d.shape[:2]),
                                   rtol=1e-12, atol=1e-12)
    capsys.readouterr()
    for argv, fragment in ((["--extra-disturbances", "TDryBul"], "received ['TDryBul']"),
                           (["--extra-disturbances", "tod_sin", "--time-of-day"], "received ['tod_sin']"),
                           (["--extra-disturbances", "NoSuchPoint"], "received unknown ['NoSuchPoint']")):
        err = _usage_error(capsys, ["collect", *TINY, *argv, "--out", str(tmp_path / "bad")])
        assert fragment in err


def test_collect_fixed_input_holds_a_constant_override(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("torch")
    import numpy as np

    from surrogates import TrajectoryDataset

    out = tmp_path / "fan"
    assert (
        main(
            [
                "collect",
                *TINY,
                "--steps",
                "4",
                "--fixed-input",
                "con_oveTSetHea_u=290.15",
                "con_oveTSetCoo_u=300.15",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    ds = TrajectoryDataset.load(out / "dataset.npz")
    assert ds.metadata["generation"]["fixed_inputs"] == {"con_oveTSetCoo_u": 300.15, "con_oveTSetHea_u": 290.15}
    assert ds.input_names == ("fcu_oveTSup_u", "fcu_oveFan_u") and np.isfinite(ds.y).all()
    assert "held constant 2: con_oveTSetCoo_u=300.15, con_oveTSetHea_u=290.15" in capsys.readouterr().out
    for argv, fragment in ((["--fixed-input", "fcu_oveFan_u=0.3"], "'fcu_oveFan_u' is also a random input"),
                           (["--fixed-input", "con_oveTSetHea_u"], "expected NAME=VALUE"),
                           (["--fixed-input", "con_oveTSetHea_u=warm"], "expected a number after '='"),
                           (["--fixed-input", "con_oveTSetHea_u=290", "con_oveTSetHea_u=291"], "more than once"),
                           (["--fixed-input", "con_oveTSetHea_u=500"], "expected con_oveTSetHea_u in")):
        err = _usage_error(capsys, ["collect", *TINY, *argv, "--out", str(tmp_path / "bad")])
        assert "--fixed-input" in err or "fixed_inputs" in err
        assert fragment in err


def test_train_and_evaluate_a_linear_model(dataset_dir: Path, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    model = tmp_path / "models" / "linear.pt"
    assert main(["train", "--data", str(dataset_dir), "--kind", "linear", "--lags", "1", "2", "2",
                 "--eval-horizon", "5", "--out", str(model), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert model.is_file() and f"model: {model}" in out
    assert "trained linear (1, 2, 2)" in out and "least squares" in out
    line = next(s for s in out.splitlines() if "rollout MSE" in s)
    assert line.startswith("5-step rollout MSE (model units): val ")
    val, test = (float(part.split()[-1]) for part in line.split(":", 1)[1].split(","))
    assert math.isfinite(val) and math.isfinite(test) and min(val, test) >= 0

    plot = tmp_path / "plots" / "linear.png"
    pytest.importorskip("matplotlib")
    assert main(["evaluate", "--data", str(dataset_dir / "dataset.npz"), str(model), "--horizon", "5",
                 "--plot", str(plot), "--plot-output", "zon_reaTRooAir_y", "--plot-every", "5"]) == 0
    out = capsys.readouterr().out
    assert "5-step rollout MSE (model units), bestest_air" in out
    assert "| linear (1, 2, 2) |" in out and "Test MSE" in out
    assert plot.is_file() and plot.stat().st_size > 1000 and f"plot: {plot}" in out

    err = _usage_error(capsys, ["evaluate", "--data", str(dataset_dir), str(model), "--horizon", "40"])
    assert "--horizon: expected at most 19" in err and "received 40" in err
    err = _usage_error(capsys, ["evaluate", "--data", str(dataset_dir), str(model), "--horizon", "5",
                                "--plot", str(plot), "--plot-output", "nope"])
    assert "--plot-output" in err and "'nope'" in err


def test_train_with_the_clock_and_evaluate_on_a_dataset_without_it(dataset_dir: Path, tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    from surrogates import TrajectoryDataset, evaluate, load, with_time_of_day

    model = tmp_path / "linear_tod.pt"
    assert main(["train", "--data", str(dataset_dir), "--kind", "linear", "--lags", "1", "2", "2", "--time-of-day",
                 "--eval-horizon", "5", "--out", str(model), "--quiet"]) == 0
    m = load(model)
    assert m.disturbance_names_[-2:] == ("tod_sin", "tod_cos")
    capsys.readouterr()
    assert main(["evaluate", "--data", str(dataset_dir / "dataset.npz"), str(model), "--horizon", "5"]) == 0
    out = capsys.readouterr().out
    ds = with_time_of_day(TrajectoryDataset.load(dataset_dir / "dataset.npz"))
    row = next(line for line in out.splitlines() if line.startswith("| linear (1, 2, 2) |"))
    test = float(row.strip("|").split("|")[-1]) * 1e-5  # the table is in units of 1e-5
    assert test == pytest.approx(evaluate(m, ds, horizon=5)["test"], rel=1e-3)


def test_train_refuses_a_horizon_longer_than_the_data(dataset_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = _usage_error(capsys, ["train", "--data", str(dataset_dir), "--kind", "linear", "--quiet"])
    assert "--eval-horizon: expected at most 20" in err and "received 40" in err


def test_default_model_path_is_beside_the_dataset(dataset_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "--data", str(dataset_dir), "--kind", "linear", "--eval-horizon", "3", "--quiet"]) == 0
    assert (dataset_dir / "models" / "linear_1-1-1.pt").is_file()
    assert str(dataset_dir / "models" / "linear_1-1-1.pt") in capsys.readouterr().out


# ---------------------------------------------------------------------------------------- serve
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_serve_answers_a_boptest_client_and_stops_on_sigterm(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    requests = pytest.importorskip("requests")
    pytest.importorskip("flask")
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "qpmpc", "serve", "--port", str(port), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                r = requests.get(f"{url}/version", timeout=2)
                break
            except requests.ConnectionError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise AssertionError(f"server did not start: {proc.communicate()}") from None
                time.sleep(0.2)
        assert r.status_code == 200 and r.json()["payload"]["version"]
        if importlib.util.find_spec("torch") is not None:  # collect --url drives the server as a BOPTEST service
            out = tmp_path / "remote"
            assert main(["collect", "--url", url, "--trajectories", "2", "--steps", "3", "--warmup-days", "0",
                         "--fractions", "0.5", "0.5", "--workers", "2", "--quiet", "--out", str(out)]) == 0
            assert "BOPTEST service" in capsys.readouterr().out and (out / "dataset.npz").is_file()
    finally:
        proc.terminate()
        try:
            proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:  # pragma: no cover
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0


# ------------------------------------------------------------------------------- run and bench
def test_serve_defaults_agree_with_the_server() -> None:
    pytest.importorskip("flask")
    import inspect

    from cases.server import BoptestServer
    from qpmpc.cli.serve import SERVER_DEFAULTS

    params = inspect.signature(BoptestServer).parameters
    assert {k: params[k].default for k in SERVER_DEFAULTS} == SERVER_DEFAULTS


def test_run_flags_are_checked_by_the_shared_validators(capsys: pytest.CaptureFixture[str]) -> None:
    for argv, flag, expected in ((["--horizon", "0"], "--horizon", "expected an integer >= 1, received '0'"),
                                 (["--offset-gain", "2"], "--offset-gain", "expected a number in [0, 1], received '2'"),
                                 (["--trust-radius", "-1"], "--trust-radius", "received '-1'"),
                                 (["--days", "0"], "--days", "expected a positive number, received '0'")):
        err = _usage_error(capsys, ["run", *argv])
        assert "qpmpc run" in err and flag in err and expected in err, err


def test_planner_is_the_flag_and_solver_its_alias() -> None:
    ap = build_parser()
    assert ap.parse_args(["run", "--planner", "sqp-osqp"]).planner == "sqp-osqp"
    assert ap.parse_args(["run", "--solver", "gdm"]).planner == "gdm"
    assert ap.parse_args(["run"]).planner is None


def test_bench_closed_loop_is_a_command_of_the_package(capsys: pytest.CaptureFixture[str]) -> None:
    """Nothing is run by path: the command parses and checks its flags without the repository's benchmarks/."""
    path_before = list(sys.path)
    err = _usage_error(capsys, ["bench", "closed-loop", "--cases", "no_such_case"])
    assert "qpmpc bench closed-loop: error: --cases" in err and "['no_such_case']" in err
    err = _usage_error(capsys, ["bench", "closed-loop", "--model", "bestest_air:gru=x.pt"])
    assert "--model: expected CASE:KIND=PATH" in err
    assert sys.path == path_before and "bench_closed_loop" not in sys.modules
    args = build_parser().parse_args(["bench", "closed-loop", "--quick", "--kinds", "linear"])
    from qpmpc.cli.closed_loop import _closed_loop

    assert args.handler is _closed_loop and args.quick and args.kinds == ["linear"]
    assert build_parser().parse_args(["bench", "--quick"]).handler.__module__ == "qpmpc.cli.bench"


def test_entry_points_of_the_packages_are_the_same_commands() -> None:
    for module, usage in (("surrogates", "usage: python -m surrogates"), ("cases", "usage: python -m cases")):
        res = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True, text=True, timeout=60)
        assert res.returncode == 0 and usage in res.stdout, res.stderr


def test_bench_quick_still_prints_the_speedup(capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("cvxpy")
    assert main(["bench", "--quick", "--steps", "3"]) == 0
    out = capsys.readouterr().out
    assert "| S1 | qpmpc osqp (tuned) |" in out
    assert float(out.split("speedup_vs_cvxpy_small=")[1].split()[0]) > 0


def test_shared_helpers_do_what_their_examples_say() -> None:
    import doctest

    import qpmpc._json
    import qpmpc.cli._common

    for mod in (qpmpc.cli._common, qpmpc._json):
        result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
        assert result.attempted > 0 and result.failed == 0, mod.__name__


def test_run_power_controller_refuses_what_it_does_not_use(capsys: pytest.CaptureFixture[str]) -> None:
    err = _usage_error(capsys, ["run", "--kind", "power", "--offset-gain", "0.3"])
    assert "--offset-gain" in err and "Kalman" in err
    err = _usage_error(capsys, ["run", "--kind", "power", "--model", "m.pt"])
    assert "--kind power" in err and "--model" in err


def test_bench_kpis_is_a_bench_subcommand(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["bench", "kpis", "--help"])
    out = capsys.readouterr().out
    assert info.value.code == 0 and "kpi_dominated" in out and "--quick" in out
    err = _usage_error(capsys, ["bench", "kpis", "--days", "0"])
    assert "--days" in err


@pytest.mark.slow
def test_bench_kpis_quick_runs_the_pipeline(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["bench", "kpis", "--quick", "--days", "0.25", "--models-dir", str(tmp_path / "m"),
               "--out", str(tmp_path / "out"), "--quiet"])
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert rc == 0 and last.startswith("kpi_dominated=") and "/1 " in last
    assert (tmp_path / "out" / "scoreboard_bestest_air.csv").exists()
