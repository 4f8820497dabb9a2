"""Command line: ``qpmpc demo | backends | collect | train | evaluate | serve | run | bench``.

The subcommands live in :mod:`qpmpc.commands` (one module per group). Building the parser
imports neither torch, cvxpy, clarabel, requests, flask nor the ``surrogates`` and ``cases``
packages: each handler imports what it needs.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

__all__ = ["build_parser", "main"]

_EPILOG = """\
examples:
  qpmpc demo                                              # closed-loop MPC on a built-in model
  qpmpc collect --case bestest_air --out data/bestest_air # training data from the embedded emulator
  qpmpc train --data data/bestest_air --kind linear --lags 1 5 5 --out models/linear.pt
  qpmpc evaluate --data data/bestest_air models/linear.pt --plot linear.png
  qpmpc serve --port 8000                                 # BOPTEST-compatible server
  qpmpc run                                               # closed-loop MPC on a BOPTEST case
  qpmpc bench --quick                                     # QP benchmark (closed-loop: bench closed-loop)

`qpmpc <command> --help` describes each command."""


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("qpmpc-buildings")
    except Exception:  # noqa: BLE001 - not installed as a distribution
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    """The ``qpmpc`` parser (forwarded commands appear in the listing; :func:`main` dispatches them)."""
    from qpmpc.commands import Formatter, basic, data, models
    from qpmpc.commands.forward import HELP

    ap = argparse.ArgumentParser(prog="qpmpc", description="Fast convex-QP MPC for buildings, with learned "
                                 "surrogates, benchmarked on BOPTEST.", epilog=_EPILOG, formatter_class=Formatter)
    ap.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="command")
    basic.register(sub)
    data.register(sub)
    models.register(sub)
    for name in ("serve", "run", "bench"):
        sub.add_parser(name, help=HELP[name], add_help=False)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``qpmpc`` command; returns the exit code (usage errors exit 2)."""
    from qpmpc.commands.forward import FORWARDED

    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in FORWARDED:
        return FORWARDED[argv[0]](argv[1:])
    args = build_parser().parse_args(argv)
    return int(args.handler(args))


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
