"""The Flask application: options, error pages and the routes of the service and single-test APIs."""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, cast

from cases.server.handlers import TEST_ROUTES, make_caller
from cases.server.registry import (
    DEFAULT_TESTCASES,
    EmulatorFactory,
    LiveTest,
    Registry,
    default_factory,
    default_testcases,
    start_emulator,
    stop_emulator,
)
from cases.server.wire import (
    BOPTEST_VERSION,
    BodyError,
    envelope,
    express_404,
    invalid_testid,
    parse_params,
    plain_json,
    text,
)

if TYPE_CHECKING:
    from flask import Flask, Response

__all__ = [
    "DEFAULT_IDLE_TIMEOUT_S",
    "DEFAULT_MAX_REQUEST_BYTES",
    "DEFAULT_MAX_TESTS",
    "DEFAULT_QUEUE_WAIT_S",
    "DEFAULT_REQUEST_TIMEOUT_S",
    "create_app",
]

DEFAULT_MAX_TESTS = 32
DEFAULT_MAX_REQUEST_BYTES = 1 << 20
DEFAULT_IDLE_TIMEOUT_S = 900.0  # BOPTEST_TIMEOUT
DEFAULT_QUEUE_WAIT_S = 1200.0  # BOPTEST_MESSAGE_TIMEOUT (20 min)
DEFAULT_REQUEST_TIMEOUT_S = 1200.0  # BOPTEST_MESSAGE_TIMEOUT (20 min): then 500
_IBPSA_NAMESPACE = "ibpsa"

Caller = Callable[[LiveTest, str, Any], "Response"]


def _check_options(max_tests: int, max_request_bytes: int, seconds: dict[str, float],
                   single_test_case: str | None) -> None:
    """Clear errors for bad limits (ValueError naming the option)."""
    for label, value in (("max_tests", max_tests), ("max_request_bytes", max_request_bytes)):
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise ValueError(f"{label}: expected an integer >= 1, received {value!r}")
    for label, secs in seconds.items():
        if not isinstance(secs, (int, float)) or isinstance(secs, bool) or not secs > 0:
            raise ValueError(f"{label}: expected a number > 0 (seconds), received {secs!r}")
    if single_test_case is not None and not isinstance(single_test_case, str):
        raise ValueError(f"single_test_case: expected a test-case name or None, received {single_test_case!r}")


def create_app(
    factory: EmulatorFactory | None = None,
    *,
    testcases: Sequence[str] | None = None,
    max_tests: int = DEFAULT_MAX_TESTS,
    max_request_bytes: int = DEFAULT_MAX_REQUEST_BYTES,
    idle_timeout_s: float = DEFAULT_IDLE_TIMEOUT_S,
    queue_wait_s: float = DEFAULT_QUEUE_WAIT_S,
    request_timeout_s: float = DEFAULT_REQUEST_TIMEOUT_S,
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
    request_timeout_s
        How long one request to a test may take (a long ``advance``, or the wait behind one):
        after this the request answers ``500`` in plain text, as BOPTEST's web server does after
        its message timeout (20 minutes, the default); the simulation itself runs to its end.
    single_test_case
        Serve the older single-test-case API (BOPTEST <= v0.6) for this test case instead: no
        test ids in paths and no ``/testcases``, ``/select``, ``/status`` or ``/stop``.
    version
        Version string reported by ``GET /version`` and in the submit payload (default: the
        content of BOPTEST's version file, trailing newline included).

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
    from flask import Flask
    from flask.json.provider import DefaultJSONProvider

    seconds = {"idle_timeout_s": idle_timeout_s, "queue_wait_s": queue_wait_s, "request_timeout_s": request_timeout_s}
    _check_options(max_tests, max_request_bytes, seconds, single_test_case)
    if testcases is None and factory is None:
        testcases = default_testcases()
    names = tuple(DEFAULT_TESTCASES if testcases is None else testcases)
    if not names or not all(isinstance(n, str) and n for n in names):
        raise ValueError(f"testcases: expected non-empty test-case names, received {testcases!r}")
    make = factory if factory is not None else default_factory

    app = Flask("cases.server")
    app.config["MAX_CONTENT_LENGTH"] = max_request_bytes
    cast(DefaultJSONProvider, app.json).sort_keys = False  # Flask's json_provider_class default
    registry = Registry(max_tests=max_tests, idle_timeout_s=float(idle_timeout_s))
    app.extensions["boptest"] = registry
    _error_pages(app, max_request_bytes)
    call = make_caller(float(queue_wait_s), float(request_timeout_s), version)

    @app.get("/version")
    def _version() -> Response:
        return envelope(200, "Queried the version number successfully.", {"version": version})

    if single_test_case is not None:
        _single_routes(app, make, single_test_case, call)
    else:
        _service_routes(app, registry, make, names, call)
    return app


def _error_pages(app: Flask, max_request_bytes: int) -> None:
    """Express's 404 page for unknown routes and methods; body-parser's 413."""
    from flask import request
    from werkzeug.exceptions import HTTPException

    @app.errorhandler(404)
    @app.errorhandler(405)
    def _not_found(_exc: HTTPException) -> Response:
        return express_404(request.method, request.path)

    @app.errorhandler(413)
    def _too_large(_exc: HTTPException) -> Response:
        return text(f"PayloadTooLargeError: request entity too large (limit {max_request_bytes} bytes)", 413)


def _service_routes(app: Flask, registry: Registry, make: EmulatorFactory, names: tuple[str, ...],
                    call: Caller) -> None:
    """Add the BOPTEST-Service routes: test cases, select, status, stop and every test endpoint."""
    from flask import request

    def listing(namespace: str = _IBPSA_NAMESPACE) -> Response:
        if namespace != _IBPSA_NAMESPACE:
            return text("Not Found", 404)
        return plain_json([{"testcaseid": n} for n in names])

    app.add_url_rule("/testcases", "testcases", listing, methods=["GET"])
    app.add_url_rule("/testcases/<namespace>", "testcases_ns", listing, methods=["GET"])

    def select(name: str, namespace: str = _IBPSA_NAMESPACE, asynchronous: bool = False) -> Response:
        if namespace != _IBPSA_NAMESPACE or name not in names:
            return text("Not Found", 404)
        return _select(registry, make, name, asynchronous)

    app.add_url_rule("/testcases/<name>/select", "select", select, methods=["POST"])
    app.add_url_rule("/testcases/<name>/select-async", "select_async", select, methods=["POST"],
                     defaults={"asynchronous": True})
    app.add_url_rule("/testcases/<namespace>/<name>/select", "select_ns", select, methods=["POST"])
    app.add_url_rule("/testcases/<namespace>/<name>/select-async", "select_ns_async", select, methods=["POST"],
                     defaults={"asynchronous": True})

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
        stop_emulator(test)  # waits for a request in flight on this test
        return text("OK", 200)

    def make_view(handler: str) -> Callable[[str], Response]:
        def view(testid: str) -> Response:
            with registry.using(testid) as test:
                if test is None or test.failed is not None:
                    return invalid_testid(testid)
                try:
                    params = parse_params(request)
                except BodyError as exc:
                    return text(str(exc), 400)
                return call(test, handler, params)

        return view

    for method, stem, handler in TEST_ROUTES:
        app.add_url_rule(f"/{stem}/<testid>", endpoint=f"{method.lower()}_{stem}", view_func=make_view(handler),
                         methods=[method])


def _select(registry: Registry, make: EmulatorFactory, name: str, asynchronous: bool) -> Response:
    """``select`` / ``select-async``: register a test and build its emulator (now or in a thread)."""
    test = registry.add(name)
    if test is None:
        resp = text(
            f"Too many tests: {registry.max_tests} tests are running on this server (max_tests); "
            "stop one (PUT /stop/<testid>) or wait for an idle one to time out.",
            503,
        )
        resp.headers["Retry-After"] = "5"
        return resp
    if asynchronous:

        def start_async() -> None:
            start_emulator(test, make)
            if test.failed is not None:
                registry.pop(test.testid)
            elif test.testid not in registry:  # stopped while it was starting
                stop_emulator(test)

        threading.Thread(target=start_async, name=f"boptest-start-{test.testid}", daemon=True).start()
        return plain_json({"testid": test.testid})
    start_emulator(test, make)
    if test.failed is not None:
        registry.pop(test.testid)
        return text(f"Failed to start test case {name}: {test.failed}", 500)
    return plain_json({"testid": test.testid})


def _single_routes(app: Flask, make: EmulatorFactory, name: str, call: Caller) -> None:
    """Routes of the older single-test-case API (no test id in the paths)."""
    from flask import request

    test = LiveTest(testid="", name=name)
    start_emulator(test, make)
    if test.failed is not None:
        raise LookupError(f"single_test_case: could not build test case {name!r}: {test.failed}")
    app.extensions["boptest_single"] = test

    def make_view(handler: str) -> Callable[[], Response]:
        def view() -> Response:
            try:
                params = parse_params(request)
            except BodyError as exc:
                return text(str(exc), 400)
            return call(test, handler, params)

        return view

    for method, stem, handler in TEST_ROUTES:
        app.add_url_rule(f"/{stem}", endpoint=f"{method.lower()}_{stem}", view_func=make_view(handler),
                         methods=[method])
