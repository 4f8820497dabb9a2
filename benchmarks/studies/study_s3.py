"""S3 study (5 zones, 13 inputs, N = 96): what could bring an exact solve under 15 ms.

Every row runs the same 200-step closed-loop sequence as ``qpmpc bench`` (S3); gaps are
relative objective errors against cvxpy + Clarabel at 1e-9. Rows:

* PIQP multistage at 1e-8 (the best exact path of the benchmark), with its Ruiz scaling reused
  across updates, and with the soft output bounds rewritten in the variables ``a = y + s``,
  ``b = y − s`` (so ``a ≥ y_lo`` and ``b ≤ y_hi`` become variable bounds, and only ``a − b ≥ 0``
  stays a general row: half the general inequality rows);
* OSQP polished at eps 1e-3 / 3e-4 / 1e-4, with the fraction of steps whose polish succeeded
  (a successful polish is exact: gap ≈ 1e-11), and a certified cascade that falls back to PIQP
  multistage whenever the polish fails (exact on every step);
* cvxpy + OSQP polished at eps 1e-3, the cheapest cvxpy path at that accuracy.

    taskset -c 0 .venv/bin/python benchmarks/studies/study_s3.py --output benchmarks/results/study_s3.csv

``--output FILE``: CSV if FILE ends in ``.csv``, else the Markdown table (``benchmarks/render.py``).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from qpmpc import MPCSolver, SolverOptions
from qpmpc.bench import OSQP_TUNED, Row, _record, _run_cvxpy, _run_mpc, machine, sequence, table
from qpmpc.reference import CvxpyReference

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/, for render.py
from render import parse_markdown, write_table  # noqa: E402

IPM = SolverOptions(eps_abs=1e-8, eps_rel=1e-8)
MULTISTAGE = dataclasses.replace(IPM, backend_options={"kkt_solver": "sparse_multistage"})


def polished(eps: float) -> SolverOptions:
    return SolverOptions(eps_abs=eps, eps_rel=eps, max_iter=4000, backend_options={**OSQP_TUNED, "polishing": True})


def _polish_ok(solver: MPCSolver) -> bool:
    """Whether OSQP's last polish succeeded (``info.status_polish == 1``)."""
    ext = solver.backend._ext  # noqa: SLF001 - study of the native OSQP object
    return ext is not None and int(ext.info.status_polish) == 1


def run_polished(pb, seq, ref, eps: float, *, cascade: bool) -> Row:  # type: ignore[no-untyped-def]
    """OSQP polished at ``eps``; with ``cascade``, PIQP multistage re-solves the steps whose polish failed."""
    osqp = MPCSolver(pb, "osqp", options=polished(eps), scale=False)  # the study reads the native OSQP object
    piqp = MPCSolver(pb, "piqp", options=MULTISTAGE) if cascade else None
    osqp.solve(seq[0])
    if piqp is not None:
        piqp.solve(seq[0])
    row = Row("S3", "", [], [], [], [], 0)
    ok = 0
    for data, r in zip(seq, ref):
        t0 = time.perf_counter()
        sol = osqp.solve(data)
        good = _polish_ok(osqp)
        ok += good
        solve_s = sol.solve_time_s
        if piqp is not None and not good:
            sol = piqp.solve(data)
            solve_s += sol.solve_time_s
        _record(row, time.perf_counter() - t0, solve_s, sol.iterations, sol.status.has_solution, sol.objective, r)
    kind = "certified cascade (PIQP when the polish fails)" if cascade else "polished"
    row.name = f"OSQP {kind}, eps {eps:g}: polish ok {ok}/{len(seq)}"
    return row


def split_soft_bounds(pb, seq, ref) -> Row:  # type: ignore[no-untyped-def]
    """PIQP multistage on the QP after the change of variables ``(y, s) → (a, b) = (y + s, y − s)``."""
    import piqp

    builder = MPCSolver(pb, "piqp", options=MULTISTAGE).builder
    lay = builder.layout
    n = builder.build(seq[0]).n
    ys, ss = lay.y_idx.ravel(), lay.s_idx.ravel()
    keep = np.setdiff1d(np.arange(n), np.concatenate([ys, ss]))
    rows = np.concatenate([keep, ys, ys, ss, ss])
    cols = np.concatenate([keep, ys, ss, ys, ss])
    vals = np.concatenate(
        [
            np.ones(keep.size),
            np.full(ys.size, 0.5),
            np.full(ys.size, 0.5),
            np.full(ss.size, 0.5),
            np.full(ss.size, -0.5),
        ]
    )
    T = sp.csc_matrix((vals, (rows, cols)), shape=(n, n))  # z = T w

    def args(qp):  # type: ignore[no-untyped-def]
        P = (qp.P + sp.triu(qp.P, 1).T).tocsc()
        A = (qp.A @ T).tocsr()
        A.eliminate_zeros()
        eq = qp.lower == qp.upper
        cnt = np.diff(A.indptr)
        box = ~eq & (cnt == 1)
        r = np.flatnonzero(box)
        c, v = A.indices[A.indptr[r]], A.data[A.indptr[r]]
        lo, up = qp.lower[r] / v, qp.upper[r] / v
        lo, up = np.where(v > 0, lo, up), np.where(v > 0, up, lo)
        x_l, x_u = np.full(n, -np.inf), np.full(n, np.inf)
        np.maximum.at(x_l, c, lo)
        np.minimum.at(x_u, c, up)
        gen = ~eq & ~box
        return {"P": sp.triu(T.T @ P @ T).tocsc(), "c": T.T @ qp.q, "A": A[eq].tocsc(), "b": qp.lower[eq],
                "G": A[gen].tocsc(), "h_l": qp.lower[gen], "h_u": qp.upper[gen], "x_l": x_l, "x_u": x_u}

    qps = [builder.build(d) for d in seq]
    solver = piqp.SparseSolver()
    solver.settings.eps_abs = solver.settings.eps_rel = 1e-8
    solver.settings.kkt_solver = piqp.KKTSolver.sparse_multistage
    first = args(qps[0])
    solver.setup(**first)
    row = Row(
        "S3", f"PIQP multistage, soft bounds as (y+s, y-s): {first['G'].shape[0]} general rows", [], [], [], [], 0
    )
    for qp, r in zip(qps, ref):
        a = args(qp)  # the vectors are built outside the timed region (the matrices do not change)
        t0 = time.perf_counter()
        solver.update(c=a["c"], b=a["b"], h_l=a["h_l"], h_u=a["h_u"], x_l=a["x_l"], x_u=a["x_u"])
        t1 = time.perf_counter()
        solver.solve()
        t2 = time.perf_counter()
        res = solver.result
        _record(
            row,
            t2 - t0,
            t2 - t1,
            int(res.info.iter),
            res.info.status.name == "PIQP_SOLVED",
            qp.objective(T @ np.array(res.x)),
            r,
        )
    return row


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--output", default=None)
    a = ap.parse_args(argv)
    pb, seq = sequence("S3", a.steps)
    refsolver = CvxpyReference(pb, "CLARABEL", SolverOptions(eps_abs=1e-9, eps_rel=1e-9))
    ref = [refsolver.solve(d).objective for d in seq]
    ms_reuse = dataclasses.replace(
        IPM, backend_options={"kkt_solver": "sparse_multistage", "preconditioner_reuse_on_update": True}
    )
    ms_threads = dataclasses.replace(IPM, backend_options={"kkt_solver": "sparse_multistage", "num_threads": 2})
    plan: list[Callable[[], Row]] = [
        lambda: _run_mpc(
            "S3",
            "PIQP multistage (benchmark configuration)",
            lambda: MPCSolver(pb, "piqp", options=MULTISTAGE),
            seq,
            ref,
        ),
        lambda: _run_mpc(
            "S3", "PIQP multistage, scaling reused on update", lambda: MPCSolver(pb, "piqp", options=ms_reuse), seq, ref
        ),
        lambda: _run_mpc(
            "S3", "PIQP multistage, num_threads 2", lambda: MPCSolver(pb, "piqp", options=ms_threads), seq, ref
        ),
        lambda: split_soft_bounds(pb, seq, ref),
        *[lambda e=e: run_polished(pb, seq, ref, e, cascade=False) for e in (1e-3, 3e-4, 1e-4)],
        *[lambda e=e: run_polished(pb, seq, ref, e, cascade=True) for e in (1e-3, 3e-4, 1e-4)],
        lambda: _run_cvxpy("S3", "cvxpy + OSQP polished eps 1e-3", pb, "OSQP", polished(1e-3), seq, ref),
        lambda: _run_cvxpy("S3", "cvxpy + PIQP", pb, "PIQP", IPM, seq, ref),
        lambda: _run_mpc(
            "S3",
            "PIQP multistage (benchmark configuration), again",
            lambda: MPCSolver(pb, "piqp", options=MULTISTAGE),
            seq,
            ref,
        ),
    ]
    rows = []
    for fn in plan:
        rows.append(fn())
        st = rows[-1].stats()
        print(
            f"  {rows[-1].name:70s} median {st['median']:7.2f} ms  p90 {st['p90']:7.2f}  gap max {st['gap_max']:.1e}",
            flush=True,
        )
    text = table(rows)
    print(f"Machine: {machine()}\n\n{text}")
    if a.output:
        write_table(a.output, *parse_markdown(text))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
