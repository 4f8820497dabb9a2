"""REST client for the BOPTEST web service, implementing :class:`cases.interface.Emulator`.

:class:`BoptestClient` drives one BOPTEST test: on the real service (``https://api.boptest.net``
or a local ``docker compose`` deployment at ``http://127.0.0.1:8000``), on our own
BOPTEST-compatible server (:mod:`cases.server`), or -- with ``api="single"`` -- on the older
single-test-case container (BOPTEST <= v0.6, no test id in the paths, port 5000).

Reliability rules
-----------------
* Every request has a connect timeout and a read timeout.
* A ``requests.Session`` pools connections; urllib3 ``Retry`` retries with exponential backoff
  (``backoff_s * 2**(n-1)``, honouring ``Retry-After``):

  - *connection errors* on any request: the request never reached the server, so resending
    is always safe;
  - *read errors and 5xx answers* only on idempotent requests (``GET`` and ``PUT``: reading
    data, setting the step, re-initialising, setting the scenario, stopping).

  ``POST /advance`` is **never retried after it was sent**: BOPTEST may have simulated the step
  before the connection failed, and resending would silently advance twice (BOPTEST has no
  request ids to deduplicate).  ``POST /testcases/<name>/select`` is not retried either (it would
  start a second test) and neither is ``POST /submit``.  Such a failure surfaces as
  :class:`BoptestConnectionError`; the caller decides (e.g. read ``time`` via ``/results``).
* BOPTEST's 4xx/5xx answers become :class:`BoptestRequestError` (a
  :class:`~cases.interface.BoptestError`) carrying BOPTEST's ``status``, ``message`` and
  ``payload`` plus the request method and URL; an unknown or expired test id becomes
  :class:`BoptestTestIdError`; an unreachable server :class:`BoptestConnectionError` naming the
  URL; a read timeout :class:`BoptestTimeoutError`.
* Request bodies are written with Python's ``json.dumps``, so ``float("inf")`` travels as the
  `` Infinity`` token BOPTEST's web server understands (``PUT /results`` with
  ``start_time=-inf, final_time=inf``); answers are parsed accepting ``Infinity``/``NaN``.
* ``requests`` is imported lazily: ``import cases`` does not need it.

Examples
--------
>>> from cases.client import BoptestClient
>>> with BoptestClient("http://127.0.0.1:8000", testcase="bestest_air") as test:  # doctest: +SKIP
...     test.set_step(900)
...     state = test.initialize(start_time=31 * 86400, warmup_period=7 * 86400)
...     state = test.advance({"fcu_oveTSup_u": 295.15, "fcu_oveTSup_activate": 1})
...     kpis = test.get_kpis()
"""

from __future__ import annotations

import json
import logging
import math
import re
import warnings
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Literal

from cases.interface import BoptestError, BoptestWarning

if TYPE_CHECKING:
    import requests

__all__ = [
    "DEFAULT_SERVICE_URL",
    "DEFAULT_SINGLE_URL",
    "BoptestClient",
    "BoptestConnectionError",
    "BoptestRequestError",
    "BoptestTestIdError",
    "BoptestTimeoutError",
]

_log = logging.getLogger(__name__)

#: BOPTEST web service on the local machine (v1.0.0-dev ``docker compose``).
DEFAULT_SERVICE_URL = "http://127.0.0.1:8000"
#: The older single-test-case container (BOPTEST <= v0.6).
DEFAULT_SINGLE_URL = "http://127.0.0.1:5000"

_IDEMPOTENT = frozenset({"GET", "PUT", "HEAD", "OPTIONS", "DELETE"})
_ENVELOPE_KEYS = frozenset({"status", "message", "payload"})
_WARNING_RE = re.compile(r"\bWARNING\b")


class BoptestRequestError(BoptestError):
    """A BOPTEST request answered with an error status.

    Attributes
    ----------
    status, message, payload
        As in :class:`~cases.interface.BoptestError` (BOPTEST's own values).
    method, url : str
        The failed request.
    """

    def __init__(
        self, status: int, message: str, payload: Any = None, *, method: str = "", url: str = ""
    ) -> None:
        super().__init__(status, message, payload)
        self.method = method
        self.url = url
        detail = f"BOPTEST error {self.status} on {method} {url}: {self.message}"
        if self.message == "Bad Request" and payload:
            # BOPTEST's worker raised on the parameters; the payload is the Python exception
            # text, e.g. "'step'" for a missing key.
            detail += f" (worker exception: {payload}; check the request parameters)"
        self.args = (detail,)


class BoptestTestIdError(BoptestRequestError):
    """The test id is unknown to the server: never selected, stopped, or timed out when idle."""


class BoptestConnectionError(ConnectionError):
    """The BOPTEST server could not be reached (after the configured retries).

    Attributes
    ----------
    url : str
        The URL that was requested.
    """

    def __init__(self, message: str, *, url: str) -> None:
        super().__init__(message)
        self.url = url


class BoptestTimeoutError(BoptestConnectionError, TimeoutError):
    """The BOPTEST server accepted the connection but did not answer within ``timeout_s``."""


def _strip_html(text: str) -> str:
    """Reduce an HTML error page (Express's ``Cannot GET /x``) to its text."""
    match = re.search(r"<pre>(.*?)</pre>", text, flags=re.S)
    if match:
        text = match.group(1)
    text = re.sub(r"<[^>]+>", " ", text)
    return " ".join(text.split())


def _number(name: str, value: Any) -> float:
    """Validate a numeric argument (BOPTEST itself re-validates; this catches typos early)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) and not hasattr(
        value, "__float__"
    ):
        raise TypeError(f"{name}: expected a number (seconds), received {value!r}")
    out = float(value)
    if math.isnan(out):
        raise ValueError(f"{name}: expected a number (seconds), received NaN")
    return out


def _names(name: str, value: Sequence[str] | str) -> list[str]:
    if isinstance(value, str):
        return [value]
    out = list(value)
    if not all(isinstance(v, str) for v in out):
        raise TypeError(f"{name}: expected point names (str), received {value!r}")
    return out


class BoptestClient:
    """One BOPTEST test, driven over HTTP; implements :class:`cases.interface.Emulator`.

    Parameters
    ----------
    base_url
        Server root, e.g. ``"https://api.boptest.net"``.  Default
        :data:`DEFAULT_SERVICE_URL` (``http://127.0.0.1:8000``), or
        :data:`DEFAULT_SINGLE_URL` (``http://127.0.0.1:5000``) when ``api="single"``.
    testcase
        If given, :meth:`select` this test case immediately (``POST
        /testcases/<testcase>/select``).
    testid
        Attach to an already running test instead (not stopped on exit unless
        ``stop_on_exit=True`` is also set explicitly).
    api
        ``"service"`` (the BOPTEST web service with test ids, BOPTEST >= v0.7) or ``"single"``
        (the older single-test-case API, BOPTEST v0.4-v0.6: no ``select``/``status``/``stop``,
        no test id in paths).
    timeout_s
        Read timeout per request, in seconds (a step of a large FMU or a slow ``select`` can
        take minutes on the real service).
    connect_timeout_s
        Timeout to establish a connection, in seconds.
    retries
        How many times to retry a failed request (see the module docstring for which ones).
    backoff_s
        Backoff factor: the n-th retry waits ``backoff_s * 2**(n-1)`` seconds.
    retry_statuses
        HTTP statuses retried on idempotent requests.
    stop_on_exit
        Stop the test when leaving the ``with`` block.  Default: ``True`` for a test this client
        selected, ``False`` for one attached with ``testid``.
    session
        A ``requests.Session`` to use (its adapters are left as they are); default: a new one
        with the retry policy above, closed by :meth:`close`.

    Attributes
    ----------
    testid : str or None
        The current test id (``None`` before :meth:`select`, after :meth:`stop`, and always in
        ``api="single"``).
    last_message : str
        BOPTEST's ``message`` of the most recent call.

    Raises
    ------
    ValueError, TypeError
        On invalid options (the message names the option, what was expected and received).

    Examples
    --------
    >>> from cases.client import BoptestClient
    >>> with BoptestClient(testcase="bestest_air") as test:     # doctest: +SKIP
    ...     while test.advance({}):                               # until the scenario ends
    ...         pass
    """

    last_message: str

    def __init__(
        self,
        base_url: str | None = None,
        *,
        testcase: str | None = None,
        testid: str | None = None,
        api: Literal["service", "single"] = "service",
        timeout_s: float = 300.0,
        connect_timeout_s: float = 10.0,
        retries: int = 3,
        backoff_s: float = 0.5,
        retry_statuses: Sequence[int] = (500, 502, 503, 504),
        stop_on_exit: bool | None = None,
        session: requests.Session | None = None,
    ) -> None:
        if api not in ("service", "single"):
            raise ValueError(f"api: expected 'service' or 'single', received {api!r}")
        if base_url is None:
            base_url = DEFAULT_SERVICE_URL if api == "service" else DEFAULT_SINGLE_URL
        if not isinstance(base_url, str) or not re.match(r"^https?://[^/]+", base_url):
            raise ValueError(
                f"base_url: expected an http(s) URL such as {DEFAULT_SERVICE_URL!r}, "
                f"received {base_url!r}"
            )
        for label, value in (("timeout_s", timeout_s), ("connect_timeout_s", connect_timeout_s)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise ValueError(f"{label}: expected a number > 0 (seconds), received {value!r}")
        if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
            raise ValueError(f"retries: expected an integer >= 0, received {retries!r}")
        if isinstance(backoff_s, bool) or not isinstance(backoff_s, (int, float)) or backoff_s < 0:
            raise ValueError(f"backoff_s: expected a number >= 0 (seconds), received {backoff_s!r}")
        statuses = tuple(retry_statuses)
        if not all(isinstance(s, int) and 400 <= s <= 599 for s in statuses):
            raise ValueError(
                f"retry_statuses: expected HTTP error codes (400-599), received {retry_statuses!r}"
            )
        if testcase is not None and testid is not None:
            raise ValueError("testcase and testid: give at most one (select a new test, or attach)")
        if api == "single" and (testcase is not None or testid is not None):
            raise ValueError(
                "api='single': the single-test-case API (BOPTEST <= v0.6) has no test ids and no "
                "select; the test case is fixed by the server; drop testcase/testid"
            )
        if testid is not None and (not isinstance(testid, str) or not testid):
            raise ValueError(f"testid: expected a non-empty string, received {testid!r}")

        self.base_url = base_url.rstrip("/")
        self.api: Literal["service", "single"] = api
        self.timeout_s = float(timeout_s)
        self.connect_timeout_s = float(connect_timeout_s)
        self.retries = retries
        self.backoff_s = float(backoff_s)
        self.retry_statuses = statuses
        self.testid: str | None = testid
        self.last_message = ""
        self._stop_on_exit = stop_on_exit
        self._owns_session = session is None
        self._session: requests.Session | None = session
        self._testcase: str | None = None
        if testcase is not None:
            try:
                self.select(testcase)
            except BaseException:
                self.close()
                raise

    # ------------------------------------------------------------------ transport
    @property
    def session(self) -> requests.Session:
        """The ``requests.Session`` (created on first use, with the retry policy)."""
        if self._session is None:
            self._session = self._make_session()
        return self._session

    def _make_session(self) -> requests.Session:
        import requests
        from requests.adapters import HTTPAdapter
        from urllib3.util.retry import Retry

        retry = Retry(
            total=self.retries,
            connect=self.retries,
            read=self.retries,
            status=self.retries,
            other=0,
            backoff_factor=self.backoff_s,
            status_forcelist=self.retry_statuses,
            allowed_methods=_IDEMPOTENT,  # POST: connect errors only (never sent)
            raise_on_status=False,
            respect_retry_after_header=True,
        )
        session = requests.Session()
        adapter = HTTPAdapter(max_retries=retry)
        session.mount("http://", adapter)
        session.mount("https://", adapter)
        session.headers["Accept"] = "application/json"
        return session

    def _url(self, endpoint: str, *, test_specific: bool = True) -> str:
        if not test_specific or self.api == "single":
            return f"{self.base_url}/{endpoint}"
        if self.testid is None:
            raise RuntimeError(
                f"no test selected on {self.base_url}: call select(<testcase>) first "
                "(or pass testcase=/testid= to BoptestClient)"
            )
        return f"{self.base_url}/{endpoint}/{self.testid}"

    def _request(self, method: str, url: str, body: Mapping[str, Any] | None = None) -> Any:
        """Send one request; return the decoded JSON (or text) of a successful answer."""
        import requests

        data = None
        headers = {}
        if body is not None:
            # json.dumps writes inf as " Infinity" (after ": " or ", "), as BOPTEST expects;
            # requests' json= would refuse non-finite floats.
            data = json.dumps(dict(body)).encode("utf-8")
            headers["Content-Type"] = "application/json"
        try:
            resp = self.session.request(
                method,
                url,
                data=data,
                headers=headers,
                timeout=(self.connect_timeout_s, self.timeout_s),
            )
        except requests.exceptions.ConnectTimeout as exc:
            raise BoptestConnectionError(
                f"cannot reach BOPTEST at {url}: no connection within {self.connect_timeout_s} s "
                f"(after {self.retries} retries): {exc}",
                url=url,
            ) from exc
        except requests.exceptions.Timeout as exc:
            raise BoptestTimeoutError(
                f"BOPTEST at {url} did not answer {method} within {self.timeout_s} s "
                f"(timeout_s): {exc}",
                url=url,
            ) from exc
        except requests.exceptions.RequestException as exc:
            note = (
                ""
                if method in _IDEMPOTENT
                else "; a POST is retried only when it could not connect, never once sent"
            )
            raise BoptestConnectionError(
                f"cannot reach BOPTEST at {url} ({method}, up to {self.retries} retries{note}): "
                f"{exc}",
                url=url,
            ) from exc
        with resp:
            return self._decode(method, url, resp)

    def _decode(self, method: str, url: str, resp: requests.Response) -> Any:
        text = resp.text
        try:
            body: Any = json.loads(text) if text.strip() else None
            is_json = True
        except ValueError:
            body, is_json = text, False
        code = resp.status_code
        if is_json and isinstance(body, dict) and "errors" in body and code == 400:
            errors = body.get("errors") or []
            first = errors[0] if errors and isinstance(errors[0], dict) else {}
            if first.get("param") == "testid":
                raise BoptestTestIdError(
                    400,
                    f"{first.get('msg', 'Invalid testid')} (unknown to {self.base_url}: never "
                    "selected, stopped, or stopped by the server after being idle; select a "
                    "new test)",
                    errors,
                    method=method,
                    url=url,
                )
            msgs = "; ".join(
                str(e.get("msg", e)) if isinstance(e, dict) else str(e) for e in errors
            )
            raise BoptestRequestError(400, msgs or "Bad Request", errors, method=method, url=url)
        if is_json and isinstance(body, dict) and _ENVELOPE_KEYS <= body.keys():
            status = body.get("status")
            status = int(status) if isinstance(status, (int, float)) else code
            message = str(body.get("message") or "")
            self.last_message = message
            if status >= 400 or code >= 400:
                raise BoptestRequestError(
                    status if status >= 400 else code,
                    message,
                    body.get("payload"),
                    method=method,
                    url=url,
                )
            if _WARNING_RE.search(message):
                warnings.warn(message, BoptestWarning, stacklevel=5)
            return body.get("payload")
        if code >= 400:
            if is_json and isinstance(body, dict) and "message" in body:
                message = str(body["message"])  # Flask-RESTful (single-test-case API <= v0.6)
            elif is_json:
                message = json.dumps(body)
            else:
                message = _strip_html(text) or resp.reason or f"HTTP {code}"
            self.last_message = message
            raise BoptestRequestError(code, message, body, method=method, url=url)
        self.last_message = ""
        return body  # no envelope: /testcases, /select, /status, /stop, BOPTEST < v0.3

    def _call(self, method: str, endpoint: str, body: Mapping[str, Any] | None = None) -> Any:
        return self._request(method, self._url(endpoint), body)

    # ------------------------------------------------------------------ test lifecycle
    def get_testcases(self) -> list[str]:
        """Names of the test cases the server offers (``GET /testcases``).

        Examples
        --------
        >>> BoptestClient().get_testcases()       # doctest: +SKIP
        ['bestest_air', 'multizone_office_simple_air']
        """
        self._require_service("get_testcases")
        try:
            rows = self._request("GET", f"{self.base_url}/testcases")
        except BoptestRequestError as exc:
            if exc.status == 404:  # BOPTEST answers 404 when no test case is installed
                return []
            raise
        return [str(r["testcaseid"]) for r in rows]

    def select(self, testcase: str, *, wait: bool = True) -> str:
        """Start a new test of ``testcase``; return its test id (also kept in :attr:`testid`).

        Parameters
        ----------
        testcase
            BOPTEST test-case name, e.g. ``"bestest_air"``.
        wait
            ``True``: ``POST /testcases/<name>/select`` (returns once the test runs);
            ``False``: ``select-async`` (returns at once; the test may still be ``"Queued"``,
            see :meth:`status`).

        Raises
        ------
        BoptestRequestError
            ``404`` if the server has no such test case (the message lists those it has).

        Examples
        --------
        >>> client = BoptestClient()                 # doctest: +SKIP
        >>> client.select("bestest_air")             # doctest: +SKIP
        '0b7c5a1e-...'
        """
        self._require_service("select")
        if not isinstance(testcase, str) or not re.fullmatch(r"[A-Za-z0-9_.\-]+", testcase):
            raise ValueError(f"testcase: expected a BOPTEST test-case name, received {testcase!r}")
        if self.testid is not None:
            raise RuntimeError(
                f"this client already drives test {self.testid}; stop() it first or use "
                "another BoptestClient"
            )
        suffix = "select" if wait else "select-async"
        url = f"{self.base_url}/testcases/{testcase}/{suffix}"
        try:
            answer = self._request("POST", url)
        except BoptestRequestError as exc:
            if exc.status != 404:
                raise
            try:
                known = ", ".join(self.get_testcases()) or "none"
            except (BoptestError, BoptestConnectionError):
                known = "unknown"
            raise BoptestRequestError(
                404,
                f"test case {testcase!r} not found on {self.base_url} (available: {known})",
                exc.payload,
                method="POST",
                url=url,
            ) from exc
        if not isinstance(answer, dict) or not isinstance(answer.get("testid"), str):
            raise BoptestRequestError(
                500, f"unexpected answer to select: {answer!r}", answer, method="POST", url=url
            )
        self.testid = answer["testid"]
        self._testcase = testcase
        if self._stop_on_exit is None:
            self._stop_on_exit = True
        return self.testid

    def status(self) -> str:
        """State of the test: ``"Running"`` or ``"Queued"`` (``GET /status/<testid>``)."""
        self._require_service("status")
        return str(self._call("GET", "status"))

    def wait_until_running(self, timeout_s: float = 600.0, poll_s: float = 1.0) -> None:
        """Poll :meth:`status` until the test is ``"Running"`` (after ``select(wait=False)``).

        Raises
        ------
        BoptestTimeoutError
            If the test is still queued after ``timeout_s`` seconds.
        """
        import time

        timeout = _number("timeout_s", timeout_s)
        poll = _number("poll_s", poll_s)
        deadline = time.monotonic() + timeout
        while self.status() != "Running":
            if time.monotonic() >= deadline:
                raise BoptestTimeoutError(
                    f"test {self.testid} on {self.base_url} still queued after {timeout} s",
                    url=self._url("status"),
                )
            time.sleep(poll)

    def stop(self) -> None:
        """Stop the test (``PUT /stop/<testid>``); idempotent.

        A test the server no longer knows (already stopped, or stopped after being idle) counts
        as stopped.  With ``api="single"`` nothing is sent (that API has no ``stop``).
        """
        if self.api == "single" or self.testid is None:
            return
        try:
            self._call("PUT", "stop")
            self.last_message = ""
        except BoptestTestIdError:
            self.last_message = f"test {self.testid} was already stopped"
        self.testid = None

    def close(self) -> None:
        """Close the HTTP session (does not stop the test; see :meth:`stop`)."""
        if self._session is not None and self._owns_session:
            self._session.close()
            self._session = None

    def __enter__(self) -> BoptestClient:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: object, tb: object) -> None:
        try:
            if self._stop_on_exit:
                try:
                    self.stop()
                except (BoptestError, BoptestConnectionError):
                    if exc_type is None:
                        raise
                    _log.warning("could not stop test %s while handling %r", self.testid, exc)
        finally:
            self.close()

    def __repr__(self) -> str:
        where = self.testid if self.api == "service" else "single-test-case API"
        return f"BoptestClient({self.base_url!r}, {where})"

    def _require_service(self, what: str) -> None:
        if self.api != "service":
            raise RuntimeError(
                f"{what}: not available with api='single' (BOPTEST <= v0.6 has one test case "
                "per server and no test ids)"
            )

    # ------------------------------------------------------------------ Emulator protocol
    def get_name(self) -> dict[str, str]:
        """``GET /name``: ``{"name": <test case>}``."""
        return self._call("GET", "name")

    def get_version(self) -> dict[str, str]:
        r"""``GET /version``: ``{"version": "1.0.0-dev\n"}`` (BOPTEST's version file, untrimmed)."""
        return self._request("GET", f"{self.base_url}/version")

    def get_step(self) -> float:
        """``GET /step``: the control step in seconds."""
        return float(self._call("GET", "step"))

    def set_step(self, step: float) -> dict[str, float]:
        """``PUT /step``: set the control step (seconds, >= 0)."""
        return self._call("PUT", "step", {"step": _number("step", step)})

    def initialize(
        self, start_time: float, warmup_period: float, final_time: float | None = None
    ) -> dict[str, float]:
        """``PUT /initialize``: reset to ``start_time`` after a warmup; return the state.

        ``final_time`` (optional; BOPTEST default: no end) ends the test scenario.
        """
        body: dict[str, Any] = {
            "start_time": _number("start_time", start_time),
            "warmup_period": _number("warmup_period", warmup_period),
        }
        if final_time is not None:
            body["final_time"] = _number("final_time", final_time)
        return self._call("PUT", "initialize", body)

    def advance(self, u: Mapping[str, Any] | None = None) -> dict[str, float]:
        """``POST /advance``: apply ``u`` (``<name>_u``/``<name>_activate``) for one step.

        Returns the state at the end of the step, or ``{}`` once the scenario has ended.  A
        clipped input emits :class:`~cases.interface.BoptestWarning`.  Never retried once sent
        (see the module docstring).
        """
        if u is not None and not isinstance(u, Mapping):
            raise TypeError(f"u: expected a mapping of input names to values, received {u!r}")
        return self._call("POST", "advance", dict(u or {}))

    def get_inputs(self) -> dict[str, dict[str, Any]]:
        """``GET /inputs``: control inputs with ``Unit``, ``Description``, bounds."""
        return self._call("GET", "inputs")

    def get_measurements(self) -> dict[str, dict[str, Any]]:
        """``GET /measurements``: measurement metadata."""
        return self._call("GET", "measurements")

    def get_forecast_points(self) -> dict[str, dict[str, Any]]:
        """``GET /forecast_points``: forecast-point metadata."""
        return self._call("GET", "forecast_points")

    def get_forecast(
        self, point_names: Sequence[str], horizon: float, interval: float
    ) -> dict[str, list[float]]:
        """``PUT /forecast``: ``{"time": [...], <point>: [...]}`` from now to ``now + horizon``."""
        body = {
            "point_names": _names("point_names", point_names),
            "horizon": _number("horizon", horizon),
            "interval": _number("interval", interval),
        }
        return self._call("PUT", "forecast", body)

    def get_results(
        self, point_names: Sequence[str], start_time: float, final_time: float
    ) -> dict[str, list[float]]:
        """``PUT /results``: stored trajectories in ``[start_time, final_time]`` (±inf allowed)."""
        body = {
            "point_names": _names("point_names", point_names),
            "start_time": _number("start_time", start_time),
            "final_time": _number("final_time", final_time),
        }
        return self._call("PUT", "results", body)

    def get_scenario(self) -> dict[str, Any]:
        """``GET /scenario``: the current scenario dict."""
        return self._call("GET", "scenario")

    def set_scenario(self, scenario: Mapping[str, Any]) -> dict[str, Any]:
        """``PUT /scenario``: set price / time period / uncertainty / seed (BOPTEST semantics)."""
        if not isinstance(scenario, Mapping):
            raise TypeError(f"scenario: expected a mapping, received {scenario!r}")
        return self._call("PUT", "scenario", dict(scenario))

    def get_kpis(self) -> dict[str, float | None]:
        """``GET /kpi``: the core KPIs (``null`` where not applicable)."""
        return self._call("GET", "kpi")

    # ------------------------------------------------------------------ extras
    def submit(
        self, api_key: str, tags: Sequence[str] = (), *, unit_test: bool = False
    ) -> dict[str, Any]:
        """``POST /submit``: submit the finished scenario's results to the BOPTEST dashboard.

        Parameters
        ----------
        api_key
            Dashboard API key.
        tags
            Up to 10 tags (sent as ``tag1`` ... ``tag10``).
        unit_test
            Dry run: nothing is posted; the payload that would be is returned.
        """
        if not isinstance(api_key, str):
            raise TypeError(f"api_key: expected a string, received {type(api_key).__name__}")
        tag_list = _names("tags", tags)
        if len(tag_list) > 10:
            raise ValueError(f"tags: expected at most 10 tags, received {len(tag_list)}")
        body: dict[str, Any] = {"api_key": api_key, "unit_test": "True" if unit_test else "False"}
        body.update({f"tag{i}": t for i, t in enumerate(tag_list, start=1)})
        return self._call("POST", "submit", body)

