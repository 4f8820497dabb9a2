"""``qpmpc bench kpis``: the scoreboard (:mod:`qpmpc.loop.scoreboard`) of the default configuration.

Every BOPTEST scenario × electricity price of the case, the default configuration
(:data:`qpmpc.loop.defaults.DEFAULT_CONFIG`) against the case's own controller on the same
emulator; writes ``scoreboard_<case>.csv``, the generated Markdown table and the Pareto figure
under ``--out`` and ends with ``kpi_dominated=<k>/<n> cost_ratio_mean=<x> tdis_ratio_mean=<y>``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from qpmpc.cli._common import Formatter, add_command, positive_float

__all__ = ["main", "register"]

_PRICES = ("constant", "dynamic", "highly_dynamic")
_EPILOG = """\
Tuned only on peak_heat_day and typical_cool_day with the dynamic price; every other row is
held out and marked so in the table. The last line printed is
kpi_dominated=<k>/<n> cost_ratio_mean=<x> tdis_ratio_mean=<y> (k: rows where cost and thermal
discomfort are both at most the baseline's).

examples:
  qpmpc bench kpis --quick                           # one scenario and price, one day
  qpmpc bench kpis --case bestest_air --out benchmarks/results
  qpmpc bench kpis --scenarios peak_heat_day typical_cool_day --prices dynamic --uncertainty medium"""


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """Add the flags of ``qpmpc bench kpis``."""
    ap.add_argument("--case", default="bestest_air", choices=("bestest_air", "multizone_office_simple_air"),
                    help="BOPTEST case")
    ap.add_argument("--scenarios", nargs="*", default=None, help="time periods (default: all five)")
    ap.add_argument("--prices", nargs="*", default=list(_PRICES), choices=_PRICES, help="electricity price profiles")
    ap.add_argument("--days", type=positive_float, default=None, help="days per run (default: the 14-day test)")
    ap.add_argument("--uncertainty", default=None, choices=("low", "medium", "high"),
                    help="also run the dynamic price with this temperature and solar forecast uncertainty")
    ap.add_argument("--seeds", type=int, nargs="*", default=[1, 2, 3], help="seeds of the forecast-uncertainty runs")
    ap.add_argument("--data-seed", type=int, default=None, help="seed of the excitation data (noise spread)")
    ap.add_argument("--models-dir", default="runs/models", help="cache of the excitation data")
    ap.add_argument("--out", default="benchmarks/results", help="folder of the CSV, Markdown table and figure")
    ap.add_argument("--quick", action="store_true", help="one scenario and price, one day (pipeline check)")
    ap.add_argument("--quiet", action="store_true", help="no progress on stderr")


def register(sub: Any) -> None:
    """Add ``kpis`` (a subcommand of ``bench``)."""
    ap = add_command(sub, "kpis", handler=_kpis,
                     help="the scoreboard: KPIs against the baseline, every scenario x price",
                     description=(__doc__ or "").strip().split("\n\n")[0], epilog=_EPILOG)
    add_arguments(ap)


def _kpis(args: argparse.Namespace) -> int:
    from qpmpc.loop.defaults import default_config
    from qpmpc.loop.scoreboard import run_scoreboard, summary_line, write_results
    from surrogates.control_data import power_dataset
    from surrogates.control_data_mz import vav_dataset

    base_cfg = default_config(args.case)
    cfg = base_cfg if args.data_seed is None else replace(base_cfg, data_seed=args.data_seed)
    if args.quick:
        cfg = replace(cfg, n_trajectories=4, n_steps=200)
        args.scenarios, args.prices, args.days = args.scenarios or ["peak_heat_day"], ["dynamic"], args.days or 1.0
    collect = vav_dataset if args.case == "multizone_office_simple_air" else power_dataset
    ds = collect(args.models_dir, cfg, progress=not args.quiet)
    rows = run_scoreboard(ds, args.case, config=cfg, scenarios=args.scenarios, prices=args.prices, days=args.days,
                          uncertainty=args.uncertainty, seeds=args.seeds, progress=not args.quiet)
    command = getattr(args, "command_line", None) or " ".join(["qpmpc", *sys.argv[1:]])
    paths = write_results(rows, Path(args.out), args.case, command)
    if not args.quiet:
        print(json.dumps({k: str(v) for k, v in paths.items()}), file=sys.stderr)
    print(summary_line(rows))
    return 0


def main(argv: Sequence[str] | None = None, *, prog: str = "qpmpc bench kpis") -> int:
    """``qpmpc bench kpis`` under another program name (``benchmarks/scoreboard.py``).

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
    ap = argparse.ArgumentParser(prog=prog, description=(__doc__ or "").strip().split("\n\n")[0], epilog=_EPILOG,
                                 formatter_class=Formatter)
    add_arguments(ap)
    args = ap.parse_args(None if argv is None else list(argv))
    args.command_line = " ".join([prog, *(sys.argv[1:] if argv is None else argv)])
    return _kpis(args)
