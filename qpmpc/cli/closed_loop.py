r"""``qpmpc bench closed-loop``: every planner of every surrogate in closed loop, and side by side.

For each case and surrogate (Linear, MLP, LSTM; trained once and cached, or given with
``--model``) the command runs :func:`qpmpc.loop.benchmark.run_case` (every planner of the model
in closed loop, then all of them side by side on the same step data and warm start, plus the
case's own baseline controller) and writes the Markdown report :func:`tables`, ``results.json``,
the runs and the control figures. ``benchmarks/bench_closed_loop.py`` is this command with the
paper's reference numbers in the report (the committed ``benchmarks/RESULTS_closed_loop.md``).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from qpmpc.cli._common import add_case_arguments, add_command, positive_float, resolve_cases, unit_float
from qpmpc.cli.run import add_nonlinear_arguments

__all__ = ["CASES", "QUICK_DAYS", "Reference", "Settings", "main", "register", "run_benchmark", "tables"]

CASES = ("bestest_air", "multizone_office_simple_air")
KINDS = ("linear", "mlp", "lstm")
#: Days of each period in ``--quick`` mode.
QUICK_DAYS = 0.125

#: Reference numbers of a report's rows: case -> (model, planner) -> (power kWh/m², discomfort Kh/zone, time s).
Reference = Mapping[str, Mapping[tuple[str, str], tuple[float, float, float]]]


@dataclass(frozen=True)
class Settings:
    """What one benchmark run does (see :func:`main` for the flags)."""

    cases: tuple[str, ...]
    period: dict[str, str]
    days: float
    price: str
    kinds: tuple[str, ...]
    data: dict[str, tuple[int, int]]
    epochs: dict[str, int]
    hidden: int
    models_dir: Path
    out_dir: Path
    quick: bool
    pretrained: dict[tuple[str, str], Path] = field(default_factory=dict)
    offset_gain: float = 0.3
    trust_radius: float = 0.0
    precision: str = "float64"

    @classmethod
    def preset(cls, quick: bool, *, cases: Sequence[str] = CASES, period: str = "peak_heat_day",
               days: float | None = None, price: str = "dynamic", kinds: Sequence[str] = KINDS,
               models_dir: str | Path = "runs/bench-models", out_dir: str | Path | None = None,
               offset_gain: float = 0.3, trust_radius: float = 0.0,
               pretrained: dict[tuple[str, str], Path] | None = None, precision: str = "float64") -> Settings:
        """Return the ``--quick`` (small data and networks, a few steps) or the full settings of :func:`main`."""
        return cls(
            cases=tuple(cases), period={c: period for c in cases},
            days=days if days is not None else (QUICK_DAYS if quick else 14.0),
            price=price, kinds=tuple(kinds),
            data={"bestest_air": (12, 300), "multizone_office_simple_air": (6, 300)} if quick else
                 {"bestest_air": (120, 500), "multizone_office_simple_air": (60, 600)},
            epochs={"linear": 1, "mlp": 3, "lstm": 2} if quick else {"linear": 1, "mlp": 40, "lstm": 30},
            hidden=32 if quick else 256, models_dir=Path(models_dir),
            out_dir=Path(out_dir or ("runs/bench-closed-loop-quick" if quick else "runs/bench-closed-loop")),
            quick=quick, pretrained=dict(pretrained or {}), offset_gain=offset_gain, trust_radius=trust_radius,
            precision=precision)

    @property
    def steps(self) -> int:
        """Control steps of 900 s in every loop."""
        return max(1, int(round(self.days * 96)))


def _models(case: str, s: Settings, progress: bool) -> dict[str, Any]:
    """Return the planning models of ``case``: saved surrogates (``--model``) or trained and cached ones."""
    from surrogates import Surrogate
    from surrogates.pipeline import benchmark_surrogate, planning_model

    out = {}
    for kind in s.kinds:
        if (case, kind) in s.pretrained:
            sur = Surrogate.load(s.pretrained[(case, kind)])
        else:
            sur = benchmark_surrogate(case, kind, data=s.data[case], epochs=s.epochs[kind], hidden=s.hidden,
                                      models_dir=s.models_dir, progress=progress)
        out[kind] = planning_model(sur, s.precision)
    return out


def run_benchmark(settings: Settings, progress: bool = True) -> list[dict[str, Any]]:
    """:func:`~qpmpc.loop.benchmark.run_case` of every case of ``settings``.

    Parameters
    ----------
    settings : Settings
        Cases, scenario, surrogates and output folder.
    progress : bool
        Progress bars and training times on stderr.

    Returns
    -------
    list of dict
        One result per case (:func:`~qpmpc.loop.benchmark.run_case`).
    """
    from qpmpc.loop.benchmark import run_case
    from qpmpc.loop.planners import loop_sqp

    return [run_case(c, _models(c, settings, progress), period=settings.period[c], steps=settings.steps,
                     price=settings.price, out_dir=settings.out_dir, offset_gain=settings.offset_gain,
                     sqp=loop_sqp(settings.trust_radius), progress=progress)
            for c in settings.cases]


def _f(v: Any, spec: str = ".4g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    return format(v, spec)


def tables(results: Sequence[dict[str, Any]], command: str, settings: Settings, wall_s: float,
           reference: Reference | None = None) -> str:
    """Render the Markdown report of :func:`run_benchmark`'s results.

    Parameters
    ----------
    results : sequence of dict
        :func:`run_benchmark`'s results.
    command : str
        The command line that produced them (printed in the header).
    settings : Settings
        The settings they were run with.
    wall_s : float
        Wall time of the run (s).
    reference : mapping, optional
        Reference numbers per case and (model, planner), e.g. the paper's (``benchmarks/bench_closed_loop.py``):
        a column ``paper: power / discomfort / time`` when given.

    Returns
    -------
    str
    """
    from qpmpc.loop.benchmark import LABEL, speedup_min

    pre = (f"; pre-trained surrogates: {', '.join(f'{c}:{k}={p}' for (c, k), p in settings.pretrained.items())}"
           if settings.pretrained else "")
    lines = ["# Closed-loop benchmark: the paper's Tables 3 and 4 on the embedded emulators", "",
             f"Command: `{command}`  ", f"Machine: {platform.machine()}, {platform.processor() or 'cpu'}, "
             f"Python {platform.python_version()}; wall time {wall_s:.0f} s.  ",
             f"Settings: {settings.days:g} day(s) of each period at 900 s steps, horizon 10, price `{settings.price}`, "
             f"offset gain {settings.offset_gain:g}, SQP trust radius {settings.trust_radius:g} of each input range, "
             f"surrogate arithmetic {settings.precision}, "
             f"data per case {dict(settings.data)} (trajectories × steps), epochs {dict(settings.epochs)}, "
             f"width {settings.hidden}{pre}.", ""]
    paper_head, paper_rule = (" paper: power / discomfort / time |", "---|") if reference is not None else ("", "")
    for r in results:
        lines += [f"## {r['case']} · `{r['period']}` · {r['steps']} steps", "",
                  "| Model | Solver | Power (kWh/m²) | Discomfort (Kh/zone) | Cost (/m²) | median step (s) "
                  f"| p90 step (s) | mean objective | fallbacks |{paper_head}",
                  f"|---|---|---|---|---|---|---|---|---|{paper_rule}"]
        ref = (reference or {}).get(r["case"], {})
        for row in r["rows"]:
            cells = [row["model"], LABEL.get(row["solver"], row["solver"]), _f(row["ener_tot"]), _f(row["tdis_tot"]),
                     _f(row["cost_tot"]), _f(row["step_time_median_s"], ".3g"), _f(row["step_time_p90_s"], ".3g"),
                     _f(row["objective_mean"]), str(row["fallbacks"])]
            if reference is not None:
                p = ref.get((row["model"], row["solver"]))
                cells.append(f"{p[0]:g} / {p[1]:g} / {p[2]:g}" if p else "")
            lines.append("| " + " | ".join(cells) + " |")
        lines += ["", "Side by side (same step data and warm start at every step of one loop per model):", "",
                  "| Model | Solver | within 1e-6 of best | ≤ better paper solver | median step (s) | p90 step (s) "
                  "| speed-up vs GDM | speed-up vs SLSQP | mean objective | failed |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for kind, shares in r["side_by_side"].items():
            for name, v in shares.items():
                sg = shares["gdm"]["time_median_s"] / v["time_median_s"] if "gdm" in shares else math.nan
                ss = shares["slsqp"]["time_median_s"] / v["time_median_s"] if "slsqp" in shares else math.nan
                lines.append(f"| {kind} | {LABEL[name]} | {v['within_1e-6_of_best']:.1%} | {v['le_best_paper']:.1%} | "
                             f"{_f(v['time_median_s'], '.3g')} | {_f(v['time_p90_s'], '.3g')} | {_f(sg, '.0f')}× | "
                             f"{_f(ss, '.0f')}× | {_f(v['objective_mean'])} | {v['failed_steps']} |")
        lines += ["", f"Control figure: `{r['plot']}`", ""]
    lines.append(f"qp_speedup_vs_paper_solvers_min={speedup_min(results):.1f}")
    return "\n".join(lines) + "\n"


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """Add the flags of ``qpmpc bench closed-loop``."""
    ap.add_argument("--quick", action="store_true", help=f"small data and networks, {QUICK_DAYS:g} day of each case")
    add_case_arguments(ap, cases=True)
    ap.add_argument("--days", type=positive_float, default=None,
                    help=f"days of each period (default 14; quick {QUICK_DAYS:g})")
    ap.add_argument("--period", default="peak_heat_day", help="BOPTEST time period of every case")
    ap.add_argument("--price", default="dynamic", choices=("constant", "dynamic", "highly_dynamic"),
                    help="BOPTEST electricity price scenario")
    ap.add_argument("--kinds", nargs="+", default=list(KINDS), choices=KINDS, help="surrogate kinds")
    ap.add_argument("--models-dir", default="runs/bench-models", help="cache of datasets and trained surrogates")
    ap.add_argument("--out", default=None,
                    help="folder of the report, runs and figures (default runs/bench-closed-loop[-quick])")
    ap.add_argument("--model", action="append", default=[], metavar="CASE:KIND=PT",
                    help="use this saved surrogate (qpmpc train) instead of training one, e.g. "
                         "bestest_air:mlp=models/mlp.pt")
    ap.add_argument("--offset-gain", type=unit_float, default=0.3, help="offset-free comfort filter gain (0: off)")
    add_nonlinear_arguments(ap)
    ap.add_argument("--quiet", action="store_true", help="no progress bars")


def register(sub: Any) -> None:
    """Add ``closed-loop`` (a subcommand of ``bench``)."""
    ap = add_command(sub, "closed-loop", handler=_closed_loop,
                     help="the paper's Tables 3 and 4: every planner of every surrogate in closed loop",
                     description=(__doc__ or "").strip().split("\n\n")[0],
                     epilog="examples:\n  qpmpc bench closed-loop --quick            # a few minutes\n"
                            "  qpmpc bench closed-loop --cases bestest_air --kinds linear --days 1")
    add_arguments(ap)


def settings_from(args: argparse.Namespace, ap: argparse.ArgumentParser) -> Settings:
    """Return the :class:`Settings` of parsed ``closed-loop`` arguments; bad values are usage errors of ``ap``."""
    pretrained: dict[tuple[str, str], Path] = {}
    for spec in args.model:
        key, sep, path = spec.partition("=")
        case_, sep2, kind_ = key.partition(":")
        if not sep or not sep2 or kind_ not in KINDS or not Path(path).exists():
            ap.error(f"--model: expected CASE:KIND=PATH with KIND in {list(KINDS)} and an existing file, got {spec!r}")
        pretrained[(case_, kind_)] = Path(path)
    resolve_cases(args, ap, list(CASES))
    return Settings.preset(args.quick, cases=args.cases, period=args.period, days=args.days, price=args.price,
                           kinds=args.kinds, models_dir=args.models_dir, out_dir=args.out,
                           offset_gain=args.offset_gain, trust_radius=args.trust_radius, pretrained=pretrained,
                           precision=args.precision)


def run_and_report(settings: Settings, command: str, *, progress: bool = True,
                   reference: Reference | None = None) -> str:
    """Run the benchmark, write ``RESULTS_closed_loop.md`` and ``results.json`` to ``settings.out_dir``.

    Returns
    -------
    str
        The Markdown report (:func:`tables`).
    """
    t0 = time.perf_counter()
    results = run_benchmark(settings, progress=progress)
    text = tables(results, command, settings, time.perf_counter() - t0, reference)
    settings.out_dir.mkdir(parents=True, exist_ok=True)
    (settings.out_dir / "RESULTS_closed_loop.md").write_text(text)
    (settings.out_dir / "results.json").write_text(json.dumps(results, indent=1, default=str) + "\n")
    return text


def _closed_loop(args: argparse.Namespace) -> int:
    settings = settings_from(args, args.parser)
    text = run_and_report(settings, " ".join(["qpmpc", *args.argv]), progress=not args.quiet)
    print(text, end="")
    return 0


def main(argv: Sequence[str] | None = None, *, prog: str = "qpmpc bench closed-loop",
         reference: Reference | None = None) -> int:
    """``qpmpc bench closed-loop`` under another program name, optionally with reference numbers.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments after the program name (default: ``sys.argv[1:]``).
    prog : str
        Program name in usage and error messages and in the report's command line.
    reference : mapping, optional
        Reference numbers of the report's rows (:func:`tables`).

    Returns
    -------
    int
        Exit code (usage errors exit 2).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(prog=prog, description=(__doc__ or "").strip().split("\n\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_arguments(ap)
    args = ap.parse_args(argv)
    settings = settings_from(args, ap)
    text = run_and_report(settings, " ".join([prog, *argv]), progress=not args.quiet, reference=reference)
    print(text, end="")
    return 0
