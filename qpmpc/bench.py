"""Receding-horizon QP benchmark: backends side by side on the same sequences of problems.

Each size is a closed loop of ``steps`` MPC steps on a building-shaped ARX model
(:func:`qpmpc.examples.building_problem`); the sequence of step data is generated once and
fed identically to every configuration. Per step we time the whole ``solve`` call (value
update + warm start + solve, "update+solve") and the solver call alone ("solve"), and compare
the objective to an independent reference (cvxpy + Clarabel at 1e-9). The command is
``qpmpc bench`` (:mod:`qpmpc.cli.bench`).
"""

from __future__ import annotations

import dataclasses
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from qpmpc.backends import available_backends, make_backend
from qpmpc.build import Form
from qpmpc.examples import building_problem
from qpmpc.options import SolverOptions
from qpmpc.problem import MPCProblem, StepData
from qpmpc.solver import MPCSolver

__all__ = ["SIZES", "machine", "run_size", "table"]

SIZES = {"S1": (1, 2, 10), "S2": (5, 13, 10), "S3": (5, 13, 96)}

#: OSQP settings chosen by the study in benchmarks/RESULTS.md
OSQP_TUNED = {"check_termination": 5}


@dataclass
class Row:
    size: str
    name: str
    total_ms: list[float]
    solve_ms: list[float]
    iters: list[int]
    gaps: list[float]
    failures: int

    def stats(self) -> dict[str, float]:
        t = np.asarray(self.total_ms)
        s = np.asarray(self.solve_ms)
        g = np.asarray(self.gaps) if self.gaps else np.asarray([np.nan])
        return {
            "median": float(np.median(t)),
            "p90": float(np.percentile(t, 90)),
            "solve_median": float(np.median(s)),
            "solve_p90": float(np.percentile(s, 90)),
            "iters": float(np.median(self.iters)) if self.iters else float("nan"),
            "gap_median": float(np.nanmedian(g)),
            "gap_max": float(np.nanmax(g)),
            "failures": self.failures,
        }


def sequence(size: str, steps: int, seed: int = 0) -> tuple[MPCProblem, list[StepData]]:
    """Return the closed-loop sequence of step data for one size (policy: Clarabel at 1e-9)."""
    ny, nu, N = SIZES[size]
    sc = building_problem(ny, nu, N, seed=seed)
    policy = MPCSolver(sc.problem, "clarabel", options=SolverOptions(eps_abs=1e-9, eps_rel=1e-9))
    return sc.problem, [d for d, _ in sc.closed_loop(steps, lambda d: policy.solve(d).u[0])]


def _record(row: Row, total_s: float, solve_s: float, iterations: int, has_solution: bool, objective: float,
            ref: float | None) -> None:
    """Append one step's timings; the gap to the reference when there is one."""
    row.total_ms.append(total_s * 1e3)
    row.solve_ms.append(solve_s * 1e3)
    row.iters.append(iterations)
    if not has_solution:
        row.failures += 1
    elif ref is not None:
        row.gaps.append(abs(objective - ref) / max(1.0, abs(ref)))


def _run_mpc(size: str, name: str, make: Callable[[], MPCSolver], seq: Sequence[StepData], ref: Sequence[float]) -> Row:
    """Run a persistent MPCSolver through the closed-loop sequence (setup on the first step, untimed)."""
    solver = make()
    solver.solve(seq[0])
    row = Row(size, name, [], [], [], [], 0)
    for data, r in zip(seq, ref):
        t0 = time.perf_counter()
        sol = solver.solve(data)
        _record(
            row, time.perf_counter() - t0, sol.solve_time_s, sol.iterations, sol.status.has_solution, sol.objective, r
        )
    return row


def _run_resetup(size: str, name: str, pb: MPCProblem, backend: str, options: SolverOptions,
                 seq: Sequence[StepData], ref: Sequence[float]) -> Row:
    """Set up a new solver for every step (the builder is shared: only the solver is rebuilt)."""
    base = MPCSolver(pb, backend, options=options)
    row = Row(size, name, [], [], [], [], 0)
    for data, r in zip(seq, ref):
        t0 = time.perf_counter()
        b = make_backend(backend, options)
        b.setup(base.builder.build(data))
        ts = time.perf_counter()
        res = b.solve()
        t1 = time.perf_counter()
        _record(row, t1 - t0, t1 - ts, res.iterations, res.status.has_solution, res.objective, r)
    return row


def _run_cvxpy(size: str, name: str, pb: MPCProblem, solver: str, options: SolverOptions,
               seq: Sequence[StepData], ref: Sequence[float]) -> Row:
    """Cvxpy with Parameters (compiled once, on the first step)."""
    from qpmpc.reference import CvxpyReference

    cv = CvxpyReference(pb, solver, options)
    cv.solve(seq[0])
    row = Row(size, name, [], [], [], [], 0)
    for data, r in zip(seq, ref):
        t0 = time.perf_counter()
        sol = cv.solve(data)
        total = time.perf_counter() - t0
        stats = cv._prob.solver_stats  # noqa: SLF001 - the solver's own time
        _record(
            row, total, stats.solve_time or sol.solve_time_s, sol.iterations, sol.status.has_solution, sol.objective, r
        )
    return row


def osqp_options(eps: float, tuned: bool = True) -> SolverOptions:
    return SolverOptions(eps_abs=eps, eps_rel=eps, max_iter=4000, backend_options=OSQP_TUNED if tuned else {})


def run_size(size: str, steps: int, *, quick: bool = False, eps: float = 1e-4, progress: bool = True) -> list[Row]:
    """Every configuration on one size."""
    pb, seq = sequence(size, steps)
    from qpmpc.reference import CvxpyReference

    refsolver = CvxpyReference(pb, "CLARABEL", SolverOptions(eps_abs=1e-9, eps_rel=1e-9))
    ref = [refsolver.solve(d).objective for d in seq]
    ipm = SolverOptions(eps_abs=1e-8, eps_rel=1e-8)
    oo = osqp_options(eps)
    op = SolverOptions(eps_abs=1e-3, eps_rel=1e-3, max_iter=4000, backend_options={**OSQP_TUNED, "polishing": True})
    backends = available_backends()
    plan: list[tuple[str, Callable[[], Row]]] = [
        (
            "qpmpc osqp (tuned)",
            lambda: _run_mpc(size, "qpmpc osqp (tuned)", lambda: MPCSolver(pb, "osqp", options=oo), seq, ref),
        ),
        ("cvxpy + OSQP", lambda: _run_cvxpy(size, "cvxpy + OSQP", pb, "OSQP", oo, seq, ref)),
    ]
    if not quick:
        plan += [
            (
                "qpmpc osqp (defaults)",
                lambda: _run_mpc(
                    size,
                    "qpmpc osqp (defaults)",
                    lambda: MPCSolver(pb, "osqp", options=osqp_options(eps, False), warm_start="previous"),
                    seq,
                    ref,
                ),
            ),
            (
                "qpmpc osqp condensed",
                lambda: _run_mpc(
                    size, "qpmpc osqp condensed", lambda: MPCSolver(pb, "osqp", options=oo, form="condensed"), seq, ref
                ),
            ),
            (
                "qpmpc osqp polished eps 1e-3",
                lambda: _run_mpc(
                    size, "qpmpc osqp polished eps 1e-3", lambda: MPCSolver(pb, "osqp", options=op), seq, ref
                ),
            ),
            (
                "qpmpc clarabel",
                lambda: _run_mpc(size, "qpmpc clarabel", lambda: MPCSolver(pb, "clarabel", options=ipm), seq, ref),
            ),
            ("qpmpc piqp", lambda: _run_mpc(size, "qpmpc piqp", lambda: MPCSolver(pb, "piqp", options=ipm), seq, ref)),
            (
                "qpmpc piqp multistage",
                lambda: _run_mpc(
                    size,
                    "qpmpc piqp multistage",
                    lambda: MPCSolver(
                        pb,
                        "piqp",
                        options=dataclasses.replace(ipm, backend_options={"kkt_solver": "sparse_multistage"}),
                    ),
                    seq,
                    ref,
                ),
            ),
            (
                "qpmpc piqp condensed",
                lambda: _run_mpc(
                    size, "qpmpc piqp condensed", lambda: MPCSolver(pb, "piqp", options=ipm, form="condensed"), seq, ref
                ),
            ),
            (
                "qpmpc daqp condensed",
                lambda: _run_mpc(
                    size, "qpmpc daqp condensed", lambda: MPCSolver(pb, "daqp", form="condensed"), seq, ref
                ),
            ),
            ("cvxpy + Clarabel", lambda: _run_cvxpy(size, "cvxpy + Clarabel", pb, "CLARABEL", ipm, seq, ref)),
            ("cvxpy + PIQP", lambda: _run_cvxpy(size, "cvxpy + PIQP", pb, "PIQP", ipm, seq, ref)),
            ("cvxpy + DAQP", lambda: _run_cvxpy(size, "cvxpy + DAQP", pb, "DAQP", SolverOptions(), seq, ref)),
            ("re-setup osqp", lambda: _run_resetup(size, "re-setup osqp", pb, "osqp", oo, seq, ref)),
            ("re-setup clarabel", lambda: _run_resetup(size, "re-setup clarabel", pb, "clarabel", ipm, seq, ref)),
            ("re-setup piqp", lambda: _run_resetup(size, "re-setup piqp", pb, "piqp", ipm, seq, ref)),
        ]
        for name in ("osqp", "clarabel", "piqp", "proxqp", "daqp"):
            key = f"qpsolvers:{name}"
            if key not in backends or (name == "proxqp" and size == "S3"):
                continue  # proxqp through qpsolvers takes seconds per S3 step (see RESULTS.md)
            opts = oo if name == "osqp" else ipm
            form: Form = "condensed" if name == "daqp" else "sparse"
            label = f"qpsolvers {name}" + (" condensed" if form == "condensed" else "")
            def job(key: str = key, opts: SolverOptions = opts, form: Form = form, label: str = label) -> Row:
                return _run_mpc(size, label, lambda: MPCSolver(pb, key, options=opts, form=form), seq, ref)

            plan.append((label, job))
    import cvxpy

    installed = set(cvxpy.installed_solvers())
    plan = [
        (label, fn)
        for label, fn in plan
        if not label.startswith("cvxpy + ") or label[8:].split()[0].upper() in installed
    ]
    if size == "S3":  # dense forms (condensed QPs, DAQP) of a 1248-input horizon take seconds per step
        plan = [(label, fn) for label, fn in plan if "condensed" not in label and "daqp" not in label.lower()]
    rows = []
    for label, fn in plan:
        t0 = time.perf_counter()
        rows.append(fn())
        if progress:
            st = rows[-1].stats()
            print(
                f"  {size} {label:28s} median {st['median']:8.3f} ms  p90 {st['p90']:8.3f} ms  "
                f"gap {st['gap_max']:.1e}  "
                f"({time.perf_counter() - t0:.1f} s)",
                file=sys.stderr,
            )
    return rows


def machine() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        model = next(
            (ln.split(":", 1)[1].strip() for ln in out.splitlines() if ln.startswith("Model name")),
            platform.processor(),
        )
    except OSError:
        model = platform.processor()
    import os

    return f"{model}, {os.cpu_count()} cores, Python {platform.python_version()}"


def table(rows: Sequence[Row]) -> str:
    lines = [
        "| size | configuration | update+solve median (ms) | p90 (ms) | solve median (ms) | solve p90 (ms) | iters "
        "| rel. gap median | rel. gap max | failures |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        s = r.stats()
        lines.append(
            f"| {r.size} | {r.name} | {s['median']:.3f} | {s['p90']:.3f} | {s['solve_median']:.3f} "
            f"| {s['solve_p90']:.3f} | "
            f"{s['iters']:.0f} | {s['gap_median']:.1e} | {s['gap_max']:.1e} | {s['failures']} |"
        )
    return "\n".join(lines)
