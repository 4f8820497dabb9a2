"""``qpmpc run``: one closed loop on a BOPTEST case (embedded by default), KPIs and a plot.

Out of the box (``--kind power``, :mod:`qpmpc.loop.defaults`) it collects delivered-power
excitation data of the embedded ``bestest_air``, fits the zone temperature's ARX model in the
fan-coil's delivered heating and cooling power in closed form (data cached under
``runs/models``), runs QP-MPC with a Kalman offset estimator over the 14-day ``peak_heat_day``
scenario next to the case's own controller, prints both KPI sets and writes the artefacts and
the control figure. ``--kind linear|mlp|lstm`` or ``--model`` plan BOPTEST's own inputs with a
surrogate instead.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from qpmpc.cli._common import (
    add_case_arguments,
    add_command,
    fmt,
    nonnegative_float,
    positive_float,
    positive_int,
    resolve_case,
    unit_float,
)

if TYPE_CHECKING:
    from cases.interface import Emulator

__all__ = ["add_nonlinear_arguments", "add_planner_argument", "register"]

#: The cases of the delivered-power default controllers, and the kinds of model ``--kind`` takes.
POWER_CASE = "bestest_air"
POWER_CASES = (POWER_CASE, "multizone_office_simple_air")
KINDS = ("power", "linear", "mlp", "lstm")
#: Filter gain of the band shift of the surrogate kinds (``--offset-gain``).
OFFSET_GAIN = 0.3

_KPI_ROWS = (("ener_tot", "energy (kWh/m²)"), ("cost_tot", "cost (/m²)"), ("tdis_tot", "discomfort (Kh/zone)"),
             ("idis_tot", "CO2 discomfort (ppmh/zone)"), ("emis_tot", "emissions (kgCO2/m²)"))

_EPILOG = """\
examples:
  qpmpc run --days 2                          # the default controller vs the baseline, 2 days
  qpmpc run --kind linear                     # a linear ARX surrogate of BOPTEST's inputs instead
  qpmpc run --model models/mlp.pt --planner sqp-osqp --horizon 24
  qpmpc run --case-file my_building.toml --start-day 20 --days 1   # a building of your own"""


def add_nonlinear_arguments(ap: argparse.ArgumentParser) -> None:
    """Add the flags of the MLP/LSTM planners shared by ``qpmpc run`` and ``qpmpc bench closed-loop``."""
    ap.add_argument("--trust-radius", type=nonnegative_float, default=0.0,
                    help="SQP adaptive trust region as a fraction of each input's range (0: none)")
    ap.add_argument("--precision", default="float64", choices=("float64", "float32"),
                    help="arithmetic of an MLP/LSTM surrogate's rollouts and linearisations (float32: about 2x "
                         "faster)")


def add_planner_argument(ap: argparse.ArgumentParser, help: str) -> None:
    """``--planner`` (alias ``--solver``): a planner by benchmark name."""
    ap.add_argument("--planner", "--solver", dest="planner", default=None, metavar="PLANNER", help=help)


def register(sub: Any) -> None:
    """Add ``run``."""
    ap = add_command(sub, "run", handler=_run, help="closed-loop MPC on a BOPTEST case (qpmpc.loop)",
                     description=(__doc__ or "").strip(), epilog=_EPILOG)
    add_case_arguments(ap)
    ap.add_argument("--model", default=None, metavar="PT",
                    help="saved surrogate (qpmpc train); default: the --kind model collected and fitted on the "
                         "embedded case, cached in --models-dir")
    ap.add_argument("--kind", default=None, choices=KINDS,
                    help="model when --model is not given: 'power' (bestest_air's default: the zone's ARX in the "
                         "fan-coil's delivered power with the Kalman offset estimator, qpmpc.loop.defaults), or a "
                         "surrogate of the BOPTEST inputs ('linear', the default of the other cases; 'mlp', 'lstm')")
    add_planner_argument(ap, "qp-<backend> (linear model), sqp-<backend>, gdm or slsqp; default qp-clarabel for a "
                             "linear model, sqp-clarabel otherwise")
    ap.add_argument("--period", default="peak_heat_day", help="BOPTEST time period (7-day warmup + 14-day test)")
    ap.add_argument("--start-day", type=_day_of_year, default=None, metavar="DAY",
                    help="start on this day of the year (1-based, fractions allowed) instead of a --period; default "
                         "for a case without scenario periods: the first day of its start window")
    ap.add_argument("--warmup-days", type=nonnegative_float, default=1.0, metavar="DAYS",
                    help="warmup under the building's own control before a --start-day run")
    ap.add_argument("--price", default="dynamic", choices=("constant", "dynamic", "highly_dynamic"),
                    help="BOPTEST electricity price scenario")
    ap.add_argument("--days", type=positive_float, default=None, help="days to run (default: the whole 14-day test)")
    ap.add_argument("--horizon", type=positive_int, default=None,
                    help="MPC horizon (control steps; default 10, with --kind power the default configuration's)")
    ap.add_argument("--step", type=positive_float, default=900.0, help="control step (s)")
    ap.add_argument("--url", default=None, help="BOPTEST service URL (default: the embedded emulator)")
    ap.add_argument("--out", default=None, help="artefact folder (default runs/<case>-<period>-<planner>)")
    ap.add_argument("--models-dir", default="runs/models", help="cache of the default dataset and surrogate")
    ap.add_argument("--offset-gain", type=unit_float, default=None,
                    help="offset-free comfort of the surrogate kinds: filter gain of the zone-temperature prediction "
                         f"error that shifts the comfort band (0: off; default {OFFSET_GAIN}; 'power' uses its "
                         "Kalman offset estimator instead)")
    ap.add_argument("--sqp-iterations", type=positive_int, default=6,
                    help="SQP iteration cap per control step (1: real-time iteration)")
    add_nonlinear_arguments(ap)
    ap.add_argument("--no-baseline", action="store_true", help="skip the baseline-controller run")
    ap.add_argument("--no-plot", action="store_true", help="do not write control.png")
    ap.add_argument("--quiet", action="store_true", help="no progress bars")


def _day_of_year(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a day of the year in [1, 366), received {text!r}") from None
    if not 1.0 <= v < 366.0:
        raise argparse.ArgumentTypeError(f"expected a day of the year in [1, 366), received {text!r}")
    return v


def _start(args: argparse.Namespace, ap: argparse.ArgumentParser) -> tuple[str | None, float | None, str]:
    """Return ``(time_period, start_time_s, label)`` of the run.

    The run is a scenario period of the case, or a start day (``--start-day``, else the first day of the start
    window of a case without periods).
    """
    from cases.specs import get_spec

    spec = get_spec(args.case)
    if args.start_day is not None:
        return None, (args.start_day - 1.0) * 86400.0, f"day{args.start_day:g}"
    if args.period in spec.days or (args.url and not spec.days):
        return args.period, None, args.period
    if spec.days:
        ap.error(f"--period: expected one of the time periods of {args.case} {list(spec.days)}, "
                 f"received {args.period!r} (or give --start-day)")
    first = max(spec.start_window_s[0], args.warmup_days * 86400.0)
    start = float(math.ceil(first / 86400.0) * 86400.0)
    return None, start, f"day{start / 86400.0 + 1:g}"


def _emulator(args: argparse.Namespace) -> Emulator:
    if args.url:
        from cases.client import BoptestClient

        return BoptestClient(args.url, testcase=args.case)
    from cases.emulators import make_emulator

    return make_emulator(args.case)


def _run(args: argparse.Namespace) -> int:
    from qpmpc.errors import ProblemError
    from qpmpc.loop.pipeline import build_controller, formulation_for
    from qpmpc.loop.planners import loop_sqp
    from qpmpc.loop.runner import run_closed_loop
    from surrogates.pipeline import default_surrogate, planning_model

    resolve_case(args, args.parser)
    period, start_s, where = _start(args, args.parser)
    progress = not args.quiet
    kind = args.kind or ("power" if args.case in POWER_CASES and not args.model else "linear")
    if kind == "power":
        return _run_power(args, period, start_s, where)
    if args.model:
        from surrogates import Surrogate

        path = Path(args.model)
        if not path.exists():
            print(f"qpmpc run: error: --model: expected a saved surrogate file, got {str(path)!r} (not found)",
                  file=sys.stderr)
            return 2
        surrogate = Surrogate.load(path)
    else:
        if progress:
            print(f"default {args.kind} surrogate of {args.case} (cached in {args.models_dir}) …", file=sys.stderr)
        surrogate = default_surrogate(args.case, args.models_dir, kind=kind, progress=progress)
    planner = args.planner or ("qp-clarabel" if surrogate.config.kind == "linear" else "sqp-clarabel")
    try:
        model = planning_model(surrogate, args.precision)
        f = formulation_for(model, args.case, horizon=args.horizon or 10, step_s=args.step,
                            electricity_price=args.price)
        sqp = loop_sqp(args.trust_radius, max_iter=args.sqp_iterations)
        ctl = build_controller(planner, f, model, sqp=sqp)
    except ProblemError as exc:
        print(f"qpmpc run: error: {exc}", file=sys.stderr)
        return 2
    days = args.days if args.days is not None or period is not None else 1.0  # a start day: one day by default
    steps = None if days is None else max(1, int(round(days * 86400.0 / args.step)))
    label = f"{surrogate.config.kind} {planner}"
    out = Path(args.out or f"runs/{args.case}-{where}-{planner}")
    start = {"time_period": period} if period is not None else {"start_time_s": start_s,
                                                                 "warmup_s": args.warmup_days * 86400.0}
    offset_gain = OFFSET_GAIN if args.offset_gain is None else args.offset_gain
    res = run_closed_loop(_emulator(args), f, ctl, steps=steps, name=label, progress=progress,
                          offset_gain=offset_gain, **start)
    return _report(args, f, res, label, out, steps, start, where)


def _run_power(args: argparse.Namespace, period: str | None, start_s: float | None, where: str) -> int:
    """Build the default controller of bestest_air (:func:`qpmpc.loop.defaults.build_default`)."""
    from dataclasses import replace

    from qpmpc.errors import ProblemError
    from qpmpc.loop.defaults import build_default, default_config
    from qpmpc.loop.runner import run_closed_loop
    from surrogates.control_data import power_dataset
    from surrogates.control_data_mz import vav_dataset

    ap: argparse.ArgumentParser = args.parser
    if args.model:
        ap.error("--kind power: the delivered-power model is fitted by the command; --model takes a surrogate")
    if args.case not in POWER_CASES:
        ap.error(f"--kind power: expected --case among {list(POWER_CASES)} (a fan-coil unit or the VAV zone "
                 f"powers), got {args.case!r}")
    if args.offset_gain is not None:
        ap.error("--offset-gain: the 'power' controller removes offsets with its Kalman estimator; "
                 "use --kind linear for the filtered band shift")
    base_cfg = default_config(args.case)
    planner = args.planner or base_cfg.planner
    cfg = replace(base_cfg, horizon=args.horizon or base_cfg.horizon, step_s=args.step, planner=planner)
    progress = not args.quiet
    collect = vav_dataset if args.case != POWER_CASE else power_dataset
    try:
        ds = collect(args.models_dir, cfg, progress=progress)
        built = build_default(ds, electricity_price=args.price, config=cfg)
    except ProblemError as exc:
        print(f"qpmpc run: error: {exc}", file=sys.stderr)
        return 2
    days = args.days if args.days is not None or period is not None else 1.0
    steps = None if days is None else max(1, int(round(days * 86400.0 / args.step)))
    label = cfg.label
    out = Path(args.out or f"runs/{args.case}-{where}-{planner}")
    start = {"time_period": period} if period is not None else {"start_time_s": start_s,
                                                                 "warmup_s": args.warmup_days * 86400.0}
    res = run_closed_loop(_emulator(args), built.formulation, built.controller, steps=steps, name=label,
                          progress=progress, estimator=built.estimator, **start)
    return _report(args, built.formulation, res, label, out, steps, start, where)


def _report(args: argparse.Namespace, f: Any, res: Any, label: str, out: Path, steps: int | None,
            start: dict[str, Any], where: str) -> int:
    """Save the run, run the baseline beside it, print both sets of KPIs, plot."""
    from qpmpc.loop.artifacts import plot_run
    from qpmpc.loop.runner import run_baseline

    progress = not args.quiet
    res.save(out / "mpc")
    runs = [res]
    base = None
    if not args.no_baseline:
        base = run_baseline(_emulator(args), f, steps=steps, progress=progress, **start)
        base.save(out / "baseline")
        runs.insert(0, base)
    print(f"{args.case} · {where} · price {args.price} · {res.steps} steps of {args.step:g} s")
    if f.fixed_inputs:
        print("held constant as in the surrogate's data: " + ", ".join(f"{n}={v:g}" for n, v in f.fixed_inputs))
    w = max(20, len(label) + 2)
    print(f"{'KPI':<28}{label:>{w}}" + (f"{'baseline':>14}" if base else ""))
    for key, title in _KPI_ROWS:
        row = f"{title:<28}{fmt(res.kpis.get(key)):>{w}}"
        if base:
            row += f"{fmt(base.kpis.get(key)):>14}"
        print(row)
    s = res.summary()
    print(f"step time median {s['step_time_median_s'] * 1e3:.2f} ms, p90 {s['step_time_p90_s'] * 1e3:.2f} ms; "
          f"fallbacks {s['fallbacks']} {json.dumps(s['sources'])}")
    if not args.no_plot:
        png = plot_run(runs, out / "control.png")
        print(f"plot: {png}")
    print(f"artefacts: {out}")
    return 0 if res.completed else 1
