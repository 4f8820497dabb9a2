"""Benchmark of the surrogates package: data generation, training, linearisation.

Prints its tables; ``--output FILE`` writes them (``FILE.csv``: the table of one ``--section``,
which ``benchmarks/render.py`` renders into ``benchmarks/RESULTS_surrogates.md``). Sections:

1. Data generation throughput per case: emulator steps per second (warmups included) with one
   worker and with every core (process pool), trajectories one by one through the emulator and,
   where the embedded physics has one, in lockstep batches; the extrapolated time of the
   paper-size dataset.
2. Training time per epoch of the paper-size models (Linear 1x, MLP 4x256, LSTM 256) on the
   paper-size number of windows (one-step and 40-step rollout losses), measured on a few batches.
3. Linearisation for a 10-step horizon per model and case: LTV-ARX (``vmap(jacrev)``) and the
   prediction matrix ``G`` (``jacrev``/``jacfwd`` of the rollout), float64, median and p90.

Run (the project's convention on the shared 2-core machine)::

    taskset -c 0 .venv/bin/python benchmarks/bench_surrogates.py            # timings on core 0
    .venv/bin/python benchmarks/bench_surrogates.py --section generation    # uses every core
    taskset -c 0 .venv/bin/python benchmarks/bench_surrogates.py --section training --batches 3 \
        --output benchmarks/results/training_epoch.csv

Sizes are fixed; seeds are fixed; untrained (seeded) weights are used for timings, which do not
depend on the weight values.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from render import parse_markdown, write_table  # benchmarks/render.py, beside this script

from surrogates import GenerationConfig, Normalizer, SurrogateConfig, generate_dataset
from surrogates.linearize import ltv_arx, prediction_matrix, prediction_matrix_from_ltv
from surrogates.models import PhysicalModel, build_network
from surrogates.training import Windows, _loss

PAPER = {"bestest_air": (120, 500), "multizone_office_simple_air": (600, 1000)}


def _sizes(case: str) -> tuple[int, int, int]:
    from cases.specs import get_spec

    s = get_spec(case)
    return len(s.outputs), len(s.control_inputs), len(s.disturbances)


def _stats(ts: list[float]) -> tuple[float, float]:
    a = np.array(ts) * 1e3
    return float(np.median(a)), float(np.percentile(a, 90))


def machine_line() -> str:
    a = torch.randn(512, 512, dtype=torch.float64)
    b = torch.randn(512, 512, dtype=torch.float64)
    a @ b
    t = time.perf_counter()
    for _ in range(10):
        a @ b
    gf = 10 * 2 * 512**3 / (time.perf_counter() - t) / 1e9
    load = os.getloadavg()
    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__} "
            f"({torch.get_num_threads()} threads), float64 512x512 matmul {gf:.1f} GFLOP/s, "
            f"load average {load[0]:.2f} at start")


def bench_generation(cases: list[str], steps: int, trajectories: int, batch_trajectories: int) -> list[str]:
    """Rows of the generation table: trajectories one by one through the emulator interface
    (``batch_size=1``) and, for a case whose embedded physics has a lockstep batch, batches of
    ``batch_trajectories / workers`` trajectories per task (``generate_dataset``'s default split)."""
    from cases.emulators import available_emulators
    from surrogates.data import _batch_simulator

    rows = ["| case | path | workers | trajectories x steps | wall (s) | emulator steps/s | "
            "paper-size dataset (extrapolated) |", "|---|---|---|---|---|---|---|"]
    for case in cases:
        if case not in available_emulators():
            rows.append(f"| {case} | - | - | - | - | emulator not available | - |")
            continue
        modes = [("one by one", trajectories, 1)]
        probe = GenerationConfig(case, n_steps=steps, step_s=900.0, warmup_s=86400.0)
        if _batch_simulator(case, probe.resolved()) is not None:
            modes.append(("lockstep batches", batch_trajectories, None))
        for label, n_traj, batch in modes:
            for workers in (1, os.cpu_count() or 1):
                cfg = GenerationConfig(case, n_trajectories=n_traj, n_steps=steps, step_s=900.0, warmup_s=86400.0,
                                       fractions=(0.5, 0.25), seed=0)
                size = batch if batch else -(-n_traj // workers)
                with tempfile.TemporaryDirectory() as tmp:
                    t = time.perf_counter()
                    generate_dataset(cfg, tmp, max_workers=workers, progress=False, batch_size=size)
                    wall = time.perf_counter() - t
                rate = n_traj * steps / wall
                K, T = PAPER[case]
                what = label if batch else f"{label} of {size}"
                rows.append(f"| {case} | {what} | {workers} | {n_traj} x {steps} | {wall:.1f} | {rate:.0f} | "
                            f"{K * T / rate / 60:.1f} min ({K} x {T}, 1-day warmups) |")
    return rows


def _model(kind: str, lags: tuple[int, int, int], sizes: tuple[int, int, int], dtype: torch.dtype) -> PhysicalModel:
    ny, nu, nd = sizes
    norm = Normalizer(np.zeros(ny), np.ones(ny), np.zeros(nu), np.ones(nu), np.zeros(nd), np.ones(nd))
    m = PhysicalModel(build_network(SurrogateConfig(kind, lags=lags), ny, nu, nd), norm).to(dtype)
    m.set_normalizer(norm)
    return m


def bench_training(cases: list[str], batches: int) -> list[str]:
    rows = [
        "| case | model | lags | loss horizon | windows/epoch (paper size) | ms/batch (256) | s/epoch "
        "| 1000 epochs (h) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for case in cases:
        sizes = _sizes(case)
        K, T = PAPER[case]
        n_train = int(round(K * 5 / 6))
        for kind, lags in (("linear", (1, 5, 5)), ("mlp", (1, 5, 5)), ("lstm", (1, 5, 5))):
            for H in (1, 40):
                m = _model(kind, lags, sizes, torch.float32)
                g = torch.Generator().manual_seed(0)
                ny, nu, nd = sizes
                Kb = 8
                w = Windows(torch.randn(Kb, T + 1, ny, generator=g), torch.randn(Kb, T, nu, generator=g),
                            torch.randn(Kb, T, nd, generator=g), torch.zeros(0, dtype=torch.long),
                            torch.zeros(0, dtype=torch.long), lags, H)
                opt = torch.optim.Adam(m.parameters(), lr=1e-3)
                n_windows = n_train * (T - max(lags) + 1 - H + 1)
                ts = []
                for b in range(batches + 2):
                    k = torch.randint(0, Kb, (256,), generator=g)
                    t0 = torch.randint(max(lags) - 1, T - H + 1, (256,), generator=g)
                    wb = Windows(w.y, w.u, w.d, k, t0, lags, H)
                    t = time.perf_counter()
                    loss = _loss(m, wb.gather())
                    opt.zero_grad()
                    loss.backward()
                    opt.step()
                    if b >= 2:
                        ts.append(time.perf_counter() - t)
                ms = float(np.median(ts)) * 1e3
                per_epoch = ms / 1e3 * n_windows / 256
                rows.append(
                    f"| {case} | {kind} | {lags} | {H} | {n_windows} | {ms:.1f} | {per_epoch:.0f} "
                    f"| {per_epoch * 1000 / 3600:.1f} |"
                )
    return rows


def bench_linearization(cases: list[str], reps: int, N: int = 10) -> list[str]:
    rows = ["| case | model | lags | method | median (ms) | p90 (ms) |", "|---|---|---|---|---|---|"]
    rng = np.random.default_rng(0)
    for case in cases:
        sizes = _sizes(case)
        ny, nu, nd = sizes
        for kind, lags in (("linear", (1, 5, 5)), ("mlp", (1, 5, 5)), ("lstm", (1, 5, 5))):
            models = {}
            for label, dt in (("float64", torch.float64), ("float32", torch.float32)):
                mm = _model(kind, lags, sizes, dt).eval()
                for prm in mm.parameters():
                    prm.requires_grad_(False)
                models[label] = mm
            m64, m32 = models["float64"], models["float32"]
            p, q, r = lags
            args = (rng.normal(size=(p, ny)), rng.normal(size=(q - 1, nu)), rng.normal(size=(r - 1, nd)),
                    rng.uniform(size=(N, nu)), rng.normal(size=(N, nd)))
            methods = {}
            if kind != "lstm":
                methods["LTV-ARX vmap(jacrev), float64"] = lambda: ltv_arx(m64, *args)  # noqa: B023
                methods["LTV-ARX vmap(jacrev), float32"] = lambda: ltv_arx(m32, *args)  # noqa: B023
                methods["G = LTV-ARX + chain (mode 'ltv'), float64"] = lambda: prediction_matrix_from_ltv(
                    ltv_arx(m64, *args)  # noqa: B023
                )
            methods["G jacrev of rollout, float64"] = lambda: prediction_matrix(m64, *args, mode="rev")  # noqa: B023
            methods["G jacfwd of rollout, float64"] = lambda: prediction_matrix(m64, *args, mode="fwd")  # noqa: B023
            if kind == "lstm":
                methods["G jacrev of rollout, float32"] = lambda: prediction_matrix(m32, *args, mode="rev")  # noqa: B023
                methods["G jacfwd of rollout, float32"] = lambda: prediction_matrix(m32, *args, mode="fwd")  # noqa: B023
            for name, f in methods.items():
                for _ in range(3):
                    f()
                ts = []
                for _ in range(reps):
                    t = time.perf_counter()
                    f()
                    ts.append(time.perf_counter() - t)
                med, p90 = _stats(ts)
                rows.append(f"| {case} | {kind} | {lags} | {name} | {med:.2f} | {p90:.2f} |")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--section", choices=("all", "generation", "training", "linearization"), default="all")
    ap.add_argument("--cases", nargs="+", default=list(PAPER))
    ap.add_argument("--gen-steps", type=int, default=200)
    ap.add_argument("--gen-trajectories", type=int, default=4, help="trajectories of the one-by-one rows")
    ap.add_argument("--gen-batch-trajectories", type=int, default=64, help="trajectories of the lockstep-batch rows")
    ap.add_argument("--batches", type=int, default=10)
    ap.add_argument("--reps", type=int, default=50)
    ap.add_argument("--threads", type=int, default=1, help="torch threads for training/linearisation timings")
    ap.add_argument("--output", default=None, metavar="FILE",
                    help="write the result: FILE.csv the table of one --section, another suffix all tables as Markdown")
    a = ap.parse_args()
    if a.output and a.output.endswith(".csv") and a.section == "all":
        ap.error(f"--output: a .csv file holds one table, so expected --section generation, training or "
                 f"linearization, got --section all with --output {a.output}")
    torch.set_num_threads(a.threads)
    tables: list[list[str]] = []
    out = [f"Machine: {machine_line()}", ""]
    if a.section in ("all", "generation"):
        tables.append(bench_generation(a.cases, a.gen_steps, a.gen_trajectories, a.gen_batch_trajectories))
        out += ["### Data generation (step 900 s, 1-day warmup per trajectory)", "", *tables[-1], ""]
    if a.section in ("all", "training"):
        tables.append(bench_training(a.cases, a.batches))
        out += ["### Training time per epoch (Adam, batch 256, float32, paper-size models and windows)", "",
                *tables[-1], ""]
    if a.section in ("all", "linearization"):
        tables.append(bench_linearization(a.cases, a.reps))
        out += ["### Linearisation, horizon N = 10 (includes the rollout; results returned as float64 numpy)", "",
                *tables[-1], ""]
    text = "\n".join(out)
    print(text)
    if a.output and a.output.endswith(".csv"):
        write_table(a.output, *parse_markdown("\n".join(tables[0])))
    elif a.output:
        Path(a.output).write_text(text + "\n", encoding="utf-8")

if __name__ == "__main__":
    main()
