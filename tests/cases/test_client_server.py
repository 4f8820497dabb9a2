"""The BOPTEST REST client against the BOPTEST-compatible server, over real loopback HTTP."""

from __future__ import annotations

import json
import math
import pathlib
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest
import requests

from cases.client import (
    BoptestClient,
    BoptestConnectionError,
    BoptestRequestError,
    BoptestTestIdError,
)
from cases.interface import BoptestError, BoptestWarning, Emulator
from cases.server import BoptestServer, create_app
from qpmpc.cli.serve import main

try:
    from fake_emulator import FakeEmulator
except ImportError:  # pragma: no cover - package-style test layout
    from tests.cases.fake_emulator import FakeEmulator  # type: ignore[no-redef]

FAST = {"retries": 0, "timeout_s": 10.0, "connect_timeout_s": 2.0}


class FlakyEmulator(FakeEmulator):
    """Fails the next ``fail[method]`` calls of a method with a BOPTEST 500."""

    def __init__(self, name: str = "flaky_zone") -> None:
        super().__init__(name)
        self.fail: dict[str, int] = {}
        self.calls: dict[str, int] = {}

    def _maybe_fail(self, method: str) -> None:
        self.calls[method] = self.calls.get(method, 0) + 1
        if self.fail.get(method, 0) > 0:
            self.fail[method] -= 1
            raise BoptestError(500, f"Failed to {method}: transient failure", "Traceback ...")

    def get_kpis(self) -> dict[str, float | None]:
        self._maybe_fail("get_kpis")
        return super().get_kpis()

    def advance(self, u: Any = None) -> dict[str, float]:
        self._maybe_fail("advance")
        return super().advance(u)


class Factory:
    """Emulator factory keyed by name; remembers what it built."""

    names = ("fake_zone", "slow_zone", "flaky_zone", "broken_zone")

    def __init__(self) -> None:
        self.built: list[FakeEmulator] = []
        self.lock = threading.Lock()

    def __call__(self, name: str) -> Emulator:
        if name == "slow_zone":
            emu: FakeEmulator = FakeEmulator(name, advance_delay_s=0.2)
        elif name == "flaky_zone":
            emu = FlakyEmulator(name)
        elif name == "broken_zone":
            raise RuntimeError("model file missing")
        else:
            emu = FakeEmulator(name)
        with self.lock:
            self.built.append(emu)
        return emu

    def last(self) -> FakeEmulator:
        return self.built[-1]


@pytest.fixture(scope="module")
def factory() -> Factory:
    return Factory()


@pytest.fixture(scope="module")
def server(factory: Factory) -> Iterator[BoptestServer]:
    with BoptestServer(
        port=0, factory=factory, testcases=Factory.names, max_tests=12, max_request_bytes=16384
    ) as srv:
        yield srv


@pytest.fixture()
def http() -> Iterator[requests.Session]:
    with requests.Session() as session:
        yield session


@pytest.fixture()
def testid(server: BoptestServer, http: requests.Session) -> Iterator[str]:
    resp = http.post(f"{server.url}/testcases/fake_zone/select", timeout=10)
    assert resp.status_code == 200
    tid = resp.json()["testid"]
    yield tid
    http.put(f"{server.url}/stop/{tid}", timeout=10).close()


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


# ----------------------------------------------------------------------------- round trips


def test_client_round_trip(server: BoptestServer, factory: Factory) -> None:
    with BoptestClient(server.url, testcase="fake_zone", **FAST) as test:
        assert isinstance(test, Emulator)
        assert test.status() == "Running"
        emu = factory.last()
        assert test.get_name() == {"name": "fake_zone"}
        assert test.last_message == "Queried the name of the test case successfully."
        assert test.get_version() == {"version": "1.0.0-dev\n"}  # BOPTEST's version file, untrimmed
        assert set(test.get_inputs()) == {"oveHea_u", "oveHea_activate"}
        assert test.get_inputs()["oveHea_u"]["Maximum"] == 1
        assert set(test.get_measurements()) == {"zon_T_y", "hea_P_y"}
        assert "TDryBul" in test.get_forecast_points()
        assert test.get_step() == 3600.0
        assert test.set_step(1800) == {"step": 1800.0}
        assert test.get_step() == 1800.0

        state = test.initialize(start_time=7200, warmup_period=3600)
        assert state["time"] == 7200.0
        assert test.last_message.startswith("Test simulation initialized successfully to 7200")
        state = test.advance({"oveHea_u": 1.0, "oveHea_activate": 1})
        assert state["time"] == 9000.0 and state["oveHea_u"] == 1.0
        assert state["oveHea_activate"] == 1.0
        state = test.advance()  # overrides are sticky
        assert state["oveHea_u"] == 1.0

        res = test.get_results(["zon_T_y"], -math.inf, math.inf)  # " Infinity" tokens
        assert res["time"] == [3600.0, 7200.0, 9000.0, 10800.0]
        assert len(res["zon_T_y"]) == 4
        res = test.get_results("hea_P_y", 9000, 9000)
        assert res == {"time": [9000.0], "hea_P_y": [2000.0]}

        fc = test.get_forecast(["TDryBul", "LowerSetp[zon]"], horizon=7200, interval=3600)
        assert fc["time"] == [10800, 14400, 18000]
        assert len(fc["LowerSetp[zon]"]) == 3

        assert test.get_scenario()["electricity_price"] == "constant"
        out = test.set_scenario({"electricity_price": "dynamic", "time_period": "peak_heat_day"})
        assert out["electricity_price"] == "dynamic"
        assert out["time_period"]["time"] == 3 * 86400.0
        kpis = test.get_kpis()
        assert set(kpis) >= {"ener_tot", "cost_tot", "time_rat"} and kpis["pele_tot"] is None
        tid = test.testid
    assert test.testid is None and emu.stopped  # stop on exit
    with BoptestClient(server.url, testid=tid, **FAST) as stale:
        with pytest.raises(BoptestTestIdError, match=f"Invalid testid: {tid}"):
            stale.get_name()


def test_clipping_warning_reaches_the_client(server: BoptestServer) -> None:
    with BoptestClient(server.url, testcase="fake_zone", **FAST) as test:
        with pytest.warns(BoptestWarning, match="above maximum of 1"):
            state = test.advance({"oveHea_u": 3.0, "oveHea_activate": 1})
        assert state["oveHea_u"] == 1.0
        assert test.last_message.startswith("WARNING: value of 3.0 for oveHea_u")


def test_scenario_end_and_submit_dry_run(server: BoptestServer) -> None:
    with BoptestClient(server.url, testcase="fake_zone", **FAST) as test:
        test.initialize(0, 0, final_time=7200)
        with pytest.raises(BoptestRequestError, match="has not been completed") as info:
            test.submit("key", ["a"], unit_test=True)
        assert info.value.status == 500
        steps = 0
        while test.advance({}):
            steps += 1
        assert steps == 2
        assert test.last_message == "End of test case scenario time period reached."
        dry = test.submit("valid_api_key", ["baseline", "unit_test"], unit_test=True)
        result = dry["payload"]["results"][0]
        assert result["buildingType"] == {"uid": "fake_zone"}
        assert result["tags"] == ["baseline", "unit_test"]
        assert result["account"] == {"apiKey": "valid_api_key"}
        assert result["scenario"]["seed"] == "none"
        with pytest.raises(BoptestRequestError, match="not supported") as info:
            test.submit("valid_api_key")
        assert info.value.status == 501


def test_select_async_and_status(server: BoptestServer) -> None:
    with BoptestClient(server.url, **FAST) as test:
        test.select("fake_zone", wait=False)
        assert test.status() in ("Queued", "Running")
        test.wait_until_running(timeout_s=5, poll_s=0.01)
        assert test.get_name() == {"name": "fake_zone"}  # waits for the start-up
        assert test.status() == "Running"
        with pytest.raises(RuntimeError, match="already drives test"):
            test.select("fake_zone")


def test_single_test_case_api() -> None:
    with BoptestServer(port=0, factory=Factory(), single_test_case="fake_zone") as srv:
        with BoptestClient(srv.url, api="single", **FAST) as test:
            assert test.get_name() == {"name": "fake_zone"}
            assert test.initialize(3600, 0)["time"] == 3600.0
            assert test.advance({})["time"] == 7200.0
            with pytest.raises(RuntimeError, match="api='single'"):
                test.select("fake_zone")
        with requests.Session() as http:
            assert http.get(f"{srv.url}/testcases", timeout=5).status_code == 404
            assert http.get(f"{srv.url}/step", timeout=5).json()["payload"] == 3600.0


# ----------------------------------------------------------------------------- BOPTEST errors


def test_unknown_testid_express_validator_body(
    server: BoptestServer, http: requests.Session
) -> None:
    for method, path in (("GET", "name"), ("POST", "advance"), ("GET", "status"), ("PUT", "stop")):
        resp = http.request(method, f"{server.url}/{path}/not-a-test", timeout=5)
        assert resp.status_code == 400
        assert resp.json() == {
            "errors": [
                {
                    "value": "not-a-test",
                    "msg": "Invalid testid: not-a-test",
                    "param": "testid",
                    "location": "params",
                }
            ]
        }


def test_missing_key_is_bad_request_envelope(
    server: BoptestServer, http: requests.Session, testid: str
) -> None:
    resp = http.put(f"{server.url}/step/{testid}", json={}, timeout=5)
    assert resp.status_code == 400
    assert resp.json() == {"status": 400, "message": "Bad Request", "payload": "'step'"}
    resp = http.put(f"{server.url}/results/{testid}", json={"start_time": 0}, timeout=5)
    assert resp.json() == {"status": 400, "message": "Bad Request", "payload": "'point_names'"}
    # other / missing content type: an empty parameter dict, as in BOPTEST
    resp = http.put(f"{server.url}/step/{testid}", data="step=5", timeout=5,
                    headers={"Content-Type": "text/plain"})
    assert resp.json()["payload"] == "'step'"


def test_emulator_errors_pass_through(
    server: BoptestServer, http: requests.Session, testid: str
) -> None:
    resp = http.post(f"{server.url}/advance/{testid}", json={"time": 0}, timeout=5)
    assert resp.status_code == 400
    assert resp.json() == {
        "status": 400,
        "message": "Unexpected input variable: time.",
        "payload": None,
    }
    resp = http.put(f"{server.url}/step/{testid}", json={"step": -1}, timeout=5)
    assert resp.status_code == 400 and "must not be negative" in resp.json()["message"]
    with BoptestClient(server.url, testid=testid, **FAST) as test:
        with pytest.raises(BoptestRequestError, match="Unexpected input variable: bogus_u") as info:
            test.advance({"bogus_u": 1})
        assert info.value.status == 400
        assert info.value.message == "Unexpected input variable: bogus_u."
        assert isinstance(info.value, BoptestError) and info.value.url.endswith(testid)


def test_unknown_route_and_method_are_express_404(
    server: BoptestServer, http: requests.Session, testid: str
) -> None:
    resp = http.get(f"{server.url}/kpi_disaggregated/{testid}", timeout=5)
    assert resp.status_code == 404
    assert f"Cannot GET /kpi_disaggregated/{testid}" in resp.text
    resp = http.get(f"{server.url}/advance/{testid}", timeout=5)
    assert resp.status_code == 404 and "Cannot GET /advance/" in resp.text
    with BoptestClient(server.url, testid=testid, **FAST) as test:
        with pytest.raises(BoptestRequestError, match="Cannot GET") as info:
            test._call("GET", "kpi_disaggregated")
        assert info.value.status == 404


def test_select_unknown_or_failing_testcase(server: BoptestServer, http: requests.Session) -> None:
    resp = http.post(f"{server.url}/testcases/no_such_case/select", timeout=5)
    assert (resp.status_code, resp.text) == (404, "Not Found")
    with BoptestClient(server.url, **FAST) as client:
        with pytest.raises(BoptestRequestError, match="available: fake_zone") as info:
            client.select("no_such_case")
        assert info.value.status == 404
        with pytest.raises(BoptestRequestError, match="model file missing") as info:
            client.select("broken_zone")
        assert info.value.status == 500 and client.testid is None


def test_bodies_json_infinity_form_and_size_limit(
    server: BoptestServer, http: requests.Session, testid: str
) -> None:
    raw = '{"point_names": ["zon_T_y"], "start_time": -Infinity, "final_time": Infinity}'
    resp = http.put(f"{server.url}/results/{testid}", data=raw, timeout=5,
                    headers={"Content-Type": "application/json"})
    assert resp.status_code == 200 and resp.json()["payload"]["time"] == [0.0]
    resp = http.put(f"{server.url}/step/{testid}", data={"step": "900"}, timeout=5)
    assert resp.json() == {
        "status": 200,
        "message": "Control step set successfully.",
        "payload": {"step": 900.0},
    }
    resp = http.put(f"{server.url}/forecast/{testid}", timeout=5,
                    data={"point_names": "TDryBul", "horizon": "1800", "interval": "900"})
    assert resp.json()["payload"]["time"] == [0, 900, 1800]  # single name wrapped in a list
    resp = http.put(f"{server.url}/step/{testid}", data='{"step": ', timeout=5,
                    headers={"Content-Type": "application/json"})
    assert resp.status_code == 400 and "SyntaxError" in resp.text
    resp = http.post(f"{server.url}/advance/{testid}", json={"x": "y" * 32768}, timeout=5)
    assert resp.status_code == 413
    resp = http.get(f"{server.url}/step/{testid}", timeout=5)  # same connection still usable
    assert resp.json()["payload"] == 900.0


def test_status_and_stop(server: BoptestServer, http: requests.Session, factory: Factory) -> None:
    tid = http.post(f"{server.url}/testcases/fake_zone/select", timeout=5).json()["testid"]
    emu = factory.last()
    assert http.get(f"{server.url}/status/{tid}", timeout=5).json() == "Running"
    resp = http.put(f"{server.url}/stop/{tid}", timeout=5)
    assert (resp.status_code, resp.text) == (200, "OK") and emu.stopped
    assert http.put(f"{server.url}/stop/{tid}", timeout=5).status_code == 400
    client = BoptestClient(server.url, testid=tid, **FAST)
    client.stop()  # already stopped: not an error
    assert client.testid is None and "already stopped" in client.last_message
    client.close()


def test_version_and_testcases(server: BoptestServer, http: requests.Session) -> None:
    resp = http.get(f"{server.url}/version", timeout=5)
    assert resp.json() == {
        "status": 200,
        "message": "Queried the version number successfully.",
        "payload": {"version": "1.0.0-dev\n"},
    }
    assert http.get(f"{server.url}/testcases", timeout=5).json()[0] == {"testcaseid": "fake_zone"}
    assert http.get(f"{server.url}/testcases/ibpsa", timeout=5).status_code == 200
    assert http.get(f"{server.url}/testcases/other", timeout=5).status_code == 404
    with BoptestClient(server.url, **FAST) as client:
        assert client.get_testcases() == list(Factory.names)


# ----------------------------------------------------------------------------- client transport


def test_unreachable_server_names_the_url() -> None:
    url = f"http://127.0.0.1:{_free_port()}"
    with BoptestClient(url, retries=1, backoff_s=0.0, connect_timeout_s=1.0) as client:
        with pytest.raises(BoptestConnectionError, match=f"cannot reach BOPTEST at {url}") as info:
            client.select("bestest_air")
        assert info.value.url == f"{url}/testcases/bestest_air/select"
        assert isinstance(info.value, ConnectionError)


def test_retries_on_5xx_only_for_idempotent_requests(
    server: BoptestServer, factory: Factory
) -> None:
    with BoptestClient(server.url, testcase="flaky_zone", retries=2, backoff_s=0.01) as test:
        emu = factory.last()
        assert isinstance(emu, FlakyEmulator)
        emu.fail["get_kpis"] = 2
        assert "ener_tot" in test.get_kpis()  # GET: retried twice, then succeeds
        assert emu.calls["get_kpis"] == 3
        emu.fail["advance"] = 1
        with pytest.raises(BoptestRequestError, match="transient failure") as info:
            test.advance({})  # POST /advance: never resent
        assert info.value.status == 500 and emu.calls["advance"] == 1
        emu.fail["get_kpis"] = 5
        with pytest.raises(BoptestRequestError, match="transient failure"):
            test.get_kpis()  # retries exhausted: BOPTEST's message surfaces
        assert emu.calls["get_kpis"] == 6


def test_client_validates_options_and_arguments() -> None:
    with pytest.raises(ValueError, match="base_url"):
        BoptestClient("localhost:8000")
    with pytest.raises(ValueError, match="retries"):
        BoptestClient(retries=-1)
    with pytest.raises(ValueError, match="api"):
        BoptestClient(api="cloud")  # type: ignore[arg-type]
    client = BoptestClient()
    assert client.base_url == "http://127.0.0.1:8000"
    assert BoptestClient(api="single").base_url == "http://127.0.0.1:5000"
    with pytest.raises(RuntimeError, match="call select"):
        client.get_name()
    with pytest.raises(TypeError, match="start_time"):
        client.initialize("soon", 0)  # type: ignore[arg-type]
    client.close()


def test_body_serialises_infinity_like_python_json() -> None:
    body = json.dumps({"start_time": -math.inf, "final_time": math.inf})
    assert body == '{"start_time": -Infinity, "final_time": Infinity}'  # " Infinity" tokens


# ----------------------------------------------------------------------------- server limits


def test_idle_tests_time_out(factory: Factory) -> None:
    with BoptestServer(port=0, factory=factory, testcases=["fake_zone"], idle_timeout_s=0.5) as srv:
        with BoptestClient(srv.url, testcase="fake_zone", **FAST) as test:
            emu = factory.last()
            test.advance({})
            time.sleep(0.3)
            test.get_step()  # activity keeps it alive
            time.sleep(0.3)
            assert test.status() == "Running"
            deadline = time.monotonic() + 5
            while not emu.stopped and time.monotonic() < deadline:
                time.sleep(0.05)
            assert emu.stopped  # the reaper stopped it
            with pytest.raises(BoptestTestIdError, match="idle"):
                test.get_name()
        assert test.testid is None  # exit: stop() of an expired test is quiet


def test_busy_tests_are_not_reaped() -> None:
    def slow(name: str) -> Emulator:
        return FakeEmulator(name, advance_delay_s=0.6)

    with BoptestServer(port=0, factory=slow, testcases=["fake_zone"], idle_timeout_s=0.3) as srv:
        with BoptestClient(srv.url, testcase="fake_zone", **FAST) as test:
            assert test.advance({})["time"] == 3600.0  # longer than the idle timeout
            assert test.get_step() == 3600.0  # still alive: idle time counts from the answer


def test_max_tests_limit() -> None:
    with BoptestServer(port=0, factory=Factory(), testcases=["fake_zone"], max_tests=2) as srv:
        a = BoptestClient(srv.url, testcase="fake_zone", **FAST)
        b = BoptestClient(srv.url, testcase="fake_zone", **FAST)
        with BoptestClient(srv.url, **FAST) as c:
            with pytest.raises(BoptestRequestError, match="max_tests") as info:
                c.select("fake_zone")
            assert info.value.status == 503
            a.stop()
            c.select("fake_zone")  # room again
        for client in (a, b):
            client.stop()
            client.close()


def test_concurrent_test_ids_run_in_parallel(server: BoptestServer, factory: Factory) -> None:
    clients = [BoptestClient(server.url, testcase="slow_zone", **FAST) for _ in range(4)]
    emus = factory.built[-4:]
    results: list[float] = []
    errors: list[BaseException] = []

    def run(client: BoptestClient) -> None:
        try:
            results.append(client.advance({"oveHea_u": 0.2, "oveHea_activate": 1})["time"])
        except BaseException as exc:  # noqa: BLE001 - a worker thread's failure fails the test in the main thread
            errors.append(exc)

    t0 = time.monotonic()
    threads = [threading.Thread(target=run, args=(c,)) for c in clients]
    for t in threads:
        t.start()
    for t in threads:
        t.join(10)
    elapsed = time.monotonic() - t0
    assert not errors and results == [3600.0] * 4
    assert elapsed < 4 * 0.2 * 0.9, f"4 tests of 0.2 s took {elapsed:.2f} s: not concurrent"
    assert len({c.testid for c in clients}) == 4 and all(e.max_in_advance == 1 for e in emus)
    for c in clients:
        c.stop()
        c.close()


def test_requests_to_one_test_are_serialised(server: BoptestServer, factory: Factory) -> None:
    with BoptestClient(server.url, testcase="slow_zone", **FAST) as test:
        emu = factory.last()
        times: list[float] = []
        threads = [
            threading.Thread(target=lambda: times.append(test.advance({})["time"]))
            for _ in range(3)
        ]
        t0 = time.monotonic()
        for t in threads:
            t.start()
        for t in threads:
            t.join(10)
        assert time.monotonic() - t0 >= 3 * 0.2 * 0.95
        assert emu.max_in_advance == 1
        assert sorted(times) == [3600.0, 7200.0, 10800.0]


def test_create_app_validates_limits() -> None:
    with pytest.raises(ValueError, match="max_tests"):
        create_app(Factory(), max_tests=0)
    with pytest.raises(ValueError, match="idle_timeout_s"):
        create_app(Factory(), idle_timeout_s=-1)
    with pytest.raises(ValueError, match="testcases"):
        create_app(Factory(), testcases=[])


def test_importing_cases_does_not_import_requests_or_flask() -> None:
    code = (
        "import sys, cases, cases.client, cases.server\n"
        "bad = [m for m in ('requests', 'flask', 'werkzeug', 'urllib3') if m in sys.modules]\n"
        "print(bad)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_command_line_rejects_bad_limits(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--max-tests", "0", "--port", "0"])
    assert info.value.code == 2 and "max_tests" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0 and "--idle-timeout-s" in capsys.readouterr().out


class _HangUpServer:
    """Loopback TCP server that reads each request and closes without answering."""

    def __init__(self) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.sock.settimeout(0.1)
        self.url = f"http://127.0.0.1:{self.sock.getsockname()[1]}"
        self.accepted = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except TimeoutError:
                continue
            with conn:
                self.accepted += 1
                conn.settimeout(2)
                data = b""
                while b"\r\n\r\n" not in data:
                    chunk = conn.recv(65536)
                    if not chunk:
                        break
                    data += chunk

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.sock.close()


def test_advance_is_never_resent_after_a_dropped_connection() -> None:
    hang = _HangUpServer()
    try:
        with BoptestClient(hang.url, testid="t1", retries=2, backoff_s=0.0) as test:
            with pytest.raises(BoptestConnectionError, match="never once sent"):
                test.advance({})
            assert hang.accepted == 1  # POST /advance: sent once, not resent
            with pytest.raises(BoptestConnectionError, match=f"cannot reach BOPTEST at {hang.url}"):
                test.get_step()
            assert hang.accepted == 1 + 3  # GET: the first try and 2 retries
    finally:
        hang.close()


def test_payloads_are_plain_json_with_null_for_non_finite() -> None:
    import numpy as np

    from cases.server import _jsonable

    payload = {"a": float("nan"), "b": [np.float64(1.5), np.inf], "c": np.arange(2), "d": None}
    assert _jsonable(payload) == {"a": None, "b": [1.5, None], "c": [0, 1], "d": None}


# ----------------------------------------------------------------------------- end to end


def test_end_to_end_embedded_bestest_air_matches_in_process() -> None:
    """The real embedded emulator behind the server answers exactly as it does in-process."""
    from cases.emulators import make_emulator

    local = make_emulator("bestest_air")
    with BoptestServer(port=0) as srv:  # default factory: cases.emulators.make_emulator
        with BoptestClient(srv.url, **FAST) as client:
            assert "bestest_air" in client.get_testcases()
            with pytest.raises(BoptestRequestError, match="available: bestest_air"):
                client.select("no_such_case")
        with BoptestClient(srv.url, testcase="bestest_air", **FAST) as remote:
            assert remote.get_name() == local.get_name() == {"name": "bestest_air"}
            assert remote.get_inputs() == local.get_inputs()
            assert remote.get_measurements() == local.get_measurements()
            assert remote.set_step(1800) == local.set_step(1800)
            start, warmup = 10 * 86400.0, 86400.0
            args = (start, warmup, start + 3 * 1800.0)
            assert remote.initialize(*args) == local.initialize(*args)
            assert remote.last_message == local.last_message
            u = {"fcu_oveTSup_u": 400.0, "fcu_oveTSup_activate": 1}  # above maximum: clipped
            with pytest.warns(BoptestWarning, match="above maximum"):
                got = remote.advance(u)
            with pytest.warns(BoptestWarning, match="above maximum"):
                want = local.advance(u)
            assert got == want and remote.last_message == local.last_message
            assert remote.advance({"fcu_oveFan_u": 0.5, "fcu_oveFan_activate": 1}) == local.advance(
                {"fcu_oveFan_u": 0.5, "fcu_oveFan_activate": 1}
            )
            points = ["zon_reaTRooAir_y", "fcu_oveTSup_u"]
            assert remote.get_results(points, -math.inf, math.inf) == local.get_results(
                points, -math.inf, math.inf
            )
            fc = ["TDryBul", "LowerSetp[1]"]
            assert remote.get_forecast(fc, 7200, 1800) == local.get_forecast(fc, 7200, 1800)
            while remote.advance({}):
                pass
            assert remote.last_message == "End of test case scenario time period reached."
            kpis = remote.get_kpis()
            assert set(kpis) == {
                "tdis_tot", "idis_tot", "ener_tot", "cost_tot", "emis_tot",
                "pele_tot", "pgas_tot", "pdih_tot", "time_rat",
            }
            dry = remote.submit("valid_api_key", ["unit_test"], unit_test=True)
            assert dry["payload"]["results"][0]["buildingType"] == {"uid": "bestest_air"}
            assert remote.set_scenario({"electricity_price": "dynamic"})["electricity_price"] == (
                "dynamic"
            )
            assert remote.get_scenario()["electricity_price"] == "dynamic"


def test_end_to_end_concurrent_embedded_tests_are_isolated() -> None:
    """Several bestest_air test ids advanced concurrently each match their in-process twin."""
    from cases.emulators import make_emulator

    plans = [{"fcu_oveFan_u": f, "fcu_oveFan_activate": 1} for f in (0.2, 0.6, 1.0)]
    want = []
    for u in plans:
        emu = make_emulator("bestest_air")
        want.append([emu.advance(u) for _ in range(3)])
    got: list[list[dict[str, float]] | None] = [None] * len(plans)
    errors: list[BaseException] = []
    with BoptestServer(port=0) as srv:
        clients = [BoptestClient(srv.url, testcase="bestest_air", **FAST) for _ in plans]

        def run(i: int) -> None:
            try:
                got[i] = [clients[i].advance(plans[i]) for _ in range(3)]
            except BaseException as exc:  # noqa: BLE001 - a worker thread's failure fails the test in the main thread
                errors.append(exc)

        threads = [threading.Thread(target=run, args=(i,)) for i in range(len(plans))]
        for t in threads:
            t.start()
        for t in threads:
            t.join(30)
        for c in clients:
            c.stop()
            c.close()
    assert not errors
    assert got == want


def test_server_warning_gate_is_reference_counted() -> None:
    import warnings

    from cases.server import _quiet_boptest_warnings

    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        with _quiet_boptest_warnings():
            with _quiet_boptest_warnings():
                warnings.warn("inner", BoptestWarning, stacklevel=2)
            warnings.warn("outer", BoptestWarning, stacklevel=2)
            warnings.warn("other", UserWarning, stacklevel=2)
        warnings.warn("after", BoptestWarning, stacklevel=2)
    assert [str(w.message) for w in seen] == ["other", "after"]


# ----------------------------------------------------------------------------- BOPTEST API points


def _reference_version() -> str:
    """BOPTEST's version file content, as its worker wrote it into the reference submit payload."""
    import cases

    ref = pathlib.Path(cases.__file__).parent / "data" / "bestest_air" / "reference" / "submit.json"
    return str(json.loads(ref.read_text(encoding="utf-8"))["payload"]["results"][0]["boptestVersion"])


def _finished(url: str, http: requests.Session) -> str:
    """A fake test run to its scenario end (two steps); its test id."""
    tid = http.post(f"{url}/testcases/fake_zone/select", timeout=10).json()["testid"]
    body = {"start_time": 0, "warmup_period": 0, "final_time": 7200}
    assert http.put(f"{url}/initialize/{tid}", json=body, timeout=10).status_code == 200
    for _ in range(3):
        if http.post(f"{url}/advance/{tid}", json={}, timeout=10).json()["payload"] == {}:
            return tid
    raise AssertionError("the scenario did not end")


def test_version_is_boptest_version_file_exactly(server: BoptestServer, http: requests.Session) -> None:
    want = _reference_version()
    assert want == "1.0.0-dev\n"  # the trailing newline is part of BOPTEST's answer
    resp = http.get(f"{server.url}/version", timeout=5)
    assert resp.json()["payload"] == {"version": want}
    tid = _finished(server.url, http)
    try:
        body = {"api_key": "valid_api_key", "unit_test": "True", "tag1": "baseline"}
        result = http.post(f"{server.url}/submit/{tid}", json=body, timeout=5).json()["payload"]["payload"]
        assert result["results"][0]["boptestVersion"] == want
    finally:
        http.put(f"{server.url}/stop/{tid}", timeout=10).close()


def test_submit_refuses_more_than_ten_keys_containing_tag(server: BoptestServer, http: requests.Session) -> None:
    tid = _finished(server.url, http)
    try:
        ten = {"api_key": "valid_api_key", "unit_test": "True", **{f"tag{i}": f"t{i}" for i in range(1, 11)}}
        resp = http.post(f"{server.url}/submit/{tid}", json=ten, timeout=5)
        assert resp.status_code == 200
        assert resp.json()["payload"]["payload"]["results"][0]["tags"] == [f"t{i}" for i in range(1, 11)]
        for extra in ({"tag11": "t11"}, {"my_tag": "x"}):  # every key containing "tag" counts
            resp = http.post(f"{server.url}/submit/{tid}", json={**ten, **extra}, timeout=5)
            assert resp.status_code == 400
            assert resp.json() == {"status": 400, "payload": None,
                                   "message": "Invalid number of tags. The limit is 10, but there are 11."}
    finally:
        http.put(f"{server.url}/stop/{tid}", timeout=10).close()


def test_bare_nan_in_advance_names_the_value(server: BoptestServer, http: requests.Session, testid: str) -> None:
    before = http.get(f"{server.url}/step/{testid}", timeout=5).json()
    for body in ('{"oveHea_u": NaN, "oveHea_activate": 1}', '{"oveHea_activate": NaN}'):
        resp = http.post(f"{server.url}/advance/{testid}", data=body, timeout=5,
                         headers={"Content-Type": "application/json"})
        assert resp.status_code == 400
        message = resp.json()["message"]
        key = "oveHea_u" if "oveHea_u" in body else "oveHea_activate"
        assert message.startswith(f"Invalid value NaN for input {key}. NaN is not a number")
        assert "negative" not in message
    assert http.get(f"{server.url}/step/{testid}", timeout=5).json() == before


def test_request_time_limit_answers_500() -> None:
    with pytest.raises(ValueError, match="request_timeout_s"):
        create_app(Factory(), request_timeout_s=0)
    factory = Factory()
    with BoptestServer(port=0, factory=factory, testcases=Factory.names, request_timeout_s=0.05) as srv:
        with requests.Session() as http:
            tid = http.post(f"{srv.url}/testcases/slow_zone/select", timeout=10).json()["testid"]
            resp = http.post(f"{srv.url}/advance/{tid}", json={}, timeout=10)  # the advance takes 0.2 s
            assert resp.status_code == 500
            assert resp.headers["Content-Type"].startswith("text/plain")
            assert resp.text.startswith(f"Timeout while sending command 'advance' to '{tid}'")
            time.sleep(0.3)  # the simulation finishes in the background, as in BOPTEST's worker
            resp = http.get(f"{srv.url}/step/{tid}", timeout=10)
            assert resp.status_code == 200 and factory.last().in_advance == 0
            body = {"point_names": ["zon_T_y"], "start_time": 3600, "final_time": 3600}
            assert http.put(f"{srv.url}/results/{tid}", json=body, timeout=10).json()["payload"]["time"] == [3600.0]


def test_command_line_has_the_request_time_limit(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--request-timeout-s", "0", "--port", "0"])
    assert info.value.code == 2 and "request_timeout_s" in capsys.readouterr().err
