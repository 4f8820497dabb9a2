"""``qpmpc bench``: the receding-horizon QP benchmark (:mod:`qpmpc.bench`), and ``bench closed-loop``."""

from __future__ import annotations

import argparse
from typing import Any

from qpmpc.cli import closed_loop, kpis
from qpmpc.cli._common import add_command, positive_float, positive_int

__all__ = ["register"]

_EPILOG = """\
closed-loop benchmark:
  qpmpc bench closed-loop [args]   the paper's Tables 3 and 4 on the embedded emulators;
                                   see qpmpc bench closed-loop --help
  qpmpc bench kpis [args]          the scoreboard: KPIs against the baseline controller on
                                   every scenario x price; see qpmpc bench kpis --help

examples:
  qpmpc bench --quick
  qpmpc bench --output benchmarks/table.md
  qpmpc bench closed-loop --quick
  qpmpc bench kpis --quick"""


def register(sub: Any) -> None:
    """Add ``bench`` and its subcommands ``closed-loop`` and ``kpis``."""
    ap = add_command(sub, "bench", handler=_bench,
                     help="benchmarks: QP backends (default; --quick prints speedup_vs_cvxpy_small) or "
                          "`bench closed-loop`",
                     description="Receding-horizon QP benchmark: backends side by side on the same sequences of "
                                 "problems (qpmpc.bench); `qpmpc bench closed-loop` is the closed-loop one.",
                     epilog=_EPILOG)
    ap.add_argument("--quick", action="store_true", help="smallest size, OSQP native vs cvxpy only")
    ap.add_argument("--steps", type=positive_int, default=200, help="receding-horizon steps per size")
    ap.add_argument("--sizes", default=None, help="comma-separated subset of S1,S2,S3")
    ap.add_argument("--eps", type=positive_float, default=1e-4,
                    help="OSQP tolerance (eps_abs = eps_rel) for native and cvxpy")
    ap.add_argument("--output", default=None, help="write the Markdown table to this file")
    sub_bench = ap.add_subparsers(dest="bench_command", metavar="{closed-loop,kpis}")
    closed_loop.register(sub_bench)
    kpis.register(sub_bench)


def _bench(args: argparse.Namespace) -> int:
    from qpmpc.bench import SIZES, run_size, table

    ap: argparse.ArgumentParser = args.parser
    sizes = ["S1"] if args.quick else (args.sizes.split(",") if args.sizes else list(SIZES))
    for s in sizes:
        if s not in SIZES:
            ap.error(f"--sizes: expected names among {sorted(SIZES)}, got {s!r}")
    rows = []
    for s in sizes:
        rows += run_size(s, args.steps, quick=args.quick, eps=args.eps)
    text = table(rows)
    print(text)
    if args.output:
        with open(args.output, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    if "S1" in sizes:
        native = next(r for r in rows if r.size == "S1" and r.name == "qpmpc osqp (tuned)").stats()["median"]
        cvx = next(r for r in rows if r.size == "S1" and r.name == "cvxpy + OSQP").stats()["median"]
        print(f"speedup_vs_cvxpy_small={cvx / native:.1f}")
    return 0
