"""Timing of ``SurrogatePredictor.linearize`` / ``rollout`` / ``rollout_vjp`` for MLP surrogates, horizon N = 10.

Bestest (ny=4, nu=2, nd=8) and multizone (ny=13, nu=12, nd=24) sizes, lags (1, 5, 5), MLP 4 x 256
tanh trained for one epoch on random trajectories (the timings do not depend on the weights).
``linearize`` is timed with the numpy analytic Jacobian (``derivatives="numpy"``, the default) and with
torch ``vmap(jacrev)`` (``derivatives="torch"``, the earlier path), ``rollout_vjp`` likewise: "cold"
(inputs that differ from the previous call's, so the kept forward pass cannot be reused), and as
``SQPSolver`` calls it (a rollout, then the linearisation at the same plan).
Prints a markdown table (wall-clock median and p90, and process-CPU-time median, of ``--reps`` calls
after warm-up, the calls of one size timed round-robin). Run pinned to one core::

    OPENBLAS_NUM_THREADS=1 taskset -c 1 .venv/bin/python benchmarks/bench_linearize.py
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
import torch

from surrogates import (
    Surrogate,
    SurrogateConfig,
    SurrogatePredictor,
    TrainConfig,
    TrajectoryDataset,
)

SIZES = {"bestest": (4, 2, 8), "multizone": (13, 12, 24)}


def _surrogate(ny: int, nu: int, nd: int, lags: tuple[int, int, int]) -> Surrogate:
    rng = np.random.default_rng(0)
    K, T = 3, 30
    ds = TrajectoryDataset(rng.normal(size=(K, T + 1, ny)), rng.normal(size=(K, T, nu)), rng.normal(size=(K, T, nd)),
                           np.arange(T + 1)[None].repeat(K, 0) * 900.0, ("train", "val", "test"),
                           tuple(f"y{i}" for i in range(ny)), tuple(f"u{i}" for i in range(nu)),
                           tuple(f"d{i}" for i in range(nd)))
    cfg = SurrogateConfig("mlp", lags=lags, hidden=256, layers=4, predict_delta=True)
    return Surrogate(cfg).fit(ds, TrainConfig(epochs=1, progress=False))


def _time_all(calls: dict, reps: int) -> dict[str, tuple[float, float, float]]:  # type: ignore[type-arg]
    """Wall-clock median and p90 and process-CPU-time median (ms) of each call.

    Timed round-robin so that a load change hits all calls alike; the CPU time (all threads of the
    process) leaves out the time the call waited while other processes ran on its core.
    """
    for f in calls.values():
        for _ in range(10):
            f()
    ts: dict[str, list[float]] = {k: [] for k in calls}
    cs: dict[str, list[float]] = {k: [] for k in calls}
    for _ in range(reps):
        for k, f in calls.items():
            c = time.process_time()
            t = time.perf_counter()
            f()
            ts[k].append(time.perf_counter() - t)
            cs[k].append(time.process_time() - c)
    out = {}
    for k in calls:
        a = np.array(ts[k]) * 1e3
        out[k] = (float(np.median(a)), float(np.percentile(a, 90)), float(np.median(cs[k])) * 1e3)
    return out


def _calls(s: Surrogate, args: tuple, gy: np.ndarray) -> dict:  # type: ignore[type-arg]
    """The timed calls, each on its own predictor, each alternating between two plans.

    A call never meets the inputs of its predictor's previous call, so no forward pass is reused
    ("cold"); the SQP rows roll out a new plan, then linearise at it (as ``SQPSolver`` does).
    """
    plans = [args, (*args[:3], args[3] + 0.1, args[4])]

    def alternating(f):  # type: ignore[no-untyped-def]
        k = [0]

        def call():  # type: ignore[no-untyped-def]
            k[0] ^= 1
            return f(plans[k[0]])
        return call

    def sqp(pr: SurrogatePredictor):  # type: ignore[no-untyped-def]
        def f(x):  # type: ignore[no-untyped-def]
            pr.rollout(*x)
            return pr.linearize(*x)
        return f

    new = lambda der: SurrogatePredictor(s, derivatives=der)
    r, lt, ln, st, sn, vt, vn = (new(der) for der in ("numpy", "torch", "numpy", "torch", "numpy", "torch", "numpy"))
    return {
        "rollout": alternating(lambda x: r.rollout(*x)),
        "linearize, torch vmap(jacrev) (before)": alternating(lambda x: lt.linearize(*x)),
        "linearize, numpy analytic, cold (after)": alternating(lambda x: ln.linearize(*x)),
        "rollout + linearize at the same plan (SQP), torch (before)": alternating(sqp(st)),
        "rollout + linearize at the same plan (SQP), numpy (after)": alternating(sqp(sn)),
        "rollout_vjp, torch autograd (before)": alternating(lambda x: vt.rollout_vjp(*x, gy)),
        "rollout_vjp, numpy reverse pass, cold (after)": alternating(lambda x: vn.rollout_vjp(*x, gy)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reps", type=int, default=200)
    ap.add_argument("--N", type=int, default=10)
    a = ap.parse_args()
    torch.set_num_threads(1)
    lags = (1, 5, 5)
    p, q, r = lags
    print(f"Machine: {platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__} (1 thread), "
          f"numpy {np.__version__}, load average {os.getloadavg()[0]:.2f} at start; N = {a.N}, {a.reps} calls each")
    print()
    print("| size | call | median (ms) | p90 (ms) | CPU median (ms) |")
    print("|---|---|---|---|---|")
    for name, (ny, nu, nd) in SIZES.items():
        s = _surrogate(ny, nu, nd, lags)
        rng = np.random.default_rng(1)
        args = (rng.normal(size=(p, ny)), rng.normal(size=(q - 1, nu)), rng.normal(size=(r - 1, nd)),
                rng.normal(size=(a.N, nu)), rng.normal(size=(a.N, nd)))
        gy = rng.normal(size=(a.N, ny))
        calls = _calls(s, args, gy)
        for label, (med, p90, cpu) in _time_all(calls, a.reps).items():
            print(f"| {name} (ny={ny}, nu={nu}, nd={nd}) | {label} | {med:.2f} | {p90:.2f} | {cpu:.2f} |")


if __name__ == "__main__":
    main()
