"""``qpmpc serve``: the embedded emulators behind a BOPTEST-compatible HTTP API (:mod:`cases.server`)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from qpmpc.cli._common import Formatter, add_case_arguments, add_command, check_cases, load_case_arguments

__all__ = ["SERVER_DEFAULTS", "main", "register"]

#: :class:`cases.server.BoptestServer`'s defaults, without importing cases (and flask) to build the
#: parser; tests/qpmpc/test_cli.py checks that they agree.
SERVER_DEFAULTS: dict[str, Any] = {"host": "127.0.0.1", "port": 8000, "max_tests": 32, "idle_timeout_s": 900.0,
                                   "request_timeout_s": 1200.0, "max_request_bytes": 1 << 20}

_DESCRIPTION = "BOPTEST-compatible REST server hosting qpmpc's embedded emulators."
_EPILOG = """\
Any BOPTEST client can drive it (cases.client.BoptestClient, BOPTEST's example scripts,
qpmpc collect --url ...). Ctrl-C or SIGTERM stops serving and stops every test.

examples:
  qpmpc serve
  qpmpc serve --host 0.0.0.0 --port 8080 --max-tests 64 --quiet"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the flags of ``qpmpc serve``."""
    d = SERVER_DEFAULTS
    p.add_argument("--host", default=d["host"], help="address to bind")
    p.add_argument("--port", type=int, default=d["port"], help="port (8000, as BOPTEST; 0: any free port)")
    p.add_argument("--max-tests", type=int, default=d["max_tests"], help="maximum number of live tests")
    p.add_argument("--idle-timeout-s", type=float, default=d["idle_timeout_s"],
                   help="stop tests idle for this many seconds (BOPTEST_TIMEOUT)")
    p.add_argument("--request-timeout-s", type=float, default=d["request_timeout_s"],
                   help="answer 500 when one request runs longer than this many seconds (BOPTEST's 20 min)")
    p.add_argument("--max-request-bytes", type=int, default=d["max_request_bytes"],
                   help="largest accepted request body in bytes")
    p.add_argument("--single-test-case", default=None, metavar="NAME",
                   help="serve the old single-test-case API (BOPTEST <= v0.6) for NAME")
    p.add_argument("--testcase", action="append", default=None, metavar="NAME",
                   help="test case to offer (repeatable; default: all embedded ones)")
    p.add_argument("--quiet", action="store_true", help="do not log every request")
    add_case_arguments(p, emulator=False, name=False)


def register(sub: Any) -> None:
    """Add ``serve``."""
    p = add_command(sub, "serve", handler=_serve, help="BOPTEST-compatible HTTP server hosting the embedded emulators",
                    description=_DESCRIPTION, epilog=_EPILOG)
    add_arguments(p)


def _serve(args: argparse.Namespace) -> int:
    ap: argparse.ArgumentParser = args.parser
    load_case_arguments(args, ap)  # registered cases with an emulator are offered too
    if args.testcase:
        check_cases(args.testcase, ap, "--testcase")
    try:
        import logging
        import signal

        from cases.server import BoptestServer
    except ImportError as exc:
        if getattr(exc, "name", None) in ("flask", "werkzeug"):
            print(f"{ap.prog}: error: the server needs {exc.name}: pip install \"qpmpc-buildings[cases]\"",
                  file=sys.stderr)
            return 2
        raise
    try:
        server = BoptestServer(args.host, args.port, testcases=args.testcase, max_tests=args.max_tests,
                               max_request_bytes=args.max_request_bytes, idle_timeout_s=args.idle_timeout_s,
                               request_timeout_s=args.request_timeout_s, single_test_case=args.single_test_case,
                               quiet=args.quiet)
    except (ValueError, LookupError) as exc:
        ap.error(str(exc))
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")

    def _terminate(signum: int, frame: object) -> None:
        raise KeyboardInterrupt  # stop serving and stop every test, as on Ctrl-C

    signal.signal(signal.SIGTERM, _terminate)
    try:
        server.serve_forever()
    except OSError as exc:  # e.g. address already in use
        ap.error(f"cannot listen on {args.host}:{args.port}: {exc}")
    return 0


def main(argv: Sequence[str] | None = None, *, prog: str = "qpmpc serve") -> int:
    """``qpmpc serve`` under another program name (``python -m cases``, ``python -m cases.server``).

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments after the program name (default: ``sys.argv[1:]``).
    prog : str
        Program name in usage and error messages.

    Returns
    -------
    int
        Exit code (usage errors exit 2).
    """
    ap = argparse.ArgumentParser(prog=prog, description=_DESCRIPTION, epilog=_EPILOG, formatter_class=Formatter)
    add_arguments(ap)
    ap.set_defaults(parser=ap)
    return _serve(ap.parse_args(None if argv is None else list(argv)))
