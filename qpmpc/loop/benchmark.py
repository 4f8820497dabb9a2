r"""The paper's closed-loop benchmark (its Tables 3 and 4), with our QP/SQP planners beside its baselines.

For each case and surrogate (Linear, MLP, LSTM) and each planner of that model
(Linear: GDM, SLSQP, QP-OSQP, QP-Clarabel; MLP/LSTM: GDM, SLSQP, SQP-OSQP, SQP-Clarabel),
plus the case's own baseline controller:

* **closed loop**: the planner drives the embedded emulator over the scenario; the row reports
  BOPTEST's KPIs (power ``ener_tot`` kWh/m², thermal discomfort ``tdis_tot`` Kh/zone, cost
  ``cost_tot`` /m²), the median and p90 wall time per MPC step and the mean objective;
* **side by side**: in one further closed loop per model (driven by its first QP/SQP planner),
  at every step *every* planner of the model solves the same step data from the same warm start
  (the driver's shifted plan); each plan is scored with the same objective on the nonlinear
  surrogate (:func:`qpmpc.sqp.mpc_objective`). Reported: the share of steps where a planner's
  objective is within 1e-6 (relative) of the best planner's, the share where it is ≤ the better
  paper baseline's (within 1e-9 relative), and the median/p90 step time measured there, in the
  same process, on the same data. The speed-up line is computed from these side-by-side times.

:func:`main` is ``qpmpc bench closed-loop`` and ``benchmarks/bench_closed_loop.py``.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from qpmpc.loop.cli import add_nonlinear_arguments
from qpmpc.loop.formulation import CaseFormulation
from qpmpc.loop.pipeline import (
    build_controller,
    default_dataset,
    formulation_for,
    predictor_for,
)
from qpmpc.loop.runner import RunResult, run_baseline, run_closed_loop
from qpmpc.problem import ResolvedStep, StepData
from qpmpc.sqp import mpc_objective

__all__ = ["LABEL", "PAPER_TABLES", "PLANNERS", "Settings", "SideBySide", "main", "run_benchmark", "run_case", "speedup_min", "tables"]

PLANNERS = {"linear": ("gdm", "slsqp", "qp-osqp", "qp-clarabel"),
            "mlp": ("gdm", "slsqp", "sqp-osqp", "sqp-clarabel"),
            "lstm": ("gdm", "slsqp", "sqp-osqp", "sqp-clarabel")}
PAPER = ("gdm", "slsqp")
CASES = ("bestest_air", "multizone_office_simple_air")
#: Days of each period in ``--quick`` mode.
QUICK_DAYS = 0.125
LABEL = {"gdm": "GDM", "slsqp": "SLSQP", "qp-osqp": "QP-OSQP", "qp-clarabel": "QP-Clarabel",
         "sqp-osqp": "SQP-OSQP", "sqp-clarabel": "SQP-Clarabel"}
#: Paper's Tables 3 and 4: (model, solver) -> (power kWh/m², discomfort Kh/zone, time s).
PAPER_TABLES = {
    "bestest_air": {("linear", "gdm"): (0.0189, 1556, 1.607), ("linear", "slsqp"): (0.2551, 1528, 0.933),
                    ("mlp", "gdm"): (4.804, 2.935, 1.694), ("mlp", "slsqp"): (5.059, 5.207, 1.684),
                    ("lstm", "gdm"): (4.818, 2.081, 0.620), ("lstm", "slsqp"): (4.943, 4.415, 0.661)},
    "multizone_office_simple_air": {("linear", "gdm"): (2.807, 10.44, 1.504), ("linear", "slsqp"): (2.487, 11.40, 1.600),
                                    ("mlp", "gdm"): (3.458, 4.054, 1.782), ("mlp", "slsqp"): (2.778, 3.154, 2.144),
                                    ("lstm", "gdm"): (2.222, 124.7, 0.570), ("lstm", "slsqp"): (2.880, 35.48, 0.818)},
}


@dataclass
class SideBySide:
    """A planner that, at every step, runs every planner of a model on the same data and warm start.

    It returns the driver's result (so it can drive an :class:`~qpmpc.MPCController`) and keeps,
    per planner, the objective of its plan on the nonlinear ``model`` and its wall time.
    """

    planners: dict[str, Any]
    driver: str
    model: Any
    objectives: dict[str, list[float]] = field(default_factory=dict)
    times: dict[str, list[float]] = field(default_factory=dict)
    _last: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.problem = self.planners[self.driver].problem
        for name in self.planners:
            self.objectives[name] = []
            self.times[name] = []

    def solve(self, data: StepData) -> Any:
        pb = self.problem
        st = ResolvedStep.from_data(pb, data)
        warm = None if self._last is None else np.vstack([self._last[1:], self._last[-1:]])
        out = None
        for name, planner in self.planners.items():
            t0 = time.perf_counter()
            try:
                res = planner.solve(data) if name.startswith("qp-") else planner.solve(data, u_init=warm)
            except Exception as exc:  # noqa: BLE001 - a planner's failure is recorded, never fatal
                res, msg = None, str(exc)
            dt = time.perf_counter() - t0
            J = math.nan
            if res is not None and res.status.has_solution:
                u = np.clip(res.u, st.u_min, st.u_max)
                y = self.model.rollout(st.y_past, st.u_past, st.d_past, u, st.d)
                J = mpc_objective(pb, st, u, y)
            self.objectives[name].append(J)
            self.times[name].append(dt)
            if name == self.driver:
                out = res
                if res is None:
                    raise RuntimeError(f"driver {name} raised: {msg}")
        if out.status.has_solution:
            self._last = np.asarray(out.u)
        return out

    def shares(self) -> dict[str, dict[str, float]]:
        """Per planner: share of steps within 1e-6 of the best, and ≤ the better paper baseline."""
        names = list(self.planners)
        J = np.array([self.objectives[n] for n in names], dtype=np.float64)  # (planners, steps)
        Jf = np.where(np.isfinite(J), J, np.inf)
        best = Jf.min(axis=0)
        paper = [i for i, n in enumerate(names) if n in PAPER]
        base = Jf[paper].min(axis=0) if paper else np.full(J.shape[1], np.inf)
        out = {}
        for i, n in enumerate(names):
            within = Jf[i] <= best + 1e-6 * np.abs(best) + 1e-12
            le_base = Jf[i] <= base + 1e-9 * np.abs(base) + 1e-12
            t = np.array(self.times[n])
            out[n] = {"within_1e-6_of_best": float(within.mean()) if J.shape[1] else math.nan,
                      "le_best_paper": float(le_base.mean()) if J.shape[1] else math.nan,
                      "time_median_s": float(np.median(t)) if t.size else math.nan,
                      "time_p90_s": float(np.percentile(t, 90)) if t.size else math.nan,
                      "objective_mean": float(np.mean(J[i][np.isfinite(J[i])])) if np.isfinite(J[i]).any() else math.nan,
                      "failed_steps": int((~np.isfinite(J[i])).sum())}
        return out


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
    def preset(cls, quick: bool, *, cases: Sequence[str] = CASES, period: str = "peak_heat_day", days: float | None = None,
               price: str = "dynamic", kinds: Sequence[str] = ("linear", "mlp", "lstm"), models_dir: str | Path = "runs/bench-models",
               out_dir: str | Path | None = None, offset_gain: float = 0.3, trust_radius: float = 0.0,
               pretrained: dict[tuple[str, str], Path] | None = None, precision: str = "float64") -> Settings:
        """The ``--quick`` (small data and networks, a few steps) or the full settings of :func:`main`."""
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


def _surrogate(case: str, kind: str, s: Settings, progress: bool) -> Any:
    from surrogates import Surrogate, SurrogateConfig, TrainConfig

    if (case, kind) in s.pretrained:
        return Surrogate.load(s.pretrained[(case, kind)])
    K, T = s.data[case]
    path = s.models_dir / f"{case}-{kind}-h{s.hidden}-{K}x{T}-e{s.epochs[kind]}.pt"
    if path.exists():
        return Surrogate.load(path)
    ds = default_dataset(case, s.models_dir / f"{case}-data-{K}x{T}", n_trajectories=K, n_steps=T, progress=progress)
    cfg = SurrogateConfig(kind, lags=(1, 5, 5), hidden=s.hidden, lstm_hidden=s.hidden)
    tc = TrainConfig(epochs=s.epochs[kind], progress=False, device="cpu", closed_form=kind == "linear",
                     rollout_horizon=1 if kind == "linear" else 5, batch_size=512,
                     windows_per_epoch=None if kind == "linear" else 8192, patience=None)
    t0 = time.perf_counter()
    sur = Surrogate(cfg).fit(ds, tc)
    if progress:
        print(f"[train] {case} {kind}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    sur.save(path)
    return sur


def _sqp_options(s: Settings) -> Any:
    from qpmpc.loop.planners import loop_sqp

    return loop_sqp(s.trust_radius)


def _row(res: RunResult) -> dict[str, Any]:
    s = res.summary()
    return {k: s.get(k) for k in ("ener_tot", "tdis_tot", "cost_tot", "idis_tot", "step_time_median_s", "step_time_p90_s",
                                  "objective_mean", "fallbacks", "steps", "completed")}


def run_case(case: str, s: Settings, progress: bool = True) -> dict[str, Any]:
    """Every row of one case's table; also writes the runs and the control figure."""
    from cases.emulators import make_emulator
    from qpmpc.controller import MPCController
    from qpmpc.loop.artifacts import plot_run

    steps = max(1, int(round(s.days * 96)))
    period = s.period[case]
    result: dict[str, Any] = {"case": case, "period": period, "steps": steps, "price": s.price, "rows": [], "side_by_side": {}}
    f0: CaseFormulation | None = None
    runs_for_plot: list[RunResult] = []
    for kind in s.kinds:
        sur = _surrogate(case, kind, s, progress)
        f = formulation_for(sur, case, electricity_price=s.price)
        f0 = f0 or f
        pred = predictor_for(sur, s.precision)
        sqp = _sqp_options(s)
        for planner in PLANNERS[kind]:
            ctl = build_controller(planner, f, sur, predictor=pred, sqp=sqp)
            res = run_closed_loop(make_emulator(case), f, ctl, time_period=period, steps=steps,
                                  name=f"{kind} {LABEL[planner]}", progress=progress, offset_gain=s.offset_gain)
            res.save(s.out_dir / "runs" / case / f"{kind}-{planner}")
            row = {"model": kind, "solver": planner, **_row(res)}
            result["rows"].append(row)
            if planner in ("qp-clarabel", "sqp-clarabel"):
                runs_for_plot.append(res)
        # side by side on the same data and warm start, driven by the model's first QP/SQP planner
        ours = [p for p in PLANNERS[kind] if p not in PAPER]
        planners = {}
        for planner in PLANNERS[kind]:
            planners[planner] = build_controller(planner, f, sur, predictor=pred, sqp=sqp).solver
        sbs = SideBySide(planners, driver=ours[-1], model=f.scaled(pred))
        ctl = MPCController(sbs, safe_input=f.u_min)
        run_closed_loop(make_emulator(case), f, ctl, time_period=period, steps=steps,
                        name=f"{kind} side by side", progress=progress, offset_gain=s.offset_gain)
        result["side_by_side"][kind] = sbs.shares()
    if f0 is None:
        raise ValueError("kinds: expected at least one surrogate kind, got none")
    base = run_baseline(make_emulator(case), f0, time_period=period, steps=steps, progress=progress)
    base.save(s.out_dir / "runs" / case / "baseline")
    result["rows"].append({"model": "—", "solver": "baseline", **_row(base)})
    png = plot_run([base, *runs_for_plot], s.out_dir / f"{case}-control.png")
    result["plot"] = str(png)
    return result


def speedup_min(results: Sequence[dict[str, Any]]) -> float:
    """Smallest ratio, over cases and models, of a paper solver's median side-by-side step time to one of ours."""
    ratios = []
    for r in results:
        for kind, shares in r["side_by_side"].items():
            for ours in (p for p in shares if p not in PAPER):
                for paper in PAPER:
                    if paper in shares:
                        ratios.append(shares[paper]["time_median_s"] / shares[ours]["time_median_s"])
    return float(min(ratios)) if ratios else math.nan


def _f(v: Any, fmt: str = ".4g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    return format(v, fmt)


def tables(results: Sequence[dict[str, Any]], command: str, settings: Settings, wall_s: float) -> str:
    """The Markdown report."""
    lines = ["# Closed-loop benchmark: the paper's Tables 3 and 4 on the embedded emulators", "",
             f"Command: `{command}`  ", f"Machine: {platform.machine()}, {platform.processor() or 'cpu'}, "
             f"Python {platform.python_version()}; wall time {wall_s:.0f} s.  ",
             f"Settings: {settings.days:g} day(s) of each period at 900 s steps, horizon 10, price `{settings.price}`, "
             f"offset gain {settings.offset_gain:g}, SQP trust radius {settings.trust_radius:g} of each input range, "
             f"surrogate arithmetic {settings.precision}, "
             f"data per case {dict(settings.data)} (trajectories × steps), epochs {dict(settings.epochs)}, width {settings.hidden}"
             + (f"; pre-trained surrogates: {', '.join(f'{c}:{k}={p}' for (c, k), p in settings.pretrained.items())}" if settings.pretrained else "")
             + ".", ""]
    for r in results:
        lines += [f"## {r['case']} · `{r['period']}` · {r['steps']} steps", "",
                  "| Model | Solver | Power (kWh/m²) | Discomfort (Kh/zone) | Cost (/m²) | median step (s) | p90 step (s) | mean objective | fallbacks | paper: power / discomfort / time |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        ref = PAPER_TABLES.get(r["case"], {})
        for row in r["rows"]:
            p = ref.get((row["model"], row["solver"]))
            paper = f"{p[0]:g} / {p[1]:g} / {p[2]:g}" if p else ""
            lines.append(f"| {row['model']} | {LABEL.get(row['solver'], row['solver'])} | {_f(row['ener_tot'])} | {_f(row['tdis_tot'])} | "
                         f"{_f(row['cost_tot'])} | {_f(row['step_time_median_s'], '.3g')} | {_f(row['step_time_p90_s'], '.3g')} | "
                         f"{_f(row['objective_mean'])} | {row['fallbacks']} | {paper} |")
        lines += ["", "Side by side (same step data and warm start at every step of one loop per model):", "",
                  "| Model | Solver | within 1e-6 of best | ≤ better paper solver | median step (s) | p90 step (s) | speed-up vs GDM | speed-up vs SLSQP | mean objective | failed |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for kind, shares in r["side_by_side"].items():
            for name, v in shares.items():
                sg = shares["gdm"]["time_median_s"] / v["time_median_s"] if "gdm" in shares else math.nan
                ss = shares["slsqp"]["time_median_s"] / v["time_median_s"] if "slsqp" in shares else math.nan
                lines.append(f"| {kind} | {LABEL[name]} | {v['within_1e-6_of_best']:.1%} | {v['le_best_paper']:.1%} | "
                             f"{_f(v['time_median_s'], '.3g')} | {_f(v['time_p90_s'], '.3g')} | {_f(sg, '.0f')}× | {_f(ss, '.0f')}× | "
                             f"{_f(v['objective_mean'])} | {v['failed_steps']} |")
        lines += ["", f"Control figure: `{r['plot']}`", ""]
    lines.append(f"qp_speedup_vs_paper_solvers_min={speedup_min(results):.1f}")
    return "\n".join(lines) + "\n"


def run_benchmark(settings: Settings, progress: bool = True) -> list[dict[str, Any]]:
    return [run_case(c, settings, progress) for c in settings.cases]


def main(argv: Sequence[str] | None = None) -> int:
    """``qpmpc bench closed-loop`` / ``benchmarks/bench_closed_loop.py``."""
    ap = argparse.ArgumentParser(prog="qpmpc bench closed-loop", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter,
                                 epilog="example: qpmpc bench closed-loop --quick")
    ap.add_argument("--quick", action="store_true", help=f"small data and networks, {QUICK_DAYS:g} day of each case")
    ap.add_argument("--cases", nargs="+", default=["bestest_air", "multizone_office_simple_air"])
    ap.add_argument("--days", type=float, default=None, help=f"days of each period (default 14; quick {QUICK_DAYS:g})")
    ap.add_argument("--period", default="peak_heat_day", help="BOPTEST time period of every case")
    ap.add_argument("--price", default="dynamic", choices=("constant", "dynamic", "highly_dynamic"))
    ap.add_argument("--kinds", nargs="+", default=["linear", "mlp", "lstm"], choices=("linear", "mlp", "lstm"))
    ap.add_argument("--models-dir", default="runs/bench-models", help="cache of datasets and trained surrogates")
    ap.add_argument("--out", default=None, help="folder of the report, runs and figures (default runs/bench-closed-loop[-quick])")
    ap.add_argument("--model", action="append", default=[], metavar="CASE:KIND=PT",
                    help="use this saved surrogate (qpmpc train) instead of training one, e.g. bestest_air:mlp=models/mlp.pt")
    ap.add_argument("--offset-gain", type=float, default=0.3, help="offset-free comfort filter gain (0: off)")
    add_nonlinear_arguments(ap)
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    if not 0.0 <= args.offset_gain <= 1.0:
        ap.error(f"--offset-gain: expected a number in [0, 1], got {args.offset_gain}")
    if not args.trust_radius >= 0.0:
        ap.error(f"--trust-radius: expected a non-negative fraction, got {args.trust_radius}")
    pretrained: dict[tuple[str, str], Path] = {}
    for spec in args.model:
        key, sep, path = spec.partition("=")
        case_, sep2, kind_ = key.partition(":")
        if not sep or not sep2 or kind_ not in PLANNERS or not Path(path).exists():
            ap.error(f"--model: expected CASE:KIND=PATH with KIND in {list(PLANNERS)} and an existing file, got {spec!r}")
        pretrained[(case_, kind_)] = Path(path)
    if args.days is not None and not args.days > 0:
        ap.error(f"--days: expected a positive number, got {args.days}")
    from cases.specs import list_cases

    bad = [c for c in args.cases if c not in list_cases()]
    if bad:
        ap.error(f"--cases: expected names among {list(list_cases())}, got {bad}")
    settings = Settings.preset(args.quick, cases=args.cases, period=args.period, days=args.days, price=args.price,
                               kinds=args.kinds, models_dir=args.models_dir, out_dir=args.out,
                               offset_gain=args.offset_gain, trust_radius=args.trust_radius, pretrained=pretrained,
                               precision=args.precision)
    t0 = time.perf_counter()
    results = run_benchmark(settings, progress=not args.quiet)
    text = tables(results, "qpmpc bench closed-loop " + " ".join(argv if argv is not None else sys.argv[1:]), settings,
                  time.perf_counter() - t0)
    settings.out_dir.mkdir(parents=True, exist_ok=True)
    (settings.out_dir / "RESULTS_closed_loop.md").write_text(text)
    (settings.out_dir / "results.json").write_text(json.dumps(results, indent=1, default=str) + "\n")
    print(text, end="")
    return 0
