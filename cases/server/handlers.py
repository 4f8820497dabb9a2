"""The BOPTEST worker's side: one handler per endpoint, run on a test under its lock.

:func:`make_caller` returns the function every route calls: it waits for a queued test, runs
the handler on a worker thread under the test's lock, and gives up after ``request_timeout_s``
with BOPTEST's 500 (the web server's message timeout, 20 minutes by default) while the
simulation finishes in the background, as BOPTEST's worker does.
"""

from __future__ import annotations

import logging
import math
import threading
import time
import uuid
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

from cases.interface import BoptestError, Emulator
from cases.server.registry import LiveTest, quiet_boptest_warnings
from cases.server.wire import envelope, invalid_testid, point_names, text

if TYPE_CHECKING:
    from flask import Response

__all__ = ["HANDLERS", "MAX_TAGS", "TEST_ROUTES", "make_caller", "submit"]

_log = logging.getLogger("cases.server")

#: Most tags ``POST /submit`` accepts (BOPTEST counts every body key containing "tag").
MAX_TAGS = 10


def _h_initialize(emu: Emulator, p: Mapping[str, Any]) -> Any:
    return emu.initialize(p["start_time"], p["warmup_period"], p.get("final_time"))


def _h_advance(emu: Emulator, p: Mapping[str, Any]) -> Any:
    for key, value in p.items():
        if isinstance(value, float) and math.isnan(value):
            # a bare NaN token (BOPTEST's JSON parser refuses it; this server parses it)
            raise BoptestError(400, f"Invalid value NaN for input {key}. NaN is not a number: the value must be "
                                    "a finite float, an integer, or a string able to be converted to one.")
    return emu.advance(dict(p))


def _h_results(emu: Emulator, p: Mapping[str, Any]) -> Any:
    return emu.get_results(point_names(p["point_names"]), p["start_time"], p["final_time"])


def _h_forecast(emu: Emulator, p: Mapping[str, Any]) -> Any:
    return emu.get_forecast(point_names(p["point_names"]), p["horizon"], p["interval"])


#: BOPTEST worker handlers: how the worker maps request parameters to the Emulator's methods.
HANDLERS: dict[str, Callable[[Emulator, Mapping[str, Any]], Any]] = {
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

#: (method, path stem, worker handler) for every test-specific endpoint.
TEST_ROUTES: tuple[tuple[str, str, str], ...] = (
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


def _camel(key: str) -> str:
    head, *rest = key.split("_")
    return head + "".join(part.title() for part in rest)


def _tags(params: Mapping[str, Any]) -> Any:
    """Return the submitted tags.

    These are the value of every key containing "tag" (as BOPTEST counts them), but ``None`` values;
    a list under ``tags`` as the only such key is taken as the list of tags.
    """
    keys = [k for k in params if "tag" in k]
    if keys == ["tags"] and isinstance(params["tags"], list):
        return params["tags"]
    return [params[k] for k in keys if params[k] is not None]


def _check_submission(api_key: Any, tags: Any) -> None:
    """BOPTEST's checks of the api key and the tags (400)."""
    if not isinstance(api_key, str):
        raise BoptestError(400, f"Invalid type for input api_key. It must be a string, but is a {type(api_key)}.")
    if not isinstance(tags, list):
        raise BoptestError(400, f"Invalid type for input tags. It must be a list of strings, but is a {type(tags)}.")
    if len(tags) > MAX_TAGS:
        raise BoptestError(400, f"Invalid number of tags. The limit is {MAX_TAGS}, but there are {len(tags)}.")
    for tag in tags:
        if not isinstance(tag, str):
            raise BoptestError(400, "Invalid type for one of the tag inputs. They must be strings, but one is a "
                                    f"{type(tag)}.")


def submit(test: LiveTest, emu: Emulator, params: Mapping[str, Any], version: str) -> Any:
    """``POST /submit``: the dry run of ``post_results_to_dashboard``."""
    tags = _tags(params)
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
    _check_submission(api_key, tags)
    if not unit_test:
        raise BoptestError(
            501,
            "Submitting results to the BOPTEST dashboard is not supported by this server "
            '(embedded emulators, no network access); use "unit_test": "True" for a dry run.',
        )
    scenario = dict(emu.get_scenario())
    if isinstance(scenario.get("time_period"), Mapping):  # defensive: some emulators echo the init state
        scenario["time_period"] = None
    results = {
        "dateRun": time.strftime("%Y-%m-%d %H:%M:%S+00:00", time.gmtime()),
        "boptestVersion": version,
        "controlStep": str(float(emu.get_step())),
        "kpis": emu.get_kpis(),
        "scenario": {_camel(k): ("none" if v is None else v) for k, v in scenario.items()},
        "buildingType": {"uid": emu.get_name()["name"]},
        "uid": str(uuid.uuid4()),
        "isShared": True,
        "account": {"apiKey": api_key},
        "tags": tags,
    }
    emu.last_message = "/submit API run in unit test mode"
    return {"dash_url": "https://dashboard.boptest.net//api/results", "payload": {"results": [results]}}


def _run(test: LiveTest, handler: str, params: Mapping[str, Any], version: str) -> Response:
    """Run one worker handler on a test under its lock; build the envelope."""
    with test.lock:
        emu = test.emulator
        if emu is None:  # stopped (or failed to start) while we waited
            return invalid_testid(test.testid)
        try:
            with quiet_boptest_warnings():
                if handler == "post_results_to_dashboard":
                    payload = submit(test, emu, params, version)
                else:
                    payload = HANDLERS[handler](emu, params)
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


def make_caller(queue_wait_s: float, request_timeout_s: float, version: str
                ) -> Callable[[LiveTest, str, Any], Response]:
    """Make the function the routes call: ``call(test, handler, params) -> Response``.

    Parameters
    ----------
    queue_wait_s
        How long a request to a test still starting waits for it.
    request_timeout_s
        How long one request may run (waiting for the test's lock included); then 500.
    version
        BOPTEST version for the submit payload.
    """

    def call(test: LiveTest, handler: str, params: Any) -> Response:
        if not test.ready.wait(timeout=queue_wait_s):
            return text(f"Timeout waiting for test: {test.testid} to reach status: Running", 500)
        if not isinstance(params, Mapping):
            return envelope(400, "Bad Request", f"request body must be a JSON object, received {type(params).__name__}")
        done = threading.Event()
        answer: list[Response] = []

        def work() -> None:
            try:
                answer.append(_run(test, handler, params, version))
            finally:
                done.set()

        threading.Thread(target=work, name=f"boptest-{handler}-{test.testid}", daemon=True).start()
        if not done.wait(timeout=request_timeout_s):
            _log.warning("%s on test %s ran past request_timeout_s = %g s", handler, test.testid, request_timeout_s)
            return text(f"Timeout while sending command '{handler}' to '{test.testid}' (no answer within "
                        f"{request_timeout_s:g} s)", 500)
        return answer[0]

    return call
