"""A BOPTEST-compatible HTTP server hosting embedded emulators.

The server speaks the BOPTEST web-service REST API (``ibpsa/project1-boptest``, v1.0.0-dev;
see ``docs/boptest.md`` §1): the same paths, ``{"status", "message", "payload"}`` envelope,
HTTP status codes and error bodies.  Any BOPTEST client -- :class:`cases.client.BoptestClient`,
BOPTEST's own example scripts, a third party's -- can therefore drive the embedded emulators
unchanged.  By default it listens where BOPTEST's local service does, ``127.0.0.1:8000``.

Hosted test cases come from a *factory*, ``Callable[[str], Emulator]`` keyed by test-case name
(default: ``cases.emulators.make_emulator``, imported lazily).  Every ``POST
/testcases/<name>/select`` calls the factory and registers a new test under a fresh UUID
``testid``.  Requests for one test id are serialised by a per-test lock; different test ids run
concurrently on the threads of the WSGI server.  A test that receives no request for
``idle_timeout_s`` seconds is stopped (BOPTEST's ``BOPTEST_TIMEOUT``, 900 s), after which its
test id is invalid.

The older single-test-case API (BOPTEST <= v0.6: one test case per server, no test id in the
paths, port 5000) is available with ``single_test_case=<name>``.

Deviations from the real service (all deliberate):

* ``select`` beyond ``max_tests`` live tests answers ``503`` (plain text) instead of queueing.
* ``POST /submit`` only supports the dry run (``"unit_test": "True"``); a real submission needs
  the BOPTEST dashboard and answers ``501`` with a clear envelope message.
* JSON bodies may carry ``Infinity``/``-Infinity``/``NaN`` tokens anywhere (BOPTEST accepts only
  `` Infinity`` preceded by a space); they reach the emulator as floats, not strings.
* There are no user accounts, private test cases or namespaces other than ``ibpsa``
  (``/users/...`` routes answer 404), no ``/ws`` websocket and no ``/openapi.yaml``.
* Non-finite floats in payloads are sent as ``null``, as Node's ``JSON.stringify`` does.
* ``select-async`` builds the emulator in a thread; requests to a still-``Queued`` test wait
  for it (up to ``queue_wait_s``) instead of queueing in Redis.
* The single-test-case mode answers with the same envelope and parsing as the service; it does
  not reproduce Flask-RESTful's ``{"message": "Unknown arguments: ..."}`` bodies of v0.6.

As in BOPTEST, ``GET /kpi_disaggregated/<testid>`` is an unknown route (404), and an exception
other than :class:`~cases.interface.BoptestError` raised by a hosted emulator answers ``400``
``{"message": "Bad Request", "payload": "<exception text>"}``.  The test registry lives in
memory: run one process (with threads), not several pre-forked workers.

Examples
--------
>>> from cases.server import BoptestServer
>>> with BoptestServer(port=0) as server:          # doctest: +SKIP
...     print(server.url)
http://127.0.0.1:54321
"""

from __future__ import annotations

import argparse
import html
import json
import logging
import math
import signal
import threading
import time
import uuid
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from cases.interface import BoptestError, BoptestWarning, Emulator

if TYPE_CHECKING:
    from flask import Flask, Response
    from werkzeug.serving import BaseWSGIServer

__all__ = [
    "BOPTEST_VERSION",
    "DEFAULT_TESTCASES",
    "BoptestServer",
    "create_app",
    "main",
    "serve",
]

_log = logging.getLogger(__name__)

#: Version reported by ``GET /version`` (the BOPTEST release whose API is mirrored).
BOPTEST_VERSION = "1.0.0-dev"

#: Test cases listed by ``GET /testcases`` when none are given explicitly.
DEFAULT_TESTCASES: tuple[str, ...] = ("bestest_air", "multizone_office_simple_air")

_DEFAULT_MAX_TESTS = 32
_DEFAULT_MAX_REQUEST_BYTES = 1 << 20
_DEFAULT_IDLE_TIMEOUT_S = 900.0
_DEFAULT_QUEUE_WAIT_S = 1200.0  # BOPTEST_MESSAGE_TIMEOUT (20 min)
_IBPSA_NAMESPACE = "ibpsa"

EmulatorFactory = Callable[[str], Emulator]


# --------------------------------------------------------------------------- helpers


def _default_factory(name: str) -> Emulator:
    """Build an embedded emulator through ``cases.emulators.make_emulator`` (lazy import)."""
    try:
        from cases.emulators import make_emulator  # type: ignore[attr-defined]
    except ImportError as exc:  # pragma: no cover - depends on the emulator package state
        raise LookupError(
            "no emulator factory: cases.emulators.make_emulator is not available "
            f"({exc}); pass factory=... to create_app"
        ) from exc
    return make_emulator(name)


def _default_testcases() -> tuple[str, ...]:
    """Test cases with embedded physics (``cases.emulators.available_emulators``), if any."""
    try:
        from cases.emulators import available_emulators  # type: ignore[attr-defined]

        names = tuple(available_emulators())
    except ImportError:  # pragma: no cover - depends on the emulator package state
        return DEFAULT_TESTCASES
    return names or DEFAULT_TESTCASES


def _jsonable(obj: Any) -> Any:
    """Convert a payload to plain JSON types; non-finite floats become ``None`` (like Node)."""
    if obj is None or isinstance(obj, (str, bool, int)):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    tolist = getattr(obj, "tolist", None)  # numpy scalars and arrays, without importing numpy
    if callable(tolist):
        return _jsonable(tolist())
    if isinstance(obj, (set, frozenset)):
        return [_jsonable(v) for v in sorted(obj, key=str)]
    return str(obj)


_WARN_GATE_LOCK = threading.Lock()
_WARN_GATE_DEPTH = 0
_WARN_GATE_ENTRY: tuple[Any, ...] = ("ignore", None, BoptestWarning, None, 0)


@contextmanager
def _quiet_boptest_warnings() -> Iterator[None]:
    """Ignore :class:`BoptestWarning` while hosted emulator calls are running.

    The server reports warnings in the envelope ``message`` (the emulator's ``last_message``);
    emitting them in a server thread would only print them, or, under ``-W error``, abort the
    request halfway.  ``warnings.catch_warnings`` is not thread-safe, so one shared filter is
    installed while at least one call is in flight (process-wide, reference counted).
    """
    global _WARN_GATE_DEPTH
    with _WARN_GATE_LOCK:
        if _WARN_GATE_DEPTH == 0:
            warnings.filterwarnings("ignore", category=BoptestWarning)  # == _WARN_GATE_ENTRY
        _WARN_GATE_DEPTH += 1
    try:
        yield
    finally:
        with _WARN_GATE_LOCK:
            _WARN_GATE_DEPTH -= 1
            if _WARN_GATE_DEPTH == 0:
                try:
                    warnings.filters.remove(_WARN_GATE_ENTRY)  # type: ignore[arg-type]
                except ValueError:  # filters were replaced meanwhile (catch_warnings elsewhere)
                    pass
                mutated = getattr(warnings, "_filters_mutated", None)  # invalidates caches
                if callable(mutated):
                    mutated()


class _BodyError(Exception):
    """The request body could not be parsed (Express ``body-parser`` answers 400)."""


def _parse_params(request: Any) -> Any:
    """Return the request parameters as BOPTEST's web server would see them.

    JSON bodies (``application/json``) are parsed accepting ``Infinity``/``-Infinity``/``NaN``;
    form-urlencoded bodies give strings (a repeated key or ``key[]`` gives a list); any other or
    missing content type gives an empty dict.
    """
    mimetype = request.mimetype or ""
    if mimetype == "application/json" or mimetype.endswith("+json"):
        raw = request.get_data(cache=True, as_text=True)
        if not raw.strip():
            return {}
        try:
            return json.loads(raw)
        except ValueError as exc:
            raise _BodyError(f"SyntaxError: {exc}") from exc
    if mimetype == "application/x-www-form-urlencoded":
        out: dict[str, Any] = {}
        for key in request.form.keys():
            values = request.form.getlist(key)
            if key.endswith("[]"):
                out[key[:-2]] = list(values)
            else:
                out[key] = list(values) if len(values) > 1 else values[0]
        return out
    return {}


def _point_names(value: Any) -> Any:
    """Wrap a single point name into a list, as BOPTEST's web server does."""
    return [value] if isinstance(value, str) else value


# BOPTEST worker handlers: (Emulator method name, how the worker maps params to arguments).
def _h_initialize(emu: Emulator, p: Mapping[str, Any]) -> Any:
    return emu.initialize(p["start_time"], p["warmup_period"], p.get("final_time"))


def _h_advance(emu: Emulator, p: Mapping[str, Any]) -> Any:
    return emu.advance(dict(p))


def _h_results(emu: Emulator, p: Mapping[str, Any]) -> Any:
    return emu.get_results(_point_names(p["point_names"]), p["start_time"], p["final_time"])


def _h_forecast(emu: Emulator, p: Mapping[str, Any]) -> Any:
    return emu.get_forecast(_point_names(p["point_names"]), p["horizon"], p["interval"])


_HANDLERS: dict[str, Callable[[Emulator, Mapping[str, Any]], Any]] = {
    "get_name": lambda emu, p: emu.get_name(),
    "get_inputs": lambda emu, p: emu.get_inputs(),
    "get_measurements": lambda emu, p: emu.get_measurements(),
    "get_forecast_points": lambda emu, p: emu.get_forecast_points(),
    "get_step": lambda emu, p: emu.get_step(),
    "set_step": lambda emu, p: emu.set_step(p["step"]),
    "initialize": _h_initialize,
    "advance": _h_advance,
    "get_results": _h_results,
    "get_forecast": _h_forecast,
    "get_scenario": lambda emu, p: emu.get_scenario(),
    "set_scenario": lambda emu, p: emu.set_scenario(dict(p)),
    "get_kpis": lambda emu, p: emu.get_kpis(),
}

# (method, path stem, worker handler) for every test-specific endpoint.
_TEST_ROUTES: tuple[tuple[str, str, str], ...] = (
    ("GET", "name", "get_name"),
    ("GET", "inputs", "get_inputs"),
    ("GET", "measurements", "get_measurements"),
    ("GET", "forecast_points", "get_forecast_points"),
    ("GET", "step", "get_step"),
    ("PUT", "step", "set_step"),
    ("PUT", "initialize", "initialize"),
    ("POST", "advance", "advance"),
    ("PUT", "results", "get_results"),
    ("PUT", "forecast", "get_forecast"),
    ("GET", "scenario", "get_scenario"),
    ("PUT", "scenario", "set_scenario"),
    ("GET", "kpi", "get_kpis"),
    ("POST", "submit", "post_results_to_dashboard"),
)


# --------------------------------------------------------------------------- test registry


@dataclass
class _Test:
    """One live test: its emulator, lock and bookkeeping."""

    testid: str
    name: str
    emulator: Emulator | None = None
    lock: threading.Lock = field(default_factory=threading.Lock)
    ready: threading.Event = field(default_factory=threading.Event)
    last_used: float = field(default_factory=time.monotonic)
    busy: int = 0
    scenario_end: bool = False
    failed: str | None = None

    @property
    def status(self) -> str:
        return "Running" if self.ready.is_set() and self.emulator is not None else "Queued"


class _Registry:
    """Thread-safe map ``testid -> _Test`` with a size limit and idle reaping."""

    def __init__(self, max_tests: int, idle_timeout_s: float) -> None:
        self.max_tests = max_tests
        self.idle_timeout_s = idle_timeout_s
        self._tests: dict[str, _Test] = {}
        self._lock = threading.Lock()

    def __len__(self) -> int:
        with self._lock:
            return len(self._tests)

    def reap(self) -> list[_Test]:
        """Remove and stop every idle test; return them."""
        now = time.monotonic()
        with self._lock:
            expired = [
                t
                for t in self._tests.values()
                if t.busy == 0 and t.ready.is_set() and now - t.last_used > self.idle_timeout_s
            ]
            for t in expired:
                del self._tests[t.testid]
        for t in expired:
            _log.info("test %s (%s) stopped after %.0f s idle", t.testid, t.name, now - t.last_used)
            _stop_emulator(t)
        return expired

    def add(self, name: str) -> _Test | None:
        """Register a new (queued) test, or return ``None`` when ``max_tests`` are live."""
        self.reap()
        with self._lock:
            if len(self._tests) >= self.max_tests:
                return None
            test = _Test(testid=str(uuid.uuid4()), name=name)
            self._tests[test.testid] = test
            return test

    def get(self, testid: str) -> _Test | None:
        self.reap()
        with self._lock:
            test = self._tests.get(testid)
            if test is not None:
                test.last_used = time.monotonic()
            return test

    @contextmanager
    def using(self, testid: str) -> Iterator[_Test | None]:
        """Hold a test as busy (not reapable) for the duration of a request."""
        self.reap()
        with self._lock:
            test = self._tests.get(testid)
            if test is not None:
                test.busy += 1
                test.last_used = time.monotonic()
        try:
            yield test
        finally:
            if test is not None:
                with self._lock:
                    test.busy -= 1
                    test.last_used = time.monotonic()

    def __contains__(self, testid: object) -> bool:
        with self._lock:
            return testid in self._tests

    def pop(self, testid: str) -> _Test | None:
        with self._lock:
            return self._tests.pop(testid, None)

    def pop_all(self) -> list[_Test]:
        with self._lock:
            tests = list(self._tests.values())
            self._tests.clear()
            return tests


def _stop_emulator(test: _Test) -> None:
    """Call the emulator's ``stop`` once no request holds the test; never raise."""
    with test.lock:
        emu, test.emulator = test.emulator, None
        if emu is None:
            return
        try:
            with _quiet_boptest_warnings():
                emu.stop()
        except Exception:  # noqa: BLE001 - a failing stop must not take the server down
            _log.exception("stop() of test %s (%s) failed", test.testid, test.name)


def _start_emulator(test: _Test, factory: EmulatorFactory) -> None:
    """Build the emulator of a queued test (the BOPTEST worker's start-up)."""
    try:
        with _quiet_boptest_warnings():
            test.emulator = factory(test.name)
    except Exception as exc:  # noqa: BLE001 - reported to the client
        test.failed = f"{type(exc).__name__}: {exc}"
        _log.exception("could not start test case %s", test.name)
    finally:
        test.last_used = time.monotonic()
        test.ready.set()


# --------------------------------------------------------------------------- app factory


def create_app(
    factory: EmulatorFactory | None = None,
    *,
    testcases: Sequence[str] | None = None,
    max_tests: int = _DEFAULT_MAX_TESTS,
    max_request_bytes: int = _DEFAULT_MAX_REQUEST_BYTES,
    idle_timeout_s: float = _DEFAULT_IDLE_TIMEOUT_S,
    queue_wait_s: float = _DEFAULT_QUEUE_WAIT_S,
    single_test_case: str | None = None,
    version: str = BOPTEST_VERSION,
) -> Flask:
    """Build the Flask application serving the BOPTEST REST API.

    Parameters
    ----------
    factory
        ``Callable[[str], Emulator]`` that builds a fresh test of the named test case; called
        once per ``select``.  Default: ``cases.emulators.make_emulator`` (imported lazily).
    testcases
        Names listed by ``GET /testcases`` and accepted by ``select``; any other name answers
        ``404``.  Default: with the default factory, the test cases that have embedded physics
        (``cases.emulators.available_emulators()``); otherwise :data:`DEFAULT_TESTCASES`.
    max_tests
        Maximum number of live (queued or running) tests; ``select`` beyond it answers ``503``.
    max_request_bytes
        Largest accepted request body; larger ones answer ``413``.
    idle_timeout_s
        A test with no request for this long is stopped and its test id becomes invalid.
    queue_wait_s
        How long a request to a test still starting (``select-async``) waits for it.
    single_test_case
        Serve the older single-test-case API (BOPTEST <= v0.6) for this test case instead: no
        test ids in paths and no ``/testcases``, ``/select``, ``/status`` or ``/stop``.
    version
        Version string reported by ``GET /version``.

    Returns
    -------
    flask.Flask
        The WSGI application; its ``extensions["boptest"]`` holds the internal test registry.

    Raises
    ------
    ValueError
        If a limit is not positive or ``testcases`` is empty.

    Examples
    --------
    >>> from cases.server import create_app
    >>> app = create_app(factory=my_factory, testcases=["bestest_air"])   # doctest: +SKIP
    >>> app.test_client().get("/testcases").get_json()                    # doctest: +SKIP
    [{'testcaseid': 'bestest_air'}]
    """
    from flask import Flask, Response, request
    from werkzeug.exceptions import HTTPException

    if not isinstance(max_tests, int) or isinstance(max_tests, bool) or max_tests < 1:
        raise ValueError(f"max_tests: expected an integer >= 1, received {max_tests!r}")
    if (
        not isinstance(max_request_bytes, int)
        or isinstance(max_request_bytes, bool)
        or max_request_bytes < 1
    ):
        raise ValueError(
            f"max_request_bytes: expected an integer >= 1, received {max_request_bytes!r}"
        )
    for label, value in (("idle_timeout_s", idle_timeout_s), ("queue_wait_s", queue_wait_s)):
        if not isinstance(value, (int, float)) or not value > 0:
            raise ValueError(f"{label}: expected a number > 0 (seconds), received {value!r}")
    if testcases is None and factory is None:
        testcases = _default_testcases()
    names = tuple(DEFAULT_TESTCASES if testcases is None else testcases)
    if not names or not all(isinstance(n, str) and n for n in names):
        raise ValueError(f"testcases: expected non-empty test-case names, received {testcases!r}")
    if single_test_case is not None and not isinstance(single_test_case, str):
        raise ValueError(
            f"single_test_case: expected a test-case name or None, received {single_test_case!r}"
        )
    make = factory if factory is not None else _default_factory

    app = Flask(__name__)
    app.config["MAX_CONTENT_LENGTH"] = max_request_bytes
    app.json.sort_keys = False  # type: ignore[attr-defined]
    registry = _Registry(max_tests=max_tests, idle_timeout_s=float(idle_timeout_s))
    app.extensions["boptest"] = registry

    # ---------------------------------------------------------------- responses
    def envelope(status: int, message: str, payload: Any) -> Response:
        body = json.dumps(
            {"status": status, "message": message, "payload": _jsonable(payload)},
            allow_nan=False,
        )
        http = status if 100 <= status <= 599 else 500
        return Response(body, status=http, mimetype="application/json")

    def plain_json(obj: Any, status: int = 200) -> Response:
        body = json.dumps(_jsonable(obj), allow_nan=False)
        return Response(body, status=status, mimetype="application/json")

    def text(body: str, status: int) -> Response:
        return Response(body, status=status, mimetype="text/plain")

    def invalid_testid(testid: str) -> Response:
        return plain_json(
            {
                "errors": [
                    {
                        "value": testid,
                        "msg": f"Invalid testid: {testid}",
                        "param": "testid",
                        "location": "params",
                    }
                ]
            },
            400,
        )

    def express_404() -> Response:
        path = html.escape(request.path)
        body = (
            '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
            f"<title>Error</title>\n</head>\n<body>\n<pre>Cannot {request.method} {path}</pre>\n"
            "</body>\n</html>\n"
        )
        return Response(body, status=404, mimetype="text/html")

    @app.errorhandler(404)
    @app.errorhandler(405)
    def _not_found(_exc: HTTPException) -> Response:
        return express_404()

    @app.errorhandler(413)
    def _too_large(_exc: HTTPException) -> Response:
        return text(
            f"PayloadTooLargeError: request entity too large (limit {max_request_bytes} bytes)",
            413,
        )

    # ---------------------------------------------------------------- worker calls
    def call(test: _Test, handler: str, params: Any) -> Response:
        """Run one BOPTEST worker handler on a test under its lock; build the envelope."""
        if not test.ready.wait(timeout=queue_wait_s):
            return text(f"Timeout waiting for test: {test.testid} to reach status: Running", 500)
        if not isinstance(params, Mapping):
            return envelope(
                400,
                "Bad Request",
                f"request body must be a JSON object, received {type(params).__name__}",
            )
        with test.lock:
            emu = test.emulator
            if emu is None:  # stopped (or failed to start) while we waited
                return invalid_testid(test.testid)
            try:
                with _quiet_boptest_warnings():
                    if handler == "post_results_to_dashboard":
                        payload = submit(test, emu, params)
                    else:
                        payload = _HANDLERS[handler](emu, params)
            except BoptestError as exc:
                return envelope(exc.status, exc.message, exc.payload)
            except Exception as exc:  # noqa: BLE001 - BOPTEST answers 400 "Bad Request"
                _log.debug("handler %s of test %s raised", handler, test.testid, exc_info=True)
                return envelope(400, "Bad Request", str(exc))
            if handler == "advance":
                test.scenario_end = test.scenario_end or payload == {}
            elif handler in ("initialize", "set_scenario"):
                test.scenario_end = False
            message = str(getattr(emu, "last_message", "") or "")
            return envelope(200, message, payload)

    def submit(test: _Test, emu: Emulator, params: Mapping[str, Any]) -> Any:
        """``POST /submit``: the dry run of ``post_results_to_dashboard``."""
        tags = params.get("tags")
        if tags is None:
            tags = [params[f"tag{i}"] for i in range(1, 11) if params.get(f"tag{i}") is not None]
        api_key = params["api_key"]
        unit_test = str(params.get("unit_test", "False")).lower() == "true"
        native = getattr(emu, "post_results_to_dashboard", None)
        if callable(native):
            return native(api_key, tags, unit_test)
        ended = bool(getattr(emu, "scenario_end", False)) or test.scenario_end
        if not ended:
            raise BoptestError(
                500,
                "Formal test scenario, including time period, has not been completed.  "
                "Initialize a test scenario using the PUT /scenario API and run it to "
                "completion before submitting results to dashboard.",
            )
        if not isinstance(api_key, str):
            raise BoptestError(
                400,
                "Invalid type for input api_key. It must be a string, but is a "
                f"{type(api_key)}.",
            )
        if not isinstance(tags, list):
            raise BoptestError(
                400,
                "Invalid type for input tags. It must be a list of strings, but is a "
                f"{type(tags)}.",
            )
        if len(tags) > 10:
            raise BoptestError(
                400, f"Invalid number of tags. The limit is 10, but there are {len(tags)}."
            )
        for tag in tags:
            if not isinstance(tag, str):
                raise BoptestError(
                    400,
                    "Invalid type for one of the tag inputs. They must be strings, but one is a "
                    f"{type(tag)}.",
                )
        if not unit_test:
            raise BoptestError(
                501,
                "Submitting results to the BOPTEST dashboard is not supported by this server "
                '(embedded emulators, no network access); use "unit_test": "True" for a dry run.',
            )
        scenario = dict(emu.get_scenario())
        period = scenario.get("time_period")
        if isinstance(period, Mapping):  # defensive: some emulators echo the init state
            scenario["time_period"] = None
        camel = {_camel(k): ("none" if v is None else v) for k, v in scenario.items()}
        results = {
            "dateRun": time.strftime("%Y-%m-%d %H:%M:%S+00:00", time.gmtime()),
            "boptestVersion": version,
            "controlStep": str(float(emu.get_step())),
            "kpis": emu.get_kpis(),
            "scenario": camel,
            "buildingType": {"uid": emu.get_name()["name"]},
            "uid": str(uuid.uuid4()),
            "isShared": True,
            "account": {"apiKey": api_key},
            "tags": tags,
        }
        emu.last_message = "/submit API run in unit test mode"
        return {
            "dash_url": "https://dashboard.boptest.net//api/results",
            "payload": {"results": [results]},
        }

    # ---------------------------------------------------------------- common routes
    @app.get("/version")
    def _version() -> Response:
        return envelope(200, "Queried the version number successfully.", {"version": version})

    if single_test_case is not None:
        _register_single(app, make, single_test_case, call)
        return app

    # ---------------------------------------------------------------- service routes
    @app.get("/testcases")
    def _testcases() -> Response:
        return plain_json([{"testcaseid": n} for n in names])

    @app.get("/testcases/<namespace>")
    def _testcases_ns(namespace: str) -> Response:
        if namespace != _IBPSA_NAMESPACE:
            return text("Not Found", 404)
        return plain_json([{"testcaseid": n} for n in names])

    def select(name: str, asynchronous: bool) -> Response:
        if name not in names:
            return text("Not Found", 404)
        test = registry.add(name)
        if test is None:
            resp = text(
                f"Too many tests: {max_tests} tests are running on this server (max_tests); "
                "stop one (PUT /stop/<testid>) or wait for an idle one to time out.",
                503,
            )
            resp.headers["Retry-After"] = "5"
            return resp
        if asynchronous:

            def start_async() -> None:
                _start_emulator(test, make)
                if test.failed is not None:
                    registry.pop(test.testid)
                elif test.testid not in registry:  # stopped while it was starting
                    _stop_emulator(test)

            threading.Thread(
                target=start_async, name=f"boptest-start-{test.testid}", daemon=True
            ).start()
            return plain_json({"testid": test.testid})
        _start_emulator(test, make)
        if test.failed is not None:
            registry.pop(test.testid)
            return text(f"Failed to start test case {name}: {test.failed}", 500)
        return plain_json({"testid": test.testid})

    @app.post("/testcases/<name>/select")
    def _select(name: str) -> Response:
        return select(name, asynchronous=False)

    @app.post("/testcases/<name>/select-async")
    def _select_async(name: str) -> Response:
        return select(name, asynchronous=True)

    @app.post("/testcases/<namespace>/<name>/select")
    def _select_ns(namespace: str, name: str) -> Response:
        if namespace != _IBPSA_NAMESPACE:
            return text("Not Found", 404)
        return select(name, asynchronous=False)

    @app.post("/testcases/<namespace>/<name>/select-async")
    def _select_ns_async(namespace: str, name: str) -> Response:
        if namespace != _IBPSA_NAMESPACE:
            return text("Not Found", 404)
        return select(name, asynchronous=True)

    @app.get("/status/<testid>")
    def _status(testid: str) -> Response:
        test = registry.get(testid)
        if test is None or test.failed is not None:
            return invalid_testid(testid)
        return plain_json(test.status)

    @app.put("/stop/<testid>")
    def _stop(testid: str) -> Response:
        test = registry.pop(testid)
        if test is None:
            return invalid_testid(testid)
        _stop_emulator(test)  # waits for a request in flight on this test
        return text("OK", 200)

    def make_view(handler: str) -> Callable[[str], Response]:
        def view(testid: str) -> Response:
            with registry.using(testid) as test:
                if test is None or test.failed is not None:
                    return invalid_testid(testid)
                try:
                    params = _parse_params(request)
                except _BodyError as exc:
                    return text(str(exc), 400)
                return call(test, handler, params)

        return view

    for method, stem, handler in _TEST_ROUTES:
        app.add_url_rule(
            f"/{stem}/<testid>",
            endpoint=f"{method.lower()}_{stem}",
            view_func=make_view(handler),
            methods=[method],
        )
    return app


def _register_single(
    app: Flask,
    make: EmulatorFactory,
    name: str,
    call: Callable[[_Test, str, Any], Response],
) -> None:
    """Routes of the older single-test-case API (no test id in the paths)."""
    from flask import Response, request

    test = _Test(testid="", name=name)
    _start_emulator(test, make)
    if test.failed is not None:
        raise LookupError(f"single_test_case: could not build test case {name!r}: {test.failed}")
    app.extensions["boptest_single"] = test

    def make_view(handler: str) -> Callable[[], Response]:
        def view() -> Response:
            try:
                params = _parse_params(request)
            except _BodyError as exc:
                return Response(str(exc), status=400, mimetype="text/plain")
            return call(test, handler, params)

        return view

    for method, stem, handler in _TEST_ROUTES:
        app.add_url_rule(
            f"/{stem}",
            endpoint=f"{method.lower()}_{stem}",
            view_func=make_view(handler),
            methods=[method],
        )


# --------------------------------------------------------------------------- running


class BoptestServer:
    """Run the BOPTEST-compatible API on a threaded WSGI server in a background thread.

    Parameters
    ----------
    host, port
        Where to listen; default ``127.0.0.1:8000`` (BOPTEST's local service).  ``port=0``
        picks a free ephemeral port (see :attr:`port`).
    factory, testcases, max_tests, max_request_bytes, idle_timeout_s, queue_wait_s, single_test_case
        As for :func:`create_app`.
    quiet
        Do not log one line per request.

    Examples
    --------
    >>> from cases.server import BoptestServer
    >>> from cases.client import BoptestClient
    >>> with BoptestServer(port=0) as server:                       # doctest: +SKIP
    ...     with BoptestClient(server.url, testcase="bestest_air") as test:
    ...         state = test.advance({})
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 8000,
        *,
        factory: EmulatorFactory | None = None,
        testcases: Sequence[str] | None = None,
        max_tests: int = _DEFAULT_MAX_TESTS,
        max_request_bytes: int = _DEFAULT_MAX_REQUEST_BYTES,
        idle_timeout_s: float = _DEFAULT_IDLE_TIMEOUT_S,
        queue_wait_s: float = _DEFAULT_QUEUE_WAIT_S,
        single_test_case: str | None = None,
        quiet: bool = True,
    ) -> None:
        if not isinstance(port, int) or isinstance(port, bool) or not 0 <= port <= 65535:
            raise ValueError(f"port: expected an integer in [0, 65535], received {port!r}")
        self.app = create_app(
            factory,
            testcases=testcases,
            max_tests=max_tests,
            max_request_bytes=max_request_bytes,
            idle_timeout_s=idle_timeout_s,
            queue_wait_s=queue_wait_s,
            single_test_case=single_test_case,
        )
        self.host = host
        self._requested_port = port
        self._quiet = quiet
        self._idle_timeout_s = float(idle_timeout_s)
        self._server: BaseWSGIServer | None = None
        self._thread: threading.Thread | None = None
        self._reaper: threading.Thread | None = None
        self._stopping = threading.Event()

    @property
    def port(self) -> int:
        """The port actually bound (meaningful once started)."""
        if self._server is None:
            return self._requested_port
        return int(self._server.server_port)

    @property
    def url(self) -> str:
        """Base URL of the running server, e.g. ``"http://127.0.0.1:8000"``."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}"

    def _make_server(self) -> BaseWSGIServer:
        from werkzeug.serving import WSGIRequestHandler, make_server

        quiet = self._quiet

        class _Handler(WSGIRequestHandler):
            def log_request(self, code: int | str = "-", size: int | str = "-") -> None:
                if not quiet:
                    super().log_request(code, size)

        return make_server(self.host, self._requested_port, self.app, threaded=True,
                           request_handler=_Handler)

    def _reap_loop(self) -> None:
        registry: _Registry = self.app.extensions["boptest"]
        interval = min(max(self._idle_timeout_s / 4.0, 0.05), 30.0)
        while not self._stopping.wait(interval):
            try:
                registry.reap()
            except Exception:  # noqa: BLE001
                _log.exception("idle reaper failed")

    def start(self) -> BoptestServer:
        """Bind the socket and serve in a daemon thread; return ``self``."""
        if self._server is not None:
            raise RuntimeError(f"server already running at {self.url}")
        self._stopping.clear()
        self._server = self._make_server()
        self._thread = threading.Thread(
            target=self._server.serve_forever, args=(0.1,), name="boptest-server", daemon=True
        )
        self._thread.start()
        if "boptest" in self.app.extensions:
            self._reaper = threading.Thread(
                target=self._reap_loop, name="boptest-reaper", daemon=True
            )
            self._reaper.start()
        return self

    def serve_forever(self) -> None:
        """Serve in the calling thread until interrupted (Ctrl-C), then stop every test."""
        if self._server is not None:
            raise RuntimeError(f"server already running at {self.url}")
        self._server = self._make_server()
        self._reaper = threading.Thread(target=self._reap_loop, name="boptest-reaper", daemon=True)
        self._reaper.start()
        _log.info("BOPTEST-compatible server (embedded emulators) listening on %s", self.url)
        try:
            self._server.serve_forever()
        except KeyboardInterrupt:
            pass
        finally:
            self._shutdown(in_thread=False)

    def stop(self) -> None:
        """Stop serving, close the socket and stop every live test."""
        self._shutdown(in_thread=True)

    def _shutdown(self, in_thread: bool) -> None:
        self._stopping.set()
        server, self._server = self._server, None
        if server is not None:
            if in_thread:
                server.shutdown()
            server.server_close()
        if self._thread is not None:
            self._thread.join(timeout=10)
            self._thread = None
        if self._reaper is not None:
            self._reaper.join(timeout=10)
            self._reaper = None
        registry: _Registry | None = self.app.extensions.get("boptest")
        tests = registry.pop_all() if registry is not None else []
        single: _Test | None = self.app.extensions.get("boptest_single")
        if single is not None:
            tests.append(single)
        for test in tests:
            _stop_emulator(test)

    def __enter__(self) -> BoptestServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def serve(
    host: str = "127.0.0.1",
    port: int = 8000,
    *,
    factory: EmulatorFactory | None = None,
    testcases: Sequence[str] | None = None,
    max_tests: int = _DEFAULT_MAX_TESTS,
    max_request_bytes: int = _DEFAULT_MAX_REQUEST_BYTES,
    idle_timeout_s: float = _DEFAULT_IDLE_TIMEOUT_S,
    single_test_case: str | None = None,
    quiet: bool = False,
) -> None:
    """Serve the BOPTEST API in the foreground until Ctrl-C.

    Parameters are those of :class:`BoptestServer`.  The default address
    ``127.0.0.1:8000`` is BOPTEST's local service, so existing BOPTEST scripts work unchanged.

    Examples
    --------
    >>> from cases.server import serve
    >>> serve()                     # doctest: +SKIP  (blocks; BOPTEST scripts now work)
    """
    server = BoptestServer(
        host,
        port,
        factory=factory,
        testcases=testcases,
        max_tests=max_tests,
        max_request_bytes=max_request_bytes,
        idle_timeout_s=idle_timeout_s,
        single_test_case=single_test_case,
        quiet=quiet,
    )
    server.serve_forever()


def _camel(key: str) -> str:
    head, *rest = key.split("_")
    return head + "".join(part.title() for part in rest)


def main(argv: Sequence[str] | None = None, *, prog: str = "python -m cases.server",
         epilog: str | None = None) -> int:
    """Command-line entry point: ``python -m cases.server [--host H] [--port P] ...``.

    ``prog`` and ``epilog`` only change the usage and help texts (``qpmpc serve`` reuses this).
    """
    parser = argparse.ArgumentParser(
        prog=prog,
        description="BOPTEST-compatible REST server hosting qpmpc's embedded emulators.",
        epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter if epilog else argparse.HelpFormatter,
    )
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=8000, help="port (default 8000, as BOPTEST)")
    parser.add_argument("--max-tests", type=int, default=_DEFAULT_MAX_TESTS,
                        help=f"maximum number of live tests (default {_DEFAULT_MAX_TESTS})")
    parser.add_argument("--idle-timeout-s", type=float, default=_DEFAULT_IDLE_TIMEOUT_S,
                        help="stop tests idle for this many seconds (default 900, BOPTEST_TIMEOUT)")
    parser.add_argument("--max-request-bytes", type=int, default=_DEFAULT_MAX_REQUEST_BYTES,
                        help="largest accepted request body in bytes (default 1 MiB)")
    parser.add_argument("--single-test-case", default=None, metavar="NAME",
                        help="serve the old single-test-case API (BOPTEST <= v0.6) for NAME")
    parser.add_argument("--testcase", action="append", default=None, metavar="NAME",
                        help="test case to offer (repeatable; default: all embedded ones)")
    parser.add_argument("--quiet", action="store_true", help="do not log every request")
    args = parser.parse_args(argv)
    try:
        server = BoptestServer(
            args.host,
            args.port,
            testcases=args.testcase,
            max_tests=args.max_tests,
            max_request_bytes=args.max_request_bytes,
            idle_timeout_s=args.idle_timeout_s,
            single_test_case=args.single_test_case,
            quiet=args.quiet,
        )
    except (ValueError, LookupError) as exc:
        parser.error(str(exc))
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")

    def _terminate(signum: int, frame: object) -> None:
        raise KeyboardInterrupt  # stop serving and stop every test, as on Ctrl-C

    signal.signal(signal.SIGTERM, _terminate)
    try:
        server.serve_forever()
    except OSError as exc:  # e.g. address already in use
        parser.error(f"cannot listen on {args.host}:{args.port}: {exc}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
