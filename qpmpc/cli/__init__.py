"""The ``qpmpc`` command line: one parser, one registration mechanism, every command of the project.

Commands (``qpmpc <command> --help`` describes each)::

    demo | backends                   qpmpc.cli.basic
    collect                           qpmpc.cli.data
    train | evaluate                  qpmpc.cli.models
    surrogates table|lag-study|ensemble  qpmpc.cli.surrogates (also python -m surrogates)
    run                               qpmpc.cli.run
    bench [closed-loop]               qpmpc.cli.bench, qpmpc.cli.closed_loop
    serve                             qpmpc.cli.serve (also python -m cases)

Every module has ``register(subparsers)`` (:func:`qpmpc.cli._common.add_command`) and shares the
validators of :mod:`qpmpc.cli._common`. The command line is the one place that composes the
core, the closed loop (:mod:`qpmpc.loop`), :mod:`surrogates` and :mod:`cases`; building the parser
imports none of torch, cvxpy, clarabel, requests, flask, ``surrogates`` or ``cases``: each handler
imports what it needs.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

__all__ = ["COMMAND_MODULES", "build_parser", "main"]

#: The command modules, in the order of ``qpmpc --help``.
COMMAND_MODULES = ("basic", "data", "models", "surrogates", "serve", "run", "bench")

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
    """Build the ``qpmpc`` parser: every module of :data:`COMMAND_MODULES` registers its commands.

    Returns
    -------
    argparse.ArgumentParser
        Parsed arguments carry ``handler`` (function of the arguments returning the exit code)
        and ``parser`` (the command's parser, for ``parser.error``).
    """
    from qpmpc.cli._common import Formatter

    ap = argparse.ArgumentParser(prog="qpmpc", description="Fast convex-QP MPC for buildings, with learned "
                                 "surrogates, benchmarked on BOPTEST.", epilog=_EPILOG, formatter_class=Formatter)
    ap.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="command")
    for name in COMMAND_MODULES:
        importlib.import_module(f"qpmpc.cli.{name}").register(sub)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``qpmpc`` command.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments after ``qpmpc`` (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code (usage errors exit 2 through ``SystemExit``).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.argv = argv
    return int(args.handler(args))


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
