"""Does the builder's fast path (the compiled affine step map) earn its keep?

Side by side in one process, on the closed-loop step sequences of ``qpmpc bench`` (sizes S1,
S2 and S3 = N 96, :func:`qpmpc.bench.sequence`), each step goes in turn through three ways of
computing the same per-step vectors:

* ``affine``: :meth:`QPBuilder.step_vectors` with the default fast path (one compiled map);
* ``formulas + history map``: ``fast_path="none"``, the direct formulas with the cached
  linear map of the lag history (used for a model seen twice in a row);
* ``formulas``: the direct formulas alone (history map switched off).

Per configuration: the per-step vector time (median, p90), the set-up cost (constructor and
the first two steps, where the maps are compiled) and, for the sparse form, a persistent OSQP
solver (settings of ``qpmpc bench``) with and without the fast path: its update time (vectors,
value update, warm start) and its solve time, to set the saving against the whole step.
Writes ``<out>.csv`` and the Markdown table ``<out>.md`` generated from it.

    PYTHONPATH=$PWD OMP_NUM_THREADS=1 python benchmarks/bench_builder.py \\
        --out benchmarks/results/builder_fastpath
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from qpmpc.bench import machine, osqp_options, sequence
from qpmpc.build import QPBuilder
from qpmpc.problem import MPCProblem, StepData
from qpmpc.solver import MPCSolver

PATHS = ("affine", "formulas + history map", "formulas")
FIELDS = ("size", "N", "form", "path", "steps", "vectors_median_us", "vectors_p90_us", "setup_ms",
          "osqp_update_median_us", "osqp_update_p90_us", "osqp_solve_median_us")


def _builder(pb: MPCProblem, form: str, path: str) -> QPBuilder:
    b = QPBuilder(pb, form, fast_path="affine" if path == "affine" else "none")  # type: ignore[arg-type]
    if path == "formulas":
        b.formulas.history.worthwhile = lambda model: False  # type: ignore[method-assign]
    return b


def _vectors(pb: MPCProblem, seq: Sequence[StepData], form: str, repeats: int) -> dict[str, dict[str, float]]:
    """Per-step ``step_vectors`` time of the three paths, interleaved step by step."""
    builders, setup = {}, {}
    for path in PATHS:
        t0 = time.perf_counter()
        b = _builder(pb, form, path)
        b.step_vectors(seq[0])
        b.step_vectors(seq[1])
        setup[path] = (time.perf_counter() - t0) * 1e3
        builders[path] = b
    times: dict[str, list[float]] = {p: [] for p in PATHS}
    for _ in range(repeats):
        for d in seq:
            for path, b in builders.items():
                t0 = time.perf_counter()
                b.step_vectors(d)
                times[path].append((time.perf_counter() - t0) * 1e6)
    return {p: {"vectors_median_us": float(np.median(t)), "vectors_p90_us": float(np.percentile(t, 90)),
                "setup_ms": setup[p]} for p, t in times.items()}


def _solves(pb: MPCProblem, seq: Sequence[StepData]) -> dict[str, dict[str, float]]:
    """A persistent OSQP solver with and without the fast path, interleaved: its update time
    (vectors, value update, warm start: what the builder changes) and its solve time."""
    solvers = {}
    for path in ("affine", "formulas + history map"):
        s = MPCSolver(pb, "osqp", options=osqp_options(1e-4))
        s.builder = _builder(pb, "sparse", path)
        s.solve(seq[0])
        solvers[path] = s
    update: dict[str, list[float]] = {p: [] for p in solvers}
    solve: dict[str, list[float]] = {p: [] for p in solvers}
    for d in seq:
        for path, s in solvers.items():
            sol = s.solve(d)
            update[path].append(sol.update_time_s * 1e6)
            solve[path].append(sol.solve_time_s * 1e6)
    return {p: {"osqp_update_median_us": float(np.median(update[p])),
                "osqp_update_p90_us": float(np.percentile(update[p], 90)),
                "osqp_solve_median_us": float(np.median(solve[p]))} for p in solvers}


def run(sizes: Sequence[str], steps: int, repeats: int) -> list[dict[str, object]]:
    rows: list[dict[str, object]] = []
    for size in sizes:
        n_steps = steps if size != "S3" else max(steps // 4, 10)
        pb, seq = sequence(size, n_steps)
        for form in ("sparse", "condensed"):
            if size == "S3" and form == "condensed":
                continue  # the dense condensed QP of N 96 takes seconds per solve (qpmpc bench leaves it out)
            stats = _vectors(pb, seq, form, repeats)
            if form == "sparse":
                for p, v in _solves(pb, seq).items():
                    stats[p].update(v)
            for p in PATHS:
                rows.append({"size": size, "N": pb.horizon, "form": form, "path": p, "steps": len(seq) * repeats,
                             **stats[p]})
                print(f"{size} {form:9s} {p:24s} " + "  ".join(f"{k} {v:.3f}" for k, v in stats[p].items()),
                      file=sys.stderr, flush=True)
    return rows


def _fmt(v: object, digits: int) -> str:
    return "" if v in (None, "") else f"{float(v):.{digits}f}"  # type: ignore[arg-type]


DECISION = [
    "",
    "Decision: the fast path (`affine`) stays the default. It halves the per-step vector time at every",
    "size and form; at S1 that is about a third of the whole OSQP step, at S2 and N = 96 (where the",
    "solve dominates) a few per cent or less, and it costs a one-off compile at set-up (the `set-up`",
    "column). The history map stays too: it is the dynamics block of the affine map in the sparse",
    "form, and where the fast path does not apply (a model given with the data and used twice in a",
    "row, lists or other dtypes, a condensed problem with more than 3000 step-data entries) it still",
    "takes a good part off the direct formulas (`formulas + history map` against `formulas`).",
    "`QPBuilder(..., fast_path=\"none\")` switches the fast path off.",
]


def _decision(rows: Sequence[dict[str, object]]) -> list[str]:
    """Per size and form: what the fast path saves, against the direct paths and the whole step."""
    by = {(r["size"], r["form"], r["path"]): r for r in rows}

    def num(r: dict[str, object], key: str) -> float:
        return float(r[key])  # type: ignore[arg-type]

    out = ["", "Per-step saving of the fast path (medians of the table):", ""]
    for (size, form, path), r in by.items():
        if path != "affine":
            continue
        hist, direct = by[(size, form, PATHS[1])], by[(size, form, PATHS[2])]
        fast, slow = num(r, "vectors_median_us"), num(hist, "vectors_median_us")
        line = (f"* {size} {form}: {fast:.0f} µs against {slow:.0f} µs (formulas + history map, ratio "
                f"{fast / slow:.2f}) and {num(direct, 'vectors_median_us'):.0f} µs (formulas)")
        if r.get("osqp_update_median_us") not in (None, ""):
            a, b = num(r, "osqp_update_median_us"), num(hist, "osqp_update_median_us")
            step = a + num(r, "osqp_solve_median_us")
            line += (f"; OSQP update {a:.0f} µs against {b:.0f} µs, i.e. {(b - a) / step:.0%} of the median "
                     f"update+solve ({step / 1e3:.3f} ms)")
        out.append(line + ".")
    return out


def markdown(rows: Sequence[dict[str, object]], command: str, load: tuple[float, float]) -> str:
    lines = [
        "# Builder fast path: per-step vectors and update+solve",
        "",
        f"Command: `{command}`",
        "",
        (f"Machine: {machine()}; load average {load[0]:.1f} at the start, {load[1]:.1f} at the end "
         "(a shared machine: absolute times are inflated, the ratios of paths run side by side are what "
         "to read). All paths run in one process, step by step in turn."),
        "",
        ("| size | N | form | path | vectors median (µs) | vectors p90 (µs) | set-up (ms) | "
         "OSQP update median (µs) | update p90 (µs) | OSQP solve median (µs) |"),
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['size']} | {r['N']} | {r['form']} | {r['path']} | "
                     f"{_fmt(r['vectors_median_us'], 1)} | {_fmt(r['vectors_p90_us'], 1)} | {_fmt(r['setup_ms'], 1)} | "
                     f"{_fmt(r.get('osqp_update_median_us'), 1)} | {_fmt(r.get('osqp_update_p90_us'), 1)} | "
                     f"{_fmt(r.get('osqp_solve_median_us'), 1)} |")
    return "\n".join(lines + _decision(rows) + DECISION) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="S1,S2,S3", help="comma-separated subset of S1,S2,S3 (default all)")
    ap.add_argument("--steps", type=int, default=200, help="closed-loop steps (S3: a quarter, default 200)")
    ap.add_argument("--repeats", type=int, default=3, help="passes over the sequence for the vector timings")
    ap.add_argument("--out", required=True, help="output path without suffix: writes <out>.csv and <out>.md")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()[0]
    rows = run(args.sizes.split(","), args.steps, args.repeats)
    load = (load0, os.getloadavg()[0])
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out.with_suffix(".csv"), "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)
    args_text = " ".join(argv if argv is not None else sys.argv[1:])
    command = f"PYTHONPATH=$PWD OMP_NUM_THREADS=1 python benchmarks/bench_builder.py {args_text}"
    out.with_suffix(".md").write_text(markdown(rows, command, load), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
