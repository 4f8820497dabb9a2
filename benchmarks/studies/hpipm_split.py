"""Where the ``hpipm`` backend's step time goes: HPIPM's C solve against the Python around it, per size.

For each size (closed-loop sequences of :func:`benchmarks.bench_scaling.sequence`, the same as the
scaling benchmark), the step (``MPCSolver.solve``: value update, warm start, solve, recovery of the
QP's vectors, certificate) is timed, and inside it the one call of HPIPM's solver
(``d_ocp_qp_ipm_solve``). Columns: median step, median C solve, the rest (Python), iterations, the
C time per iteration and per iteration and stage (constant when the solve is linear in N), and
``nx``/``nu`` of a middle stage.

``--section ratios``: S3 and S4 with ``hpipm``, PIQP multistage and cvxpy + PIQP (the fastest exact
cvxpy path of the scaling benchmark) timed step by step in turn on the same data, so that a change
of the machine's load between configurations cannot enter their ratios: the medians and the
median of the per-step ratios to ``hpipm``::

    OMP_NUM_THREADS=1 nice -n 5 taskset -c 0 .venv/bin/python benchmarks/studies/hpipm_split.py \
        --output benchmarks/results/hpipm_split.csv
    OMP_NUM_THREADS=1 nice -n 5 taskset -c 0 .venv/bin/python benchmarks/studies/hpipm_split.py \
        --section ratios --output benchmarks/results/hpipm_ratios.csv

``--section before-after --old-commit REV``: the ``hpipm`` backend of an earlier commit (its
``qpmpc/backends/hpipm_.py``, read with ``git show`` and loaded beside the current package) against
the current one, step by step in turn on the same S3 and S4 sequences::

    OMP_NUM_THREADS=1 nice -n 5 taskset -c 0 .venv/bin/python benchmarks/studies/hpipm_split.py \
        --section before-after --old-commit 332194f --output benchmarks/results/hpipm_before_after.csv
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import bench_scaling as bs  # noqa: E402
from render import markdown, write_table  # noqa: E402

HEADER = ["zones", "inputs", "N", "nx", "nu", "steps", "step wall median (ms)", "step CPU median (ms)",
          "C solve CPU median (ms)", "rest CPU median (ms)", "iters", "C CPU per iter (ms)",
          "C CPU per iter and stage (µs)"]
POINTS = [(5, 48), (5, 96), (5, 192), (5, 288), (1, 96), (10, 96), (25, 96)]


def measure(ny: int, N: int, steps: int) -> list[str]:
    """One row: the split of ``hpipm``'s step at ``ny`` zones and horizon ``N``."""
    nu = bs.INPUTS[ny]
    pb, seq = bs.sequence(ny, nu, N, steps)
    s = bs._hpipm(pb)
    s.solve(seq[0])
    lib = s.backend._lib
    solve_c = lib.d_ocp_qp_ipm_solve
    c_times: list[float] = []

    def timed(*args: object) -> None:
        t0 = time.process_time()
        solve_c(*args)
        c_times.append(time.process_time() - t0)

    lib.d_ocp_qp_ipm_solve = timed
    wall, step, c_step, iters = [], [], [], []
    for d in seq:
        n0 = len(c_times)
        t0, c0 = time.perf_counter(), time.process_time()
        sol = s.solve(d)
        step.append(time.process_time() - c0)
        wall.append(time.perf_counter() - t0)
        c_step.append(sum(c_times[n0:]))  # a repeat (classical recursion, refine) counts in the step
        iters.append(sol.iterations)
    lib.d_ocp_qp_ipm_solve = solve_c
    st, c, it = np.array(step) * 1e3, np.array(c_step) * 1e3, np.array(iters)
    per_it = c / np.maximum(it, 1)
    b = s.backend
    return [str(ny), str(nu), str(N), str(int(b.nx[1])), str(int(b.nu[1])), str(st.size),
            f"{np.median(wall) * 1e3:.3f}", f"{np.median(st):.3f}", f"{np.median(c):.3f}", f"{np.median(st - c):.3f}",
            f"{np.median(it):.0f}", f"{np.median(per_it):.3f}", f"{np.median(per_it) / N * 1e3:.2f}"]


RATIO_HEADER = ["size", "configuration", "steps", "median (ms)", "p90 (ms)", "CPU median (ms)", "iters",
                "rel. gap max", "median ratio to hpipm", "CPU median ratio to hpipm"]


def ratios(size: str, steps: int) -> list[list[str]]:
    """``hpipm``, PIQP multistage and cvxpy + PIQP in turn, step by step, on one sequence of ``size``."""
    import dataclasses

    from qpmpc.reference import CvxpyReference
    from qpmpc.solver import MPCSolver

    ny, nu, N = bs.SIZES[size]
    pb, seq = bs.sequence(ny, nu, N, steps)
    ref = CvxpyReference(pb, "CLARABEL", bs.EXACT)
    refs = [ref.solve(d).objective for d in seq]
    make = {"hpipm": lambda: bs._hpipm(pb),
            "piqp multistage": lambda: MPCSolver(pb, "piqp", options=dataclasses.replace(
                bs.IPM, backend_options={"kkt_solver": "sparse_multistage"})),
            "cvxpy + PIQP": lambda: CvxpyReference(pb, "PIQP", bs.IPM)}
    solvers = {k: f() for k, f in make.items()}
    for s in solvers.values():
        s.solve(seq[0])  # set-up, untimed
    t: dict[str, list[float]] = {k: [] for k in solvers}
    cpu: dict[str, list[float]] = {k: [] for k in solvers}
    objs: dict[str, list[float]] = {k: [] for k in solvers}
    iters: dict[str, list[int]] = {k: [] for k in solvers}
    for d in seq:
        for k, s in solvers.items():
            t0, c0 = time.perf_counter(), time.process_time()
            sol = s.solve(d)
            t[k].append((time.perf_counter() - t0) * 1e3)
            cpu[k].append((time.process_time() - c0) * 1e3)
            objs[k].append(sol.objective)
            iters[k].append(sol.iterations)
    base, cbase = np.array(t["hpipm"]), np.array(cpu["hpipm"])
    rows = []
    for k in solvers:
        tk, ck = np.array(t[k]), np.array(cpu[k])
        gap = bs._gap(np.array(objs[k]), np.array(refs))
        rows.append([size, k, str(tk.size), f"{np.median(tk):.3f}", f"{np.percentile(tk, 90):.3f}",
                     f"{np.median(ck):.3f}", f"{np.median(iters[k]):.0f}", f"{gap:.1e}", f"{np.median(tk / base):.2f}",
                     f"{np.median(ck / cbase):.2f}"])
    return rows


def _old_backend(rev: str) -> type:
    """The ``HPIPMBackend`` class of ``qpmpc/backends/hpipm_.py`` at commit ``rev`` (a single-file backend)."""
    import importlib.util
    import subprocess
    import tempfile

    src = subprocess.run(["git", "show", f"{rev}:qpmpc/backends/hpipm_.py"], cwd=ROOT.parent, check=True,
                         capture_output=True, text=True).stdout
    path = Path(tempfile.mkdtemp()) / f"hpipm_{rev}.py"
    path.write_text(src, encoding="utf-8")
    spec = importlib.util.spec_from_file_location(f"hpipm_{rev}", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.HPIPMBackend  # type: ignore[no-any-return]


def before_after(size: str, steps: int, rev: str) -> list[list[str]]:
    """The backend of commit ``rev`` and the current one, step by step in turn on one sequence of ``size``."""
    import dataclasses

    from qpmpc.solver import MPCSolver

    ny, nu, N = bs.SIZES[size]
    pb, seq = bs.sequence(ny, nu, N, steps)
    opts = dataclasses.replace(bs.IPM, backend_options={"mode": "speed"})
    old = _old_backend(rev)
    solvers = {f"hpipm at {rev}": MPCSolver(pb, old(opts), options=opts), "hpipm": bs._hpipm(pb)}
    for s in solvers.values():
        s.solve(seq[0])
    t: dict[str, list[float]] = {k: [] for k in solvers}
    cpu: dict[str, list[float]] = {k: [] for k in solvers}
    objs: dict[str, list[float]] = {k: [] for k in solvers}
    iters: dict[str, list[int]] = {k: [] for k in solvers}
    for d in seq:
        for k, s in solvers.items():
            t0, c0 = time.perf_counter(), time.process_time()
            sol = s.solve(d)
            t[k].append((time.perf_counter() - t0) * 1e3)
            cpu[k].append((time.process_time() - c0) * 1e3)
            objs[k].append(sol.objective)
            iters[k].append(sol.iterations)
    base, cbase = np.array(t["hpipm"]), np.array(cpu["hpipm"])
    ref = np.array(objs[f"hpipm at {rev}"])
    rows = []
    for k in solvers:
        tk, ck = np.array(t[k]), np.array(cpu[k])
        rows.append([size, k, str(tk.size), f"{np.median(tk):.3f}", f"{np.percentile(tk, 90):.3f}",
                     f"{np.median(ck):.3f}", f"{np.median(iters[k]):.0f}", f"{bs._gap(np.array(objs[k]), ref):.1e}",
                     f"{np.median(tk / base):.2f}", f"{np.median(ck / cbase):.2f}"])
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--section", choices=["split", "ratios", "before-after"], default="split")
    ap.add_argument("--old-commit", default="332194f", help="before-after: the commit of the earlier backend")
    ap.add_argument("--steps", type=int, default=8, help="steps per sequence (ratios: S3 this, S4 a third)")
    ap.add_argument("--output", type=Path, default=None, help="CSV (.csv) or Markdown table")
    a = ap.parse_args(argv)
    rows = []
    if a.section == "split":
        header = HEADER
        for ny, N in POINTS:
            rows.append(measure(ny, N, a.steps if ny < 25 else max(3, a.steps // 2)))
            print("  " + " ".join(rows[-1]), file=sys.stderr)
    elif a.section == "ratios":
        header = RATIO_HEADER
        for size, n in (("S3", a.steps), ("S4", max(3, a.steps // 3))):
            rows += ratios(size, n)
            print("\n".join("  " + " ".join(r) for r in rows[-3:]), file=sys.stderr)
    else:
        header = [*RATIO_HEADER[:7], "rel. gap max to the earlier", *RATIO_HEADER[8:]]
        for size, n in (("S3", a.steps), ("S4", max(3, a.steps // 3))):
            rows += before_after(size, n, a.old_commit)
            print("\n".join("  " + " ".join(r) for r in rows[-2:]), file=sys.stderr)
    if a.output is None:
        print(markdown(header, rows))
    else:
        write_table(a.output, header, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
