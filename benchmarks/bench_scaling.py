"""District scale: S3/S4 side by side, and how each backend's step time grows with N and with the zones.

Two sections, both on closed-loop sequences of building-shaped ARX problems
(:func:`qpmpc.examples.building_problem`, one lag, a move weight, soft comfort bounds on every zone),
generated once per size and fed identically to every configuration:

* ``sizes``: S3 (5 zones, 13 inputs, N = 96) and S4 (25 zones, 60 inputs, N = 96: 10 560
  variables), every native backend and the cvxpy paths, objective gap to cvxpy + Clarabel at 1e-9;
* ``sweep``: median step time against N (10 … 288, 5 zones) and against the zones (1 … 50,
  N = 96) for every native backend, gap to the PIQP backend (multistage) at 1e-9 on the same steps;
  a backend stops growing along an axis once one of its points takes longer than ``--cap-s``.

Time per step: the whole ``MPCSolver.solve`` call (value update + warm start + solve), the first
step (setup) untimed; wall time (median, p90) and the process's CPU time (median: on a shared
machine the wall time also counts the time the process waits for a core). Results: ``--output``
CSV (or Markdown) per section, ``--figure`` the log-log
PNG of the sweep (from the sweep CSV: ``--figure-only`` redraws it).

    OMP_NUM_THREADS=1 nice -n 5 taskset -c 0 .venv/bin/python benchmarks/bench_scaling.py sizes \
        --output benchmarks/results/scaling_sizes.csv
    OMP_NUM_THREADS=1 nice -n 5 taskset -c 0 .venv/bin/python benchmarks/bench_scaling.py sweep \
        --output benchmarks/results/scaling_sweep.csv --figure benchmarks/results/scaling.png
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from render import write_table

from qpmpc.backends import available_backends
from qpmpc.examples import building_problem
from qpmpc.options import SolverOptions
from qpmpc.problem import MPCProblem, StepData
from qpmpc.solver import MPCSolver

#: zones -> inputs (S1: 1/2, S3: 5/13, S4: 25/60)
INPUTS = {1: 2, 2: 5, 5: 13, 10: 24, 25: 60, 50: 120}
SIZES = {"S3": (5, 13, 96), "S4": (25, 60, 96)}
HORIZONS = (10, 24, 48, 96, 192, 288)
ZONES = (1, 2, 5, 10, 25, 50)
IPM = SolverOptions(eps_abs=1e-8, eps_rel=1e-8)
EXACT = SolverOptions(eps_abs=1e-9, eps_rel=1e-9)
OSQP = SolverOptions(eps_abs=1e-4, eps_rel=1e-4, max_iter=4000, backend_options={"check_termination": 5})


def _hpipm(pb: MPCProblem, mode: str = "speed") -> MPCSolver:
    opts = dataclasses.replace(IPM, backend_options={"mode": mode})
    return MPCSolver(pb, "hpipm", options=opts)


def native_configs() -> dict[str, Callable[[MPCProblem], MPCSolver]]:
    """Every installed native backend as it is run here (label -> solver factory)."""
    have = set(available_backends())
    out: dict[str, Callable[[MPCProblem], MPCSolver]] = {}
    if "hpipm" in have:
        out["hpipm"] = _hpipm
    if "piqp" in have:
        out["piqp multistage"] = lambda pb: MPCSolver(pb, "piqp", options=dataclasses.replace(
            IPM, backend_options={"kkt_solver": "sparse_multistage"}))
        out["piqp"] = lambda pb: MPCSolver(pb, "piqp", options=IPM)
    if "clarabel" in have:
        out["clarabel"] = lambda pb: MPCSolver(pb, "clarabel", options=IPM)
    if "osqp" in have:
        out["osqp eps 1e-4"] = lambda pb: MPCSolver(pb, "osqp", options=OSQP)
    return out


def sequence(ny: int, nu: int, N: int, steps: int, seed: int = 0) -> tuple[MPCProblem, list[StepData]]:
    """A closed loop of ``steps`` step data (the policy: HPIPM when it is built, else Clarabel, at 1e-8)."""
    sc = building_problem(ny, nu, N, seed=seed)
    cfg = native_configs()
    policy = cfg["hpipm"](sc.problem) if "hpipm" in cfg else MPCSolver(sc.problem, "clarabel", options=IPM)
    return sc.problem, [d for d, _ in sc.closed_loop(steps, lambda d: policy.solve(d).u[0])]


def run(make: Callable[[], object], seq: Sequence[StepData], cap_s: float) -> dict[str, object]:
    """Times of a persistent solver through ``seq`` (the first call sets up, untimed; stops past ``cap_s``)."""
    t_setup = time.perf_counter()
    solver = make()
    first = solver.solve(seq[0])  # type: ignore[attr-defined]
    setup_s = time.perf_counter() - t_setup
    times, cpu, objs, iters, fails = [], [], [], [], 0
    start = time.perf_counter()
    for data in seq:
        t0, c0 = time.perf_counter(), time.process_time()
        sol = solver.solve(data)  # type: ignore[attr-defined]
        times.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
        iters.append(sol.iterations)
        ok = sol.status.has_solution and sol.status.value == "solved"
        fails += 0 if ok else 1
        objs.append(sol.objective if sol.status.has_solution else np.nan)
        if time.perf_counter() - start > cap_s and len(times) >= 2:
            break
    del first
    return {"times": np.array(times), "cpu": np.array(cpu), "objs": np.array(objs), "iters": np.array(iters),
            "fails": fails, "setup_s": setup_s}


def _gap(objs: np.ndarray, ref: np.ndarray) -> float:
    k = min(objs.size, ref.size)
    g = np.abs(objs[:k] - ref[:k]) / np.maximum(1.0, np.abs(ref[:k]))
    return float(np.nanmax(g)) if np.isfinite(g).any() else float("nan")


def _cvxpy(pb: MPCProblem, solver: str, options: SolverOptions) -> Callable[[], object]:
    def make() -> object:
        from qpmpc.reference import CvxpyReference

        return CvxpyReference(pb, solver, options)
    return make


def section_sizes(sizes: Sequence[str], steps: dict[str, int], cap_s: float, progress: bool) -> list[list[str]]:
    """S3/S4: every native backend and the cvxpy paths; gap to cvxpy + Clarabel at 1e-9."""
    import cvxpy

    rows = []
    for size in sizes:
        ny, nu, N = SIZES[size]
        pb, seq = sequence(ny, nu, N, steps[size])
        t0 = time.perf_counter()
        ref = run(_cvxpy(pb, "CLARABEL", EXACT), seq, float("inf"))["objs"]
        if progress:
            print(f"  {size}: reference {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        nvar = N * (nu + 2 * ny)
        plan: list[tuple[str, Callable[[], object]]] = [(k, lambda f=f, pb=pb: f(pb))
                                                      for k, f in native_configs().items()]
        if "hpipm" in available_backends():
            plan.insert(1, ("hpipm speed_abs", lambda pb=pb: _hpipm(pb, "speed_abs")))
        installed = set(cvxpy.installed_solvers())
        for name, opts in (("CLARABEL", IPM), ("PIQP", IPM), ("OSQP", OSQP)):
            if name in installed:
                plan.append((f"cvxpy + {name.capitalize() if name != 'PIQP' else name}", _cvxpy(pb, name, opts)))
        for label, make in plan:
            r = run(make, seq, cap_s)
            t = r["times"]
            rows.append([size, str(ny), str(nu), str(N), str(nvar), label, f"{np.median(t):.3f}",
                         f"{np.percentile(t, 90):.3f}", f"{np.median(r['cpu']):.3f}", f"{np.median(r['iters']):.0f}",
                         f"{_gap(r['objs'], ref):.1e}", str(r["fails"]), str(t.size)])
            if progress:
                print("  " + " ".join(rows[-1]), file=sys.stderr)
    return rows


SIZE_HEADER = ["size", "zones", "inputs", "N", "variables", "configuration", "median (ms)", "p90 (ms)",
               "CPU median (ms)", "iters", "rel. gap max", "not solved", "steps"]
SWEEP_HEADER = ["axis", "zones", "inputs", "N", "variables", "backend", "median (ms)", "p90 (ms)", "CPU median (ms)",
                "iters", "rel. gap max", "not solved", "steps"]


def section_sweep(steps: int, cap_s: float, progress: bool, horizons: Sequence[int],
                  zones: Sequence[int]) -> list[list[str]]:
    """Median step time against N (5 zones) and against the zones (N = 96) for every native backend."""
    rows = []
    points = [("N", 5, N) for N in horizons] + [("zones", z, 96) for z in zones]
    stopped: set[tuple[str, str]] = set()
    for axis, ny, N in points:
        nu = INPUTS[ny]
        pb, seq = sequence(ny, nu, N, steps)
        nvar = N * (nu + 2 * ny)
        ref = run(lambda pb=pb: MPCSolver(pb, "piqp", options=dataclasses.replace(
            EXACT, backend_options={"kkt_solver": "sparse_multistage"})), seq, cap_s)["objs"]
        for label, f in native_configs().items():
            if (axis, label) in stopped:
                continue
            t0 = time.perf_counter()
            r = run(lambda f=f, pb=pb: f(pb), seq, cap_s)
            wall = time.perf_counter() - t0
            t = r["times"]
            rows.append([axis, str(ny), str(nu), str(N), str(nvar), label, f"{np.median(t):.3f}",
                         f"{np.percentile(t, 90):.3f}", f"{np.median(r['cpu']):.3f}", f"{np.median(r['iters']):.0f}",
                         f"{_gap(r['objs'], ref):.1e}", str(r["fails"]), str(t.size)])
            if progress:
                print("  " + " ".join(rows[-1]) + f"  ({wall:.1f} s)", file=sys.stderr)
            if wall > cap_s:
                stopped.add((axis, label))
    return rows


def figure(csv_path: Path, png: Path) -> None:
    """Log-log median step time against N and against the zones, one line per backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with csv_path.open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    col = "CPU median (ms)" if rows and "CPU median (ms)" in rows[0] else "median (ms)"
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, axis, xkey, xlabel in ((axes[0], "N", "N", "horizon N (5 zones, 13 inputs)"),
                                   (axes[1], "zones", "zones", "zones (N = 96; inputs ≈ 2.4 × zones)")):
        sel = [r for r in rows if r["axis"] == axis]
        for b in dict.fromkeys(r["backend"] for r in sel):
            pts = sorted((float(r[xkey]), float(r[col])) for r in sel if r["backend"] == b)
            ax.loglog([p[0] for p in pts], [p[1] for p in pts], "o-", label=b)
        xs = sorted({float(r[xkey]) for r in sel})
        if axis == "N" and xs:
            ref = [r for r in sel if r["backend"] == "hpipm"]
            if ref:
                x0, y0 = min((float(r[xkey]), float(r[col])) for r in ref)
                ax.loglog(xs, [y0 * x / x0 for x in xs], "k:", lw=1, label="∝ N (from hpipm's first point)")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("median CPU time per step (ms)" if col.startswith("CPU") else "median step time (ms)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("qpmpc: receding-horizon step time (update + solve), 2-core AMD EPYC VM")
    fig.tight_layout()
    fig.savefig(png, dpi=110)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("section", choices=["sizes", "sweep"])
    ap.add_argument("--sizes", default="S3,S4", help="comma-separated subset of S3,S4 (sizes section)")
    ap.add_argument("--steps", type=int, default=None, help="steps per sequence (default: S3 20, S4 6, sweep 6)")
    ap.add_argument("--cap-s", type=float, default=20.0, help="time cap per configuration and point (s)")
    ap.add_argument("--horizons", default=",".join(map(str, HORIZONS)))
    ap.add_argument("--zones", default=",".join(map(str, ZONES)))
    ap.add_argument("--output", type=Path, default=None, help="CSV (.csv) or Markdown table of the section")
    ap.add_argument("--figure", type=Path, default=None, help="PNG of the sweep (sweep section)")
    ap.add_argument("--figure-only", action="store_true", help="redraw --figure from --output (sweep CSV)")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    if a.figure_only:
        if a.output is None or a.figure is None:
            ap.error("--figure-only needs --output (the sweep CSV) and --figure")
        figure(a.output, a.figure)
        return 0
    if a.section == "sizes":
        sizes = a.sizes.split(",")
        for s in sizes:
            if s not in SIZES:
                ap.error(f"--sizes: expected names from {sorted(SIZES)}, got {s!r}")
        steps = {"S3": a.steps or 20, "S4": a.steps or 6}
        header, rows = SIZE_HEADER, section_sizes(sizes, steps, a.cap_s, not a.quiet)
    else:
        header = SWEEP_HEADER
        zones = [int(z) for z in a.zones.split(",")]
        for z in zones:
            if z not in INPUTS:
                ap.error(f"--zones: expected values from {sorted(INPUTS)}, got {z}")
        rows = section_sweep(a.steps or 6, a.cap_s, not a.quiet, [int(n) for n in a.horizons.split(",")], zones)
    if a.output is None:
        from render import markdown

        print(markdown(header, rows))
    else:
        write_table(a.output, header, rows)
        if a.section == "sweep" and a.figure is not None and a.output.suffix == ".csv":
            figure(a.output, a.figure)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
