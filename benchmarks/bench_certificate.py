"""Cost of the certificate (qpmpc.certificate) per receding-horizon step, S1 and S2 of the QP benchmark.

For each configuration two persistent solvers run the same closed-loop sequence side by side
(one with ``certify=True``, one with ``certify=False``, alternating which goes first); per step
the certificate itself is also timed alone on the certified solver's QP and answer. Written:
``benchmarks/results/qp_certificate.csv`` and ``.md``.

Command::

    PYTHONPATH=$PWD OMP_NUM_THREADS=1 nice -n 5 python benchmarks/bench_certificate.py --steps 200
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np

from qpmpc.bench import OSQP_TUNED, machine, sequence
from qpmpc.options import SolverOptions
from qpmpc.solver import MPCSolver

OUT = Path(__file__).resolve().parent / "results"


def configs() -> list[tuple[str, str, SolverOptions, str]]:
    ipm = SolverOptions(eps_abs=1e-8, eps_rel=1e-8)
    oo = SolverOptions(eps_abs=1e-4, eps_rel=1e-4, max_iter=4000, backend_options=OSQP_TUNED)
    return [("qpmpc osqp (tuned)", "osqp", oo, "sparse"), ("qpmpc clarabel", "clarabel", ipm, "sparse"),
            ("qpmpc piqp", "piqp", ipm, "sparse"), ("qpmpc daqp condensed", "daqp", SolverOptions(), "condensed")]


def run(size: str, steps: int) -> list[dict[str, object]]:
    pb, seq = sequence(size, steps)
    rows = []
    for label, backend, opts, form in configs():
        on = MPCSolver(pb, backend, options=opts, form=form, certify=True)
        off = MPCSolver(pb, backend, options=opts, form=form, certify=False)
        on.solve(seq[0])
        off.solve(seq[0])
        t_on, t_off, t_cert, inacc = [], [], [], 0
        for k, data in enumerate(seq):
            pair = [(on, t_on), (off, t_off)] if k % 2 == 0 else [(off, t_off), (on, t_on)]
            for solver, acc in pair:
                t0 = time.perf_counter()
                sol = solver.solve(data)
                acc.append(time.perf_counter() - t0)
                if solver is on:
                    inacc += sol.status.value == "inaccurate"
                    last = sol
            t0 = time.perf_counter()
            on.certifier.check(on.backend.qp, last.z, last.dual)  # type: ignore[union-attr]
            t_cert.append(time.perf_counter() - t0)
        med_off = float(np.median(t_off))
        row = {"size": size, "configuration": label, "steps": len(seq),
               "step_median_ms": med_off * 1e3, "step_p90_ms": float(np.percentile(t_off, 90)) * 1e3,
               "step_certified_median_ms": float(np.median(t_on)) * 1e3,
               "certificate_median_us": float(np.median(t_cert)) * 1e6,
               "certificate_p90_us": float(np.percentile(t_cert, 90)) * 1e6,
               "certificate_share_pct": 100.0 * float(np.median(t_cert)) / med_off,
               "inaccurate_steps": inacc}
        rows.append(row)
        print(
            f"  {size} {label:24s} step {row['step_median_ms']:.3f} ms  "
            f"certificate {row['certificate_median_us']:.1f} µs"
            f" ({row['certificate_share_pct']:.1f} %)  inaccurate {inacc}",
            file=sys.stderr,
        )
    return rows


def markdown(rows: list[dict[str, object]], command: str) -> str:
    head = ("| size | configuration | step median (ms), certify off | p90 (ms) | step median (ms), certify on | "
            "certificate median (µs) | certificate p90 (µs) | certificate / median step | steps called inaccurate |")
    lines = ["# Cost of the certificate behind every \"solved\"", "",
             f"Command: `{command}`", "", f"Machine: {machine()}.", "",
             "The certificate (qpmpc.certificate) is timed alone on each step's QP and answer; the step "
             "columns time whole `MPCSolver.solve` calls of two solvers run side by side.", "", head,
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['size']} | {r['configuration']} | {r['step_median_ms']:.3f} | {r['step_p90_ms']:.3f} | "
                     f"{r['step_certified_median_ms']:.3f} | {r['certificate_median_us']:.1f} | "
                     f"{r['certificate_p90_us']:.1f} | {r['certificate_share_pct']:.1f} % | {r['inaccurate_steps']} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--sizes", default="S1,S2")
    args = ap.parse_args(argv)
    rows = []
    for size in args.sizes.split(","):
        rows += run(size, args.steps)
    OUT.mkdir(exist_ok=True)
    with open(OUT / "qp_certificate.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    command = "PYTHONPATH=$PWD OMP_NUM_THREADS=1 nice -n 5 python benchmarks/bench_certificate.py " + " ".join(
        f"--{k} {v}" for k, v in vars(args).items())
    (OUT / "qp_certificate.md").write_text(markdown(rows, command), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
