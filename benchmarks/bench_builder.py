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
``--output FILE.csv`` writes the rows and the Markdown table ``FILE.md`` generated from them
(``--render FILE.csv`` regenerates it without measuring)::

    PYTHONPATH=$PWD OMP_NUM_THREADS=1 python benchmarks/bench_builder.py \\
        --output benchmarks/results/builder_fastpath.csv
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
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
          "osqp_update_median_us", "osqp_update_p90_us", "osqp_solve_median_us", "command", "commit", "load_start",
          "load_end")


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
            line += (f"; OSQP update {a:.0f} µs against {b:.0f} µs, i.e. {(b - a) / step:.1%} of the median "
                     f"update+solve ({step / 1e3:.3f} ms)")
        out.append(line + ".")
    return out


def markdown(rows: Sequence[dict[str, object]]) -> str:
    """The Markdown table of the rows (as written to, or read from, the CSV), and the decision."""
    command = rows[0]["command"]
    load = (float(rows[0]["load_start"]), float(rows[-1]["load_end"]))  # type: ignore[arg-type]
    lines = [
        "# Builder fast path: per-step vectors and update+solve",
        "",
        f"Command: `{command}` (commit {rows[0]['commit']})",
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


def _commit() -> str:
    """The checked-out commit (with ``+`` when the tree has changes), or ``""`` outside git."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return ""
    return head.stdout.strip() + ("+" if dirty.stdout.strip() else "")


def _write_csv(path: Path, rows: Sequence[dict[str, object]]) -> None:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)


def _read_csv(path: Path) -> list[dict[str, object]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="S1,S2,S3", help="comma-separated subset of S1,S2,S3 (default all)")
    ap.add_argument("--steps", type=int, default=200, help="closed-loop steps (S3: a quarter, default 200)")
    ap.add_argument("--repeats", type=int, default=3, help="passes over the sequence for the vector timings")
    ap.add_argument("--output", default=None, metavar="FILE",
                    help="FILE.csv: the rows, and FILE.md generated from them; another suffix: the Markdown only "
                         "(default: print the Markdown)")
    ap.add_argument("--render", default=None, metavar="CSV",
                    help="measure nothing: regenerate the Markdown beside CSV from its rows")
    args = ap.parse_args(argv)
    if args.render is not None:
        path = Path(args.render)
        path.with_suffix(".md").write_text(markdown(_read_csv(path)), encoding="utf-8")
        return 0
    args_text = " ".join(argv if argv is not None else sys.argv[1:])
    command = f"PYTHONPATH=$PWD OMP_NUM_THREADS=1 python benchmarks/bench_builder.py {args_text}".strip()
    load0 = os.getloadavg()[0]
    rows = run(args.sizes.split(","), args.steps, args.repeats)
    for r in rows:
        r.update(command=command, commit=_commit(), load_start=f"{load0:.1f}", load_end=f"{os.getloadavg()[0]:.1f}")
    if args.output is None:
        print(markdown(rows), end="")
        return 0
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix == ".csv":
        _write_csv(out, rows)
        out.with_suffix(".md").write_text(markdown(_read_csv(out)), encoding="utf-8")  # from the CSV as written
    else:
        out.write_text(markdown(rows), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
