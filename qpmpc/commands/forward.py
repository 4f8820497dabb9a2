"""Commands whose argument parsing lives elsewhere: ``bench``, ``serve`` and ``run``.

* ``qpmpc bench [args]`` is :func:`qpmpc.bench.main` (the QP benchmark);
  ``qpmpc bench closed-loop [args]`` is ``main(argv)`` of ``benchmarks/bench_closed_loop.py``
  in the source checkout (``benchmarks/`` is not a package and not in the wheel).
* ``qpmpc serve [args]`` is :func:`cases.server.main` (``python -m cases.server``).
* ``qpmpc run [args]`` is ``qpmpc.loop.cli``: ``add_run_arguments(parser)`` then
  ``run_command(args)``, imported only when ``run`` is used.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from qpmpc.commands import Formatter

__all__ = ["BENCHMARKS", "FORWARDED", "HELP", "bench", "run", "serve"]

#: ``benchmarks/`` of the source checkout this package was imported from.
BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
_CLOSED_LOOP = "bench_closed_loop.py"

_BENCH_NOTE = f"""
closed-loop benchmark:
  qpmpc bench closed-loop [args]   forwards to benchmarks/{_CLOSED_LOOP} (source checkout only);
                                   see qpmpc bench closed-loop --help

examples:
  qpmpc bench --quick
  qpmpc bench --output benchmarks/table.md
  qpmpc bench closed-loop --help"""

_SERVE_EPILOG = """\
Any BOPTEST client can drive it (cases.client.BoptestClient, BOPTEST's example scripts,
qpmpc collect --url ...). Ctrl-C or SIGTERM stops serving and stops every test.

examples:
  qpmpc serve
  qpmpc serve --host 0.0.0.0 --port 8080 --max-tests 64 --quiet"""

_RUN_DESCRIPTION = "Run receding-horizon MPC in closed loop on a BOPTEST case (embedded emulator or service)."
_RUN_EPILOG = """\
examples:
  qpmpc run --days 2                          # default linear surrogate, QP-MPC vs the baseline
  qpmpc run --model models/mlp.pt --solver sqp-osqp --horizon 24"""

#: One-line help of each forwarded command, for ``qpmpc --help``.
HELP = {
    "bench": "benchmarks: QP backends (default; --quick prints speedup_vs_cvxpy_small) or `bench closed-loop`",
    "serve": "BOPTEST-compatible HTTP server hosting the embedded emulators",
    "run": "closed-loop MPC on a BOPTEST case (qpmpc.loop)",
}


def _wants_help(argv: Sequence[str]) -> bool:
    return any(a in ("-h", "--help") for a in argv)


def _error(prog: str, message: str) -> int:
    print(f"usage: {prog} [-h] ...\n{prog}: error: {message}", file=sys.stderr)
    return 2


# -------------------------------------------------------------------------------------- bench
def bench(argv: Sequence[str]) -> int:
    """``qpmpc bench``: the QP benchmark, or ``closed-loop`` for the closed-loop one."""
    argv = list(argv)
    if argv and argv[0] == "closed-loop":
        return closed_loop_bench(argv[1:])
    from qpmpc.bench import main

    try:
        return int(main(argv) or 0)
    except SystemExit as exc:
        if exc.code in (0, None) and _wants_help(argv):
            print(_BENCH_NOTE)  # qpmpc.bench's own help does not know about closed-loop
        raise


def closed_loop_bench(argv: Sequence[str], path: Path | None = None) -> int:
    """``main(argv)`` of ``benchmarks/bench_closed_loop.py``, loaded by path (not a package)."""
    prog = "qpmpc bench closed-loop"
    path = path if path is not None else BENCHMARKS / _CLOSED_LOOP
    if not path.is_file():
        return _error(prog, f"the closed-loop benchmark is not available: {path} does not exist "
                            "(benchmarks/ belongs to the source repository and is not installed with the "
                            "package: run this from a checkout that has it)")
    name = path.stem
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:  # pragma: no cover - a .py file always has a loader
        return _error(prog, f"cannot load {path}")
    module = importlib.util.module_from_spec(spec)
    folder = str(path.parent)
    added = folder not in sys.path
    if added:
        sys.path.insert(0, folder)  # as `python benchmarks/bench_closed_loop.py` would (sibling imports)
    previous = sys.modules.get(name)
    sys.modules[name] = module  # dataclasses and pickling (process pools) look the module up by name
    try:
        spec.loader.exec_module(module)
        main: Callable[[list[str]], Any] | None = getattr(module, "main", None)
        if not callable(main):
            return _error(prog, f"{path} has no main(argv) function")
        return int(main(list(argv)) or 0)
    finally:
        if previous is None:
            sys.modules.pop(name, None)
        else:
            sys.modules[name] = previous
        if added and folder in sys.path:
            sys.path.remove(folder)


# -------------------------------------------------------------------------------------- serve
def serve(argv: Sequence[str]) -> int:
    """``qpmpc serve``: :func:`cases.server.main` under the name ``qpmpc serve``."""
    try:
        from cases.server import main
    except ImportError as exc:  # pragma: no cover - cases is part of the distribution
        return _error("qpmpc serve", f"the server is not available ({exc})")
    try:
        return int(main(list(argv), prog="qpmpc serve", epilog=_SERVE_EPILOG) or 0)
    except ImportError as exc:
        if getattr(exc, "name", None) in ("flask", "werkzeug"):
            return _error("qpmpc serve", f"the server needs {exc.name}: pip install \"qpmpc-buildings[cases]\"")
        raise


# ---------------------------------------------------------------------------------------- run
def run(argv: Sequence[str]) -> int:
    """``qpmpc run``: the closed-loop runner of ``qpmpc.loop.cli``, or a clear error without it."""
    prog = "qpmpc run"
    try:
        loop_cli = importlib.import_module("qpmpc.loop.cli")
    except ModuleNotFoundError as exc:
        if exc.name not in ("qpmpc.loop", "qpmpc.loop.cli"):
            return _error(prog, f"the closed-loop runner needs the module {exc.name!r}, which is not installed")
        message = f"the closed-loop runner is not available: this version of qpmpc has no {exc.name}"
        if _wants_help(argv):
            ap = argparse.ArgumentParser(prog=prog, description=f"{_RUN_DESCRIPTION}\n\nNot available: {message}.",
                                         formatter_class=Formatter)
            ap.print_help()
            return 0
        return _error(prog, message)
    description = (loop_cli.__doc__ or "").strip() or _RUN_DESCRIPTION
    ap = argparse.ArgumentParser(prog=prog, description=description, epilog=_RUN_EPILOG, formatter_class=Formatter)
    loop_cli.add_run_arguments(ap)  # may replace the description and epilog
    args = ap.parse_args(list(argv))
    return int(loop_cli.run_command(args) or 0)


#: Forwarded commands: name -> function of the argv after the name, returning the exit code.
FORWARDED: dict[str, Callable[[Sequence[str]], int]] = {"bench": bench, "serve": serve, "run": run}
