"""Every --case flag of the command line takes a registered case; an unknown one is a usage error listing them."""

from __future__ import annotations

import pytest

from cases.registry import unregister_case
from qpmpc.cli import main
from tests.cases.test_registry import TOML


@pytest.mark.parametrize("argv", [
    ["collect", "--case", "nope", "--out", "unused"],
    ["run", "--case", "nope"],
    ["bench", "closed-loop", "--cases", "nope"],
])
def test_unknown_case_is_a_usage_error_listing_the_registered(argv, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "expected one of the registered cases ['bestest_air', 'multizone_office_simple_air'" in err
    assert "'nope'" in err and "--case-file" in err


def test_case_file_registers_the_case_for_collect(tmp_path, capsys) -> None:
    p = tmp_path / "toy.toml"
    p.write_text('emulator = "tests.cases.toy_emulator:make_toy"\n' + TOML)  # the toy's signals, named toy_file
    try:
        code = main(["collect", "--case-file", str(p), "--trajectories", "2", "--steps", "8", "--step-s", "900",
                     "--warmup-days", "0.5", "--workers", "1", "--out", str(tmp_path / "d"), "--quiet"])
        assert code == 0
        assert (tmp_path / "d" / "dataset.npz").is_file()
    finally:
        unregister_case("toy_file")


def test_bad_case_file_and_emulator_are_usage_errors(tmp_path, capsys) -> None:
    p = tmp_path / "bad.toml"
    p.write_text("name = 3\n")
    with pytest.raises(SystemExit):
        main(["collect", "--case-file", str(p)])
    assert "--case-file: case file" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["collect", "--emulator", "tests.cases.toy_emulator:nothing"])
    assert "--emulator: 'tests.cases.toy_emulator' has no attribute 'nothing'" in capsys.readouterr().err


def test_case_file_runs_collect_train_and_run(tmp_path, capsys) -> None:
    p = tmp_path / "toy.toml"
    p.write_text('emulator = "tests.cases.toy_emulator:make_toy"\n' + TOML.replace('Price = { unit = "EUR/kWh" }',
                 'PriceElectricPowerConstant = { unit = "EUR/kWh" }').replace('ElectricPower = "Price"',
                 'ElectricPower = "PriceElectricPowerConstant"'))
    cf = ["--case-file", str(p)]
    try:
        assert main(["collect", *cf, "--trajectories", "3", "--steps", "48", "--step-s", "900", "--warmup-days",
                     "0.5", "--hold", "1", "4", "--workers", "1", "--out", str(tmp_path / "d"), "--quiet"]) == 0
        assert main(["train", *cf, "--data", str(tmp_path / "d"), "--kind", "linear", "--lags", "1", "1", "1",
                     "--eval-horizon", "8", "--out", str(tmp_path / "m.pt"), "--quiet"]) == 0
        code = main(["run", *cf, "--model", str(tmp_path / "m.pt"), "--start-day", "12", "--days", "0.25",
                     "--price", "constant", "--horizon", "4", "--out", str(tmp_path / "r"), "--no-plot", "--quiet"])
        out = capsys.readouterr().out
        assert code == 0, out
        assert "toy_file · day12" in out and "baseline" in out
    finally:
        unregister_case("toy_file")


def test_serve_checks_its_testcases(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["serve", "--testcase", "nope", "--port", "0"])
    assert "--testcase: expected one of the registered cases" in capsys.readouterr().err


def test_server_offers_a_registered_case() -> None:
    pytest.importorskip("flask")
    from cases.registry import register_case
    from cases.server import create_app
    from tests.cases.test_registry import BASE

    register_case(BASE, replace=True)
    try:
        client = create_app().test_client()
        names = [t["testcaseid"] for t in client.get("/testcases").get_json()]
        assert "toy_zone" in names and "bestest_air" in names
        tid = client.post("/testcases/toy_zone/select").get_json()["testid"]
        assert client.get(f"/name/{tid}").get_json()["payload"] == {"name": "toy_zone"}
        client.put(f"/stop/{tid}")
    finally:
        unregister_case(BASE["name"])
