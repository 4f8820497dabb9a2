"""OSQP at its defaults on the scaled QP of the seam (the default) and on the unscaled QP.

Two sections, every configuration with ``SolverOptions()`` (eps 1e-5) and the certificate on:

* ``property``: the random problem families of the property test (``tests/qpmpc/problems.py``:
  definite, psd, ltv, hard, units, extreme), seeds ``0..--seeds-1``, both forms; verdicts against
  cvxpy + Clarabel at 1e-10 as in the property sweep (``right``; ``wrong``: a "solved" with a
  relative objective gap above 10·eps or a hard bound violated by more than 10·eps·(1+|b|);
  ``other``: an honest non-solved status);
* ``sequence``: the S1/S2 closed-loop sequences of the QP benchmark in °C and the same problems in K
  (outputs, their bounds and history + 273.15, the model's intercept shifted to match: the same
  optimum); status counts, median step time and iterations of a persistent solver (the scaled and
  the unscaled solver run side by side, step by step, alternating which goes first).

Written: ``benchmarks/results/qp_scaling.csv``. Command::

    PYTHONPATH=$PWD OMP_NUM_THREADS=1 nice -n 5 python benchmarks/bench_qp_scaling.py --seeds 20 --steps 100
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import sys
import time
import warnings
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from qpmpc import ARXModel, MPCProblem, MPCSolver, SolverOptions, Status, StepData  # noqa: E402
from qpmpc.bench import sequence  # noqa: E402
from tests.qpmpc.problems import FAMILIES, hard_violation, property_problem, property_reference  # noqa: E402

OUT = ROOT / "benchmarks" / "results"
T0 = 273.15
FIELDS = ("section", "case", "form", "scaled", "problems", "solved", "right", "wrong", "other",
          "step_median_ms", "iterations_median")


def kelvin(pb: MPCProblem, seq: list[StepData]) -> tuple[MPCProblem, list[StepData]]:
    """The same problems with outputs in K: ``y + 273.15`` (intercept, bounds, history, references)."""
    m = pb.model
    e = m.e + T0 * (1.0 - m.A.sum(axis=-3).sum(axis=-1))  # y' = y + T0 solves the shifted dynamics
    kw = {f.name: getattr(pb, f.name) for f in dataclasses.fields(pb) if f.init}
    kw["model"] = ARXModel(m.A, m.B, m.C, e)
    for k in ("y_lo", "y_hi", "y_min", "y_max"):
        if kw.get(k) is not None:
            kw[k] = kw[k] + T0
    if pb.Q is not None:
        raise ValueError("kelvin: a tracking reference would need shifting too")  # not in these sequences
    out = []
    for d in seq:
        shift: dict[str, object] = {}
        for k in ("y_lo", "y_hi", "y_ref"):
            v = getattr(d, k)
            shift[k] = None if v is None else np.asarray(v) + T0
        out.append(dataclasses.replace(d, y_past=np.asarray(d.y_past) + T0, **shift))  # type: ignore[arg-type]
    return MPCProblem(**kw), out


def property_rows(seeds: int) -> list[dict[str, object]]:
    eps = SolverOptions().eps_abs
    counts: dict[tuple[str, str, bool], Counter] = {}
    times: dict[tuple[str, str, bool], list[float]] = {}
    iters: dict[tuple[str, str, bool], list[int]] = {}
    for seed in range(seeds):
        for family in FAMILIES:
            pb, data = property_problem(seed, family)
            ref = property_reference(pb, data)
            if ref is None:
                continue
            for form in ("sparse", "condensed"):
                for scaled in (False, True):
                    key = (family, form, scaled)
                    t0 = time.perf_counter()
                    sol = MPCSolver(pb, "osqp", form=form, scale=scaled).solve(data)
                    times.setdefault(key, []).append(time.perf_counter() - t0)
                    iters.setdefault(key, []).append(sol.iterations)
                    c = counts.setdefault(key, Counter())
                    if sol.status is not Status.SOLVED:
                        c["other"] += 1
                        continue
                    c["solved"] += 1
                    gap = abs(sol.objective - ref.objective) / max(1.0, abs(ref.objective))
                    bad = not np.isfinite(gap) or gap > 10 * eps or hard_violation(pb, data, sol.u, sol.y, eps) > 10
                    c["wrong" if bad else "right"] += 1
    return [_row("property", *key, counts[key], times[key], iters[key]) for key in counts]


def sequence_rows(steps: int) -> list[dict[str, object]]:
    rows = []
    for size in ("S1", "S2"):
        pb, seq = sequence(size, steps)
        for unit, (p, s) in (("°C", (pb, seq)), ("K", kelvin(pb, seq))):
            for form in ("sparse", "condensed"):
                # the two solvers side by side, step by step, alternating which goes first
                solvers = {False: MPCSolver(p, "osqp", form=form, scale=False),
                           True: MPCSolver(p, "osqp", form=form, scale=True)}
                stats: dict[bool, tuple[Counter, list[float], list[int]]] = {}
                for scaled, solver in solvers.items():
                    solver.solve(s[0])
                    stats[scaled] = (Counter(), [], [])
                for k, d in enumerate(s):
                    for scaled in ((False, True) if k % 2 == 0 else (True, False)):
                        c, ts, its = stats[scaled]
                        t0 = time.perf_counter()
                        sol = solvers[scaled].solve(d)
                        ts.append(time.perf_counter() - t0)
                        its.append(sol.iterations)
                        c["solved" if sol.status is Status.SOLVED else "other"] += 1
                for scaled in (False, True):
                    rows.append(_row("sequence", f"{size} in {unit}", form, scaled, *stats[scaled]))
    return rows


def _row(section: str, case: str, form: str, scaled: bool, c: Counter, ts: list[float],
         its: list[int]) -> dict[str, object]:
    row: dict[str, object] = {"section": section, "case": case, "form": form, "scaled": "yes" if scaled else "no",
           "problems": sum(v for k, v in c.items() if k in ("solved", "other")), "solved": c["solved"],
           "right": c["right"] if section == "property" else "", "wrong": c["wrong"] if section == "property" else "",
           "other": c["other"], "step_median_ms": f"{np.median(ts) * 1e3:.3f}",
           "iterations_median": f"{np.median(its):.0f}"}
    print("  " + ", ".join(f"{k} {v}" for k, v in row.items()), file=sys.stderr, flush=True)
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20, help="problems per family (property section)")
    ap.add_argument("--steps", type=int, default=100, help="closed-loop steps per sequence")
    ap.add_argument("--sections", default="property,sequence", help="comma-separated: property, sequence")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    sections = args.sections.split(",")
    rows = (property_rows(args.seeds) if "property" in sections else []) + (
        sequence_rows(args.steps) if "sequence" in sections else [])
    OUT.mkdir(exist_ok=True)
    with open(OUT / "qp_scaling.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(FIELDS))
        w.writeheader()
        w.writerows(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
