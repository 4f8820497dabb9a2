"""Planners side by side: our QP / RTI / SQP against the paper's GDM and SLSQP, same data and warm start.

For each case (``bestest_air``, ``multizone_office_simple_air``) and surrogate kind (``linear``,
``mlp``, ``lstm``) one closed loop on the embedded emulator is driven by our default planner
(``qp-piqp`` for a linear surrogate, whose QP is exact; ``rti2-piqp`` otherwise: two real-time
iterations; PIQP takes two-sided rows as they are, where Clarabel needs a row per finite side, which
doubles the dense rows of an LSTM's condensed QP); at every step
every planner solves the same step data from the same warm start (the driver's previous plan shifted
by one step), and its plan's true objective (nonlinear rollout, :func:`qpmpc.sqp.mpc_objective`) and
wall time are kept. The predictor's kept forward pass is dropped before each planner
(``SurrogatePredictor.forget_last_pass``): a planner that starts from the same plan as the one
before it would otherwise get its first rollout for free. The baselines run twice where that
differs: SLSQP as configured today (``ftol=1e-6`` absolute) and converged (``ftol`` relative to the objective,
:data:`qpmpc.baselines.SLSQP_CONVERGED`); GDM has the paper's stopping rule (100 projected Adam
iterations), which is also today's configuration.

Per case and kind, the *better baseline* is the baseline variant with the lowest objective of the
baselines on the most steps (a failed step is no win; ties to the lower mean objective); the speed-up
is its median step time over our default planner's, and ``le_better`` the share of steps where our
objective is no worse than the best baseline objective of that step (relative tolerance 1e-9). The
last line is ``qp_speedup_vs_paper_solvers_min=<x>``, the smallest speed-up over cases and kinds; the
line before it, the same against the fastest baseline variant (whatever its objective).

Run (the result committed under ``benchmarks/results/``)::

    OMP_NUM_THREADS=1 PYTHONPATH=$PWD .venv/bin/python benchmarks/bench_planners.py --quick \\
        --models runs/bench-planners-models --out benchmarks/results/planners_quick

The surrogates' arithmetic (``--precision``) is by default ``mixed``: float64 rollouts and
vector-Jacobian products (every objective and every baseline exactly as in float64), float32
Jacobians in the linearisations of our planners (exact in value at the linearisation point).

Surrogates are small and quickly trained (a few epochs on a small generated dataset, cached in
``--models``; a file ``<case>-<kind>.pt`` there is used as it is).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from qpmpc.baselines import GDM_PAPER, SLSQP_CONVERGED, SLSQPOptions
from qpmpc.controller import MPCController
from qpmpc.problem import ResolvedStep, StepData
from qpmpc.sqp import mpc_objective

CASES = ("bestest_air", "multizone_office_simple_air")
KINDS = ("linear", "mlp", "lstm")
#: Our planners per kind, the default first: label -> (planner name, SQP options or None for the name's default).
_NONLINEAR: dict[str, tuple[str, Any]] = {"rti2-piqp": ("rti2-piqp", None),
                                          "rti2-clarabel": ("rti2-clarabel", None),
                                          "rti-piqp": ("rti-piqp", None),
                                          "sqp-clarabel": ("sqp-clarabel", None)}
OURS: dict[str, dict[str, tuple[str, Any]]] = {
    "linear": {"qp-piqp": ("qp-piqp", None), "qp-clarabel": ("qp-clarabel", None), "qp-osqp": ("qp-osqp", None)},
    "mlp": dict(_NONLINEAR), "lstm": dict(_NONLINEAR)}
#: Baselines: (planner name, options) per label.
BASELINES: dict[str, tuple[str, Any]] = {"gdm": ("gdm", GDM_PAPER), "slsqp": ("slsqp", SLSQPOptions()),
                                         "slsqp-converged": ("slsqp", SLSQP_CONVERGED)}
PERIOD = "peak_heat_day"
CSV_FIELDS = ("case", "kind", "planner", "role", "steps", "time_median_ms", "time_p90_ms", "linearize_median_ms",
              "qp_median_ms", "objective_mean", "le_better_baseline", "le_sqp", "rel_gap_vs_sqp_median",
              "failed_steps")


@dataclass
class SideBySide:
    """A planner that runs every planner on the same step data and warm start (the driver's plan drives)."""

    planners: dict[str, Any]
    driver: str
    model: Any
    #: called before every planner: the predictor's ``forget_last_pass`` (no planner reuses another's rollout)
    reset: Any = None
    objectives: dict[str, list[float]] = field(default_factory=dict)
    times: dict[str, list[float]] = field(default_factory=dict)
    lin: dict[str, list[float]] = field(default_factory=dict)
    qp: dict[str, list[float]] = field(default_factory=dict)
    _last: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.problem = self.planners[self.driver].problem
        for rec in (self.objectives, self.times, self.lin, self.qp):
            rec.update({name: [] for name in self.planners})

    def solve(self, data: StepData, u_init: np.ndarray | None = None) -> Any:
        pb = self.problem
        st = ResolvedStep.from_data(pb, data)
        warm = None if self._last is None else np.vstack([self._last[1:], self._last[-1:]])
        out = None
        for name, planner in self.planners.items():
            if self.reset is not None:
                self.reset()
            t0 = time.perf_counter()
            try:
                res = planner.solve(data, u_init=warm)
            except Exception as exc:  # noqa: BLE001 - a planner's failure is a failed step, not the end
                res = None
                if name == self.driver:
                    raise RuntimeError(f"driver {name} raised {type(exc).__name__}: {exc}") from exc
            dt = time.perf_counter() - t0
            J = math.nan
            if res is not None and res.status.has_solution:
                u = np.clip(res.u, st.u_min, st.u_max)
                J = mpc_objective(pb, st, u, self.model.rollout(st.y_past, st.u_past, st.d_past, u, st.d))
            self.objectives[name].append(J)
            self.times[name].append(dt)
            self.lin[name].append(res.timings.linearize_s if res is not None else math.nan)
            self.qp[name].append(res.timings.qp_s if res is not None else math.nan)
            if name == self.driver:
                out = res
        if out is not None and out.status.has_solution:
            self._last = np.asarray(out.u)
        return out


def _surrogate(case: str, kind: str, models: Path, quick: bool, hidden: int) -> Any:
    from surrogates import Surrogate
    from surrogates.pipeline import benchmark_surrogate

    given = models / f"{case}-{kind}.pt"
    if given.exists():
        return Surrogate.load(given)
    data = (12, 300) if quick else (30, 400)
    epochs = {"linear": 1, "mlp": 3, "lstm": 2} if quick else {"linear": 1, "mlp": 10, "lstm": 6}
    return benchmark_surrogate(case, kind, data=data, epochs=epochs[kind], hidden=hidden, models_dir=models,
                               progress=False)


def ours(kind: str, extra_backends: Sequence[str] = ()) -> dict[str, tuple[str, Any]]:
    """Our planners of ``kind`` (the default first), plus ``qp-<b>`` / ``rti2-<b>`` for every extra backend
    (``clarabel-refined``: the default's Clarabel with iterative refinement, :data:`LOOP_OPTIONS`)."""
    out = dict(OURS[kind])
    for b in extra_backends:
        name = f"qp-{b}" if kind == "linear" else f"rti2-{b}"
        out.setdefault(name, (name, None))
    return out


def _build(name: str, f: Any, model: Any, **kw: Any) -> Any:
    from qpmpc.loop.pipeline import build_controller
    from qpmpc.loop.planners import LOOP_OPTIONS

    if name.endswith("-clarabel-refined"):
        return build_controller(name.removesuffix("-refined"), f, model, options=LOOP_OPTIONS, **kw).solver
    return build_controller(name, f, model, **kw).solver


def run_one(case: str, kind: str, sur: Any, steps: int, precision: str,
            extra_backends: Sequence[str] = ()) -> list[dict[str, Any]]:
    """The side-by-side loop of one case and kind; one CSV row per planner."""
    from cases.emulators import make_emulator
    from qpmpc.loop.pipeline import build_controller, formulation_for
    from qpmpc.loop.runner import run_closed_loop
    from surrogates.pipeline import planning_model

    model = planning_model(sur, precision)
    f = formulation_for(model, case, electricity_price="dynamic")
    pred = model.predictor()
    planners: dict[str, Any] = {}
    mine = ours(kind, extra_backends)
    for label, (name, sqp) in mine.items():
        planners[label] = _build(name, f, model, sqp=sqp)
    for label, (name, opts) in BASELINES.items():
        planners[label] = build_controller(name, f, model, baseline_options=opts).solver
    default = next(iter(OURS[kind]))
    sbs = SideBySide(planners, driver=default, model=f.scaled(pred), reset=getattr(pred, "forget_last_pass", None))
    run_closed_loop(make_emulator(case), f, MPCController(sbs, safe_input=f.u_min), time_period=PERIOD, steps=steps,
                    offset_gain=0.3)
    J = {n: np.where(np.isfinite(v), v, np.inf) for n, v in ((n, np.array(v)) for n, v in sbs.objectives.items())}
    Jb = np.min([J[n] for n in BASELINES], axis=0)
    sqp = "sqp-clarabel" if "sqp-clarabel" in J else None
    rows = []
    for n in planners:
        t = np.array(sbs.times[n]) * 1e3
        fin = np.isfinite(J[n])
        gap = (J[n] - J[sqp]) / np.maximum(np.abs(J[sqp]), 1e-12) if sqp else None
        rows.append({
            "case": case, "kind": kind, "planner": n,
            "role": "default" if n == default else "ours" if n in mine else "baseline",
            "steps": len(t), "time_median_ms": float(np.median(t)), "time_p90_ms": float(np.percentile(t, 90)),
            "linearize_median_ms": float(np.nanmedian(np.array(sbs.lin[n]) * 1e3)),
            "qp_median_ms": float(np.nanmedian(np.array(sbs.qp[n]) * 1e3)),
            "objective_mean": float(np.mean(J[n][fin])) if fin.any() else math.nan,
            "le_better_baseline": float(np.mean(J[n] <= Jb + 1e-9 * np.abs(Jb) + 1e-12)),
            "le_sqp": float(np.mean(J[n] <= J[sqp] + 1e-9 * np.abs(J[sqp]) + 1e-12)) if sqp else math.nan,
            "rel_gap_vs_sqp_median": float(np.median(gap[np.isfinite(gap)]))
            if gap is not None and np.isfinite(gap).any() else math.nan,
            "failed_steps": int((~fin).sum())})
    return with_roles(rows)


def with_roles(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Mark, per case and kind, the better baseline: the variant with the lowest objective on the most
    steps (``le_better_baseline``, a failed step counting as no win), ties to the lower mean objective."""
    out = [dict(r) for r in rows]
    for case, kind in dict.fromkeys((r["case"], r["kind"]) for r in out):
        base = [r for r in out
                if r["case"] == case and r["kind"] == kind and r["role"] in ("baseline", "better baseline")]
        for r in base:
            r["role"] = "baseline"
        def mean(r: dict) -> float:
            return r["objective_mean"] if math.isfinite(r["objective_mean"]) else math.inf

        max(base, key=lambda r: (r["le_better_baseline"], -mean(r)))["role"] = "better baseline"
    return out


def read_csv(path: Path) -> list[dict[str, Any]]:
    """Rows of a result CSV with their numbers parsed."""
    ints = {"steps", "failed_steps"}
    with open(path, newline="") as fh:
        return [{k: (int(v) if k in ints else float(v)) if k in ints or k.endswith(("_ms", "_mean", "_baseline", "_sqp",
                                                                                   "_median")) else v
                 for k, v in r.items()} for r in csv.DictReader(fh)]


def summary(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per case and kind: our default planner against the better baseline."""
    out = []
    keys = dict.fromkeys((r["case"], r["kind"]) for r in rows)
    for case, kind in keys:
        rs = [r for r in rows if r["case"] == case and r["kind"] == kind]
        ours = next(r for r in rs if r["role"] == "default")
        better = next(r for r in rs if r["role"] == "better baseline")
        fastest = min((r for r in rs if r["role"] in ("baseline", "better baseline")),
                      key=lambda r: r["time_median_ms"])
        out.append({"case": case, "kind": kind, "default": ours["planner"], "median_ms": ours["time_median_ms"],
                    "better_baseline": better["planner"], "better_median_ms": better["time_median_ms"],
                    "speedup": better["time_median_ms"] / ours["time_median_ms"],
                    "speedup_vs_fastest_baseline": fastest["time_median_ms"] / ours["time_median_ms"],
                    "le_better_baseline": ours["le_better_baseline"]})
    return out


def markdown(rows: Sequence[dict[str, Any]], command: str, wall_s: float, csv_path: Path | None = None) -> str:
    """The result tables (generated from the CSV rows); with ``csv_path`` (under ``benchmarks/results``)
    also the CSV itself as a generated table of :mod:`render` (``python benchmarks/render.py`` keeps it)."""
    def f(v: object, fmt: str = ".3g") -> str:
        return "—" if isinstance(v, float) and not math.isfinite(v) else format(v, fmt)

    lines = ["# Planners side by side (same step data and warm start at every step)", "",
             "Machine: 2-core AMD EPYC VM, no GPU, `OMP_NUM_THREADS=1`, shared with other jobs.", "",
             f"Command: `{command}` ({wall_s:.0f} s). Period `{PERIOD}`, price `dynamic`, horizon 10, 900 s. "
             "The tables are generated from the CSV beside this file (the same command with `--tables-only` "
             "regenerates them).", "",
             "| case | kind | planner | role | median ms | p90 ms | linearise ms | QP ms | mean objective "
             "| ≤ better baseline | ≤ SQP | median gap vs SQP | failed |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['case']} | {r['kind']} | {r['planner']} | {r['role']} | {f(r['time_median_ms'])} | "
                     f"{f(r['time_p90_ms'])} | {f(r['linearize_median_ms'])} | {f(r['qp_median_ms'])} | "
                     f"{f(r['objective_mean'], '.6g')} | {f(100 * r['le_better_baseline'], '.0f')} % | "
                     f"{f(100 * r['le_sqp'], '.0f') + ' %' if math.isfinite(r['le_sqp']) else '—'} | "
                     f"{f(r['rel_gap_vs_sqp_median'], '.2e')} | {r['failed_steps']} |")
    s = summary(rows)
    lines += ["", "| case | kind | default | median ms | better baseline | its median ms | speed-up "
              "| vs fastest baseline | ≤ better baseline |", "|---|---|---|---|---|---|---|---|---|"]
    for r in s:
        lines.append(f"| {r['case']} | {r['kind']} | {r['default']} | {f(r['median_ms'])} | {r['better_baseline']} | "
                     f"{f(r['better_median_ms'])} | {f(r['speedup'])} | {f(r['speedup_vs_fastest_baseline'])} | "
                     f"{100 * r['le_better_baseline']:.0f} % |")
    lines += ["", "Better baseline: the baseline variant with the lowest objective of the baselines on the most steps "
              "(a failed step is no win). ≤ better baseline: share of steps where the planner's objective is no worse "
              "than the lowest baseline objective of that step (relative 1e-9). Gap vs SQP: (J - J_SQP) / |J_SQP| "
              "per step, median.", "", "```", *tail(rows), "```", ""]
    import render

    if csv_path is not None and csv_path.resolve().parent == render.BENCHMARKS / "results":
        rel = f"results/{csv_path.name}"
        lines += ["The CSV:", "", f"<!-- table: {rel} -->", render.render(render.BENCHMARKS / rel),
                  "<!-- end table -->", ""]
    return "\n".join(lines)


def tail(rows: Sequence[dict[str, Any]]) -> list[str]:
    s = summary(rows)
    share = float(np.mean([r["le_better_baseline"] for r in s])) if s else math.nan
    return [f"qp_speedup_vs_fastest_baseline_min={min(r['speedup_vs_fastest_baseline'] for r in s):.1f}",
            f"le_better_baseline_share_min={min(r['le_better_baseline'] for r in s):.3f} (mean {share:.3f})",
            f"qp_speedup_vs_paper_solvers_min={min(r['speedup'] for r in s):.1f}"]


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="12 steps per loop, smaller data and fewer epochs")
    ap.add_argument("--models", type=Path, default=Path("runs/bench-planners-models"), help="surrogate cache folder")
    ap.add_argument("--out", type=Path, default=None, help="write <out>.csv and <out>.md")
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=CASES)
    ap.add_argument("--kinds", nargs="+", default=list(KINDS), choices=KINDS)
    ap.add_argument("--steps", type=int, default=None, help="steps per loop (default 12 quick, 96 otherwise)")
    ap.add_argument("--hidden", type=int, default=256, help="width of trained MLP / LSTM surrogates")
    ap.add_argument("--precision", choices=("float64", "float32", "mixed"), default="mixed",
                    help="surrogate arithmetic of every planner (mixed: float64 rollouts, float32 Jacobians)")
    ap.add_argument("--extra-backends", nargs="+", default=[], metavar="BACKEND",
                    help="also run qp-<backend> (linear) and rti2-<backend> (mlp, lstm) side by side, e.g. piqp; "
                    "clarabel-refined: Clarabel with iterative refinement (the loop's default has none)")
    ap.add_argument("--tables-only", action="store_true",
                    help="regenerate <out>.md from <out>.csv and <out>.json (the run's command) without running")
    args = ap.parse_args(argv)
    if args.tables_only:
        if args.out is None:
            raise SystemExit("--tables-only: expected --out, the result to regenerate, got none")
        meta = json.loads(args.out.with_suffix(".json").read_text())
        rows = with_roles(read_csv(args.out.with_suffix(".csv")))
        args.out.with_suffix(".md").write_text(markdown(rows, meta["command"], meta["wall_s"],
                                                        args.out.with_suffix(".csv")))
        print("\n".join(tail(rows)))
        return 0
    steps = args.steps or (12 if args.quick else 96)
    if steps < 1:
        raise SystemExit(f"--steps: expected a positive number of steps, got {steps}")
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    for case in args.cases:
        for kind in args.kinds:
            sur = _surrogate(case, kind, args.models, args.quick, args.hidden)
            rs = run_one(case, kind, sur, steps, args.precision, args.extra_backends)
            rows += rs
            for r in rs:
                print(f"{case:28s} {kind:6s} {r['planner']:16s} median {r['time_median_ms']:8.2f} ms  "
                      f"p90 {r['time_p90_ms']:8.2f} ms  J {r['objective_mean']:.6g}  "
                      f"<= better baseline {100 * r['le_better_baseline']:.0f} %", flush=True)
    command = "OMP_NUM_THREADS=1 PYTHONPATH=$PWD .venv/bin/python benchmarks/bench_planners.py " + " ".join(
        argv if argv is not None else sys.argv[1:])
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with open(args.out.with_suffix(".csv"), "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
            w.writeheader()
            w.writerows(rows)
        wall = time.perf_counter() - t0
        meta = {"command": command, "wall_s": round(wall, 1)}
        args.out.with_suffix(".json").write_text(json.dumps(meta, indent=1) + "\n")
        args.out.with_suffix(".md").write_text(markdown(rows, command, wall, args.out.with_suffix(".csv")))
    print("\n".join(tail(rows)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
