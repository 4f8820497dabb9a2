"""Native Clarabel vs cvxpy + Clarabel at N = 96 (S3 of the QP benchmark), side by side, and where
the native path's time went: the explicit zeros the builder reserves in ``P`` for whole ``R`` blocks.

Three configurations run the same closed-loop sequence, interleaved step by step:
``qpmpc clarabel`` (explicit zeros of ``P`` dropped at setup, the default now), ``qpmpc clarabel,
P with its explicit zeros`` (the previous behaviour) and ``cvxpy + Clarabel``; all at 1e-8.
Written: ``benchmarks/results/clarabel_n96.csv`` and ``.md``.

Command::

    PYTHONPATH=$PWD OMP_NUM_THREADS=1 nice -n 5 python benchmarks/bench_clarabel_n96.py --steps 20
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np

from qpmpc.backends import clarabel_
from qpmpc.bench import machine, sequence
from qpmpc.options import SolverOptions
from qpmpc.reference import CvxpyReference
from qpmpc.solver import MPCSolver

OUT = Path(__file__).resolve().parent / "results"


class _KeepZeros(clarabel_.ClarabelBackend):
    """The previous behaviour: ``P`` handed to Clarabel with its explicit zeros."""

    def _setup(self, qp):  # type: ignore[no-untyped-def]
        keep = clarabel_._drop_zeros  # noqa: SLF001
        clarabel_._drop_zeros = lambda P: P  # noqa: SLF001
        try:
            super()._setup(qp)
            self._P_keep = np.arange(qp.P.nnz)
        finally:
            clarabel_._drop_zeros = keep  # noqa: SLF001


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20)
    args = ap.parse_args(argv)
    pb, seq = sequence("S3", args.steps)
    ipm = SolverOptions(eps_abs=1e-8, eps_rel=1e-8)
    native = MPCSolver(pb, "clarabel", options=ipm)
    zeros = MPCSolver(pb, _KeepZeros(ipm))
    cv = CvxpyReference(pb, "CLARABEL", ipm)
    runs = {"qpmpc clarabel": (native.solve, []), "qpmpc clarabel, P with its explicit zeros": (zeros.solve, []),
            "cvxpy + Clarabel": (cv.solve, [])}
    for fn, _ in runs.values():
        fn(seq[0])
    objs: dict[str, list[float]] = {k: [] for k in runs}
    for k, data in enumerate(seq):
        order = list(runs.items())
        order = order[k % 3:] + order[:k % 3]
        for name, (fn, acc) in order:
            t0 = time.perf_counter()
            sol = fn(data)
            acc.append(time.perf_counter() - t0)
            objs[name].append(sol.objective)
    qp = native.backend.qp
    ref = np.asarray(objs["cvxpy + Clarabel"])
    rows = []
    for name, (_, acc) in runs.items():
        gap = np.abs(np.asarray(objs[name]) - ref) / np.maximum(1.0, np.abs(ref))
        rows.append({"configuration": name, "steps": len(acc), "median_ms": float(np.median(acc)) * 1e3,
                     "p90_ms": float(np.percentile(acc, 90)) * 1e3, "max_rel_gap_vs_cvxpy": float(gap.max())})
        print(f"  {name:45s} median {rows[-1]['median_ms']:.1f} ms", file=sys.stderr)
    OUT.mkdir(exist_ok=True)
    with open(OUT / "clarabel_n96.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    base = rows[2]["median_ms"]
    lines = [
        "# Clarabel at N = 96 (S3): native vs cvxpy",
        "",
        "Command: `PYTHONPATH=$PWD OMP_NUM_THREADS=1 nice -n 5 python benchmarks/bench_clarabel_n96.py "
        f"--steps {args.steps}`",
        "",
        f"Machine: {machine()} (shared; the three run interleaved, so compare ratios).",
        "",
        f"QP: n = {qp.n}, m = {qp.m}, nnz(A) = {qp.A.nnz}; P (upper triangle) reserves {qp.P.nnz} entries, "
        f"{int((qp.P.data == 0).sum())} of them explicit zeros (whole nu×nu blocks for R, which is diagonal here).",
        "",
        "| configuration | median step (ms) | p90 (ms) | cvxpy median / this median "
        "| max rel. objective gap vs cvxpy |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['configuration']} | {r['median_ms']:.1f} | {r['p90_ms']:.1f} | {base / r['median_ms']:.2f} | "
            f"{r['max_rel_gap_vs_cvxpy']:.1e} |"
        )
    (OUT / "clarabel_n96.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
