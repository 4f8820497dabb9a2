"""``python -m cases.server``: the command line of the BOPTEST-compatible server."""

from __future__ import annotations

import argparse
import logging
import signal
from collections.abc import Sequence

from cases.server.app import (
    DEFAULT_IDLE_TIMEOUT_S,
    DEFAULT_MAX_REQUEST_BYTES,
    DEFAULT_MAX_TESTS,
    DEFAULT_REQUEST_TIMEOUT_S,
)
from cases.server.running import BoptestServer

__all__ = ["main"]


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
    parser.add_argument("--max-tests", type=int, default=DEFAULT_MAX_TESTS,
                        help=f"maximum number of live tests (default {DEFAULT_MAX_TESTS})")
    parser.add_argument("--idle-timeout-s", type=float, default=DEFAULT_IDLE_TIMEOUT_S,
                        help="stop tests idle for this many seconds (default 900, BOPTEST_TIMEOUT)")
    parser.add_argument("--request-timeout-s", type=float, default=DEFAULT_REQUEST_TIMEOUT_S,
                        help="answer 500 when one request runs longer than this many seconds "
                             "(default 1200, BOPTEST's 20 min)")
    parser.add_argument("--max-request-bytes", type=int, default=DEFAULT_MAX_REQUEST_BYTES,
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
            request_timeout_s=args.request_timeout_s,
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
