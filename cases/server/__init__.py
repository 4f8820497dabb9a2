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
  `` Infinity`` preceded by a space); they reach the emulator as floats, not strings, except that
  a ``NaN`` value in ``POST /advance`` answers 400 naming the input.
* There are no user accounts, private test cases or namespaces other than ``ibpsa``
  (``/users/...`` routes answer 404), no ``/ws`` websocket and no ``/openapi.yaml``.
* Non-finite floats in payloads are sent as ``null``, as Node's ``JSON.stringify`` does.
* ``select-async`` builds the emulator in a thread; requests to a still-``Queued`` test wait
  for it (up to ``queue_wait_s``) instead of queueing in Redis.
* The single-test-case mode answers with the same envelope and parsing as the service; it does
  not reproduce Flask-RESTful's ``{"message": "Unknown arguments: ..."}`` bodies of v0.6.

Modules: :mod:`~cases.server.app` (the Flask application and its routes),
:mod:`~cases.server.registry` (the live tests: start-up, locks, idle reaping, stop),
:mod:`~cases.server.handlers` (the worker's side: one handler per endpoint, submit),
:mod:`~cases.server.wire` (request parsing, JSON payloads, response bodies),
:mod:`~cases.server.running` (:class:`BoptestServer`, :func:`serve`); its command line is
``qpmpc serve`` (also ``python -m cases`` and ``python -m cases.server``).

As in BOPTEST, ``GET /version`` and the submit payload carry the content of BOPTEST's version
file (``cases/data/version.txt``, trailing newline included); ``POST /submit`` counts every body
key containing "tag" and refuses more than ten (400); and a request that takes longer than
``request_timeout_s`` (default 20 minutes, BOPTEST's message timeout) answers ``500`` in plain
text while its simulation runs to its end in the background.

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

from cases.server.app import create_app
from cases.server.registry import DEFAULT_TESTCASES
from cases.server.registry import quiet_boptest_warnings as _quiet_boptest_warnings  # noqa: F401 - tests use it
from cases.server.running import BoptestServer, serve
from cases.server.wire import BOPTEST_VERSION
from cases.server.wire import jsonable as _jsonable  # noqa: F401 - tests use it

__all__ = [
    "BOPTEST_VERSION",
    "DEFAULT_TESTCASES",
    "BoptestServer",
    "create_app",
    "serve",
]
