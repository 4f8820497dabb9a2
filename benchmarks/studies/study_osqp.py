"""Formulation study: which OSQP settings and QP choices win on building MPC sequences.

Each row runs the same 200-step closed-loop sequence (see ``qpmpc.bench``) with one change
from the defaults; gaps are relative objective errors against cvxpy + Clarabel at 1e-9.

    taskset -c 0 .venv/bin/python benchmarks/studies/study_osqp.py --sizes S1,S2 --output FILE

``--output FILE``: CSV if FILE ends in ``.csv``, else the Markdown table (``benchmarks/render.py``);
the committed table is ``benchmarks/results/study_osqp.csv``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from qpmpc import MPCSolver, SolverOptions
from qpmpc.backends import make_backend
from qpmpc.bench import Row, _record, _run_mpc, sequence, table
from qpmpc.examples import building_problem
from qpmpc.qp import QP
from qpmpc.reference import CvxpyReference

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/, for render.py
from render import parse_markdown, write_table  # noqa: E402

VARIANTS: list[tuple[str, float, dict[str, object], str, str]] = [
    # label, eps, backend_options, warm start, form
    ("defaults (eps 1e-4, warm = previous)", 1e-4, {}, "previous", "sparse"),
    ("no warm start", 1e-4, {}, "none", "sparse"),
    ("warm start shifted by one stage", 1e-4, {}, "shift", "sparse"),
    ("+ check_termination 5", 1e-4, {"check_termination": 5}, "shift", "sparse"),
    ("+ adaptive_rho_interval 25", 1e-4, {"check_termination": 5, "adaptive_rho_interval": 25}, "shift", "sparse"),
    ("+ adaptive rho off", 1e-4, {"check_termination": 5, "adaptive_rho": False}, "shift", "sparse"),
    ("+ polishing", 1e-4, {"check_termination": 5, "adaptive_rho_interval": 25, "polishing": True}, "shift", "sparse"),
    (
        "eps 1e-3 + polishing",
        1e-3,
        {"check_termination": 5, "adaptive_rho_interval": 25, "polishing": True},
        "shift",
        "sparse",
    ),
    ("eps 1e-3, no polishing", 1e-3, {"check_termination": 5, "adaptive_rho_interval": 25}, "shift", "sparse"),
    ("eps 1e-5", 1e-5, {"check_termination": 5, "adaptive_rho_interval": 25}, "shift", "sparse"),
    ("condensed form", 1e-4, {"check_termination": 5, "adaptive_rho_interval": 25}, "shift", "condensed"),
    (
        "condensed + polishing eps 1e-3",
        1e-3,
        {"check_termination": 5, "adaptive_rho_interval": 25, "polishing": True},
        "shift",
        "condensed",
    ),
]


def run_variant(size, label, pb, seq, ref, eps, bo, ws, form):  # type: ignore[no-untyped-def]
    opts = SolverOptions(eps_abs=eps, eps_rel=eps, max_iter=4000, backend_options=bo)
    return _run_mpc(size, label, lambda: MPCSolver(pb, "osqp", options=opts, warm_start=ws, form=form), seq, ref)


def slack_curvature(size: str, steps: int) -> list[Row]:
    """ρ = 0 (pure L1 slack, an LP in the slacks) against ρ = 1 on the same closed loop."""
    rows = []
    for rho in (0.0, 1.0):
        ny, nu, N = {"S1": (1, 2, 10), "S2": (5, 13, 10), "S3": (5, 13, 96)}[size]
        sc = building_problem(ny, nu, N, rho=rho)
        pol = MPCSolver(sc.problem, "clarabel", options=SolverOptions(eps_abs=1e-9, eps_rel=1e-9))
        seq = [d for d, _ in sc.closed_loop(steps, lambda d, pol=pol: pol.solve(d).u[0])]
        cv = CvxpyReference(sc.problem, "CLARABEL", SolverOptions(eps_abs=1e-9, eps_rel=1e-9))
        ref = [cv.solve(d).objective for d in seq]
        rows.append(run_variant(size, f"slack curvature rho = {rho:g}", sc.problem, seq, ref, 1e-4,
                                {"check_termination": 5, "adaptive_rho_interval": 25}, "shift", "sparse"))
    return rows


def variable_order(size: str, pb, seq) -> list[Row]:  # type: ignore[no-untyped-def]
    """Stage-wise order against grouped order (all u, then all y, then all s), same QPs."""
    from qpmpc.build import QPBuilder

    b = QPBuilder(pb)
    lay = b.layout
    grouped = np.concatenate([lay.u_idx.ravel(), lay.y_idx.ravel(), lay.s_idx.ravel()])
    rows = []
    for label, perm in (("order stage-wise", np.arange(lay.n)), ("order grouped (u, y, s)", grouped)):
        for backend, opts in (
            (
                "osqp",
                SolverOptions(
                    eps_abs=1e-4, eps_rel=1e-4, backend_options={"check_termination": 5, "adaptive_rho_interval": 25}
                ),
            ),
            ("piqp", SolverOptions(eps_abs=1e-8, eps_rel=1e-8, backend_options={"kkt_solver": "sparse_multistage"})),
        ):
            Pm = sp.csc_matrix(np.eye(lay.n)[:, perm])
            qps = []
            for d in seq:
                qp = b.build(d)
                P = sp.triu(Pm.T @ qp.full_P() @ Pm).tocsc()
                A = (qp.A @ Pm).tocsc()
                A.sort_indices()
                P.sort_indices()
                qps.append(QP(P, qp.q[perm], A, qp.lower, qp.upper, qp.equality, qp.offset))
            be = make_backend(backend, opts)
            be.setup(qps[0])
            row = Row(size, f"{label}, {backend}", [], [], [], [], 0)
            for qp in qps:
                t0 = time.perf_counter()
                be.update(q=qp.q, lower=qp.lower, upper=qp.upper)
                res = be.solve()
                _record(row, time.perf_counter() - t0, res.solve_time_s, res.iterations, res.status.has_solution,
                        res.objective, None)  # timing study only: no reference gap
            rows.append(row)
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--sizes", default="S1,S2,S3")
    ap.add_argument("--output", default=None)
    args = ap.parse_args()
    rows: list[Row] = []
    for size in args.sizes.split(","):
        pb, seq = sequence(size, args.steps)
        cv = CvxpyReference(pb, "CLARABEL", SolverOptions(eps_abs=1e-9, eps_rel=1e-9))
        ref = [cv.solve(d).objective for d in seq]
        for label, eps, bo, ws, form in VARIANTS:
            if size == "S3" and form == "condensed":
                continue
            rows.append(run_variant(size, label, pb, seq, ref, eps, bo, ws, form))
            print(rows[-1].name, size, rows[-1].stats(), flush=True)
        rows += slack_curvature(size, args.steps)
        rows += variable_order(size, pb, seq)
    text = table(rows)
    print(text)
    if args.output:
        write_table(args.output, *parse_markdown(text))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
