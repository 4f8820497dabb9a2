"""Running the application: a threaded WSGI server in the background or in the foreground."""

from __future__ import annotations

import logging
import threading
from collections.abc import Sequence
from typing import TYPE_CHECKING

from cases.server.app import (
    DEFAULT_IDLE_TIMEOUT_S,
    DEFAULT_MAX_REQUEST_BYTES,
    DEFAULT_MAX_TESTS,
    DEFAULT_QUEUE_WAIT_S,
    DEFAULT_REQUEST_TIMEOUT_S,
    create_app,
)
from cases.server.registry import EmulatorFactory, LiveTest, Registry, stop_emulator

if TYPE_CHECKING:
    from werkzeug.serving import BaseWSGIServer

__all__ = ["BoptestServer", "serve"]

_log = logging.getLogger("cases.server")


class BoptestServer:
    """Run the BOPTEST-compatible API on a threaded WSGI server in a background thread.

    Parameters
    ----------
    host, port
        Where to listen; default ``127.0.0.1:8000`` (BOPTEST's local service).  ``port=0``
        picks a free ephemeral port (see :attr:`port`).
    factory, testcases, max_tests, max_request_bytes, idle_timeout_s, queue_wait_s, request_timeout_s, single_test_case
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
        max_tests: int = DEFAULT_MAX_TESTS,
        max_request_bytes: int = DEFAULT_MAX_REQUEST_BYTES,
        idle_timeout_s: float = DEFAULT_IDLE_TIMEOUT_S,
        queue_wait_s: float = DEFAULT_QUEUE_WAIT_S,
        request_timeout_s: float = DEFAULT_REQUEST_TIMEOUT_S,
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
            request_timeout_s=request_timeout_s,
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
        registry: Registry = self.app.extensions["boptest"]
        interval = min(max(self._idle_timeout_s / 4.0, 0.05), 30.0)
        while not self._stopping.wait(interval):
            try:
                registry.reap()
            except Exception:  # noqa: BLE001 - the reaper thread logs and keeps running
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
        self._reaper = threading.Thread(target=self._reap_loop, name="boptest-reaper", daemon=True)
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
        registry: Registry = self.app.extensions["boptest"]
        tests = registry.pop_all()
        single: LiveTest | None = self.app.extensions.get("boptest_single")
        if single is not None:
            tests.append(single)
        for test in tests:
            stop_emulator(test)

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
    max_tests: int = DEFAULT_MAX_TESTS,
    max_request_bytes: int = DEFAULT_MAX_REQUEST_BYTES,
    idle_timeout_s: float = DEFAULT_IDLE_TIMEOUT_S,
    request_timeout_s: float = DEFAULT_REQUEST_TIMEOUT_S,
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
        request_timeout_s=request_timeout_s,
        single_test_case=single_test_case,
        quiet=quiet,
    )
    server.serve_forever()
