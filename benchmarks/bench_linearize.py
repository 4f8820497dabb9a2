"""Timing of ``SurrogatePredictor.linearize`` / ``rollout`` / ``rollout_vjp``, MLP and LSTM surrogates, N = 10.

Bestest (ny=4, nu=2, nd=8) and multizone (ny=13, nu=12, nd=24) sizes (others with ``--size``), lags
(1, 5, 5) (others with ``--lags``), MLP 4 x 256
tanh and LSTM (encoder 2 x 256, LSTM 256, decoder 2 x 256) trained for one epoch on random
trajectories (the timings do not depend on the weights).

MLP: ``linearize`` (the LTV-ARX model) with the numpy analytic Jacobian (``derivatives="numpy"``, the
default; float64 and float32) and with torch ``vmap(jacrev)`` (``derivatives="torch"``, the earlier
path). LSTM: ``linearize`` (``G`` and ``Ȳ``) in numpy (the default; float64 and float32) and with
torch ``jacrev``/``jacfwd`` of the rollout (``derivatives="torch"``), the rollout in numpy and in
torch. Both: ``rollout_vjp`` in numpy and with torch autograd. "Cold": inputs that differ from the previous
call's, so the kept forward pass
cannot be reused; "SQP": as ``SQPSolver`` calls it (a rollout, then the linearisation at the same plan).

Prints markdown tables: the timings (wall-clock median and p90, and process-CPU-time median, of
``--reps`` calls after warm-up, the calls of one size and kind timed round-robin) and the accuracy
(max deviation relative to each block's largest entry: numpy float64 against torch float64, and
float32 against float64). Run pinned to one core::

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
    ensemble,
)
from surrogates.planning_arx import BlockDiagonal

SIZES = {"bestest": (4, 2, 8), "multizone": (13, 12, 24)}


def _surrogate(ny: int, nu: int, nd: int, lags: tuple[int, int, int], kind: str = "mlp", seed: int = 0) -> Surrogate:
    rng = np.random.default_rng(0)
    K, T = 3, 30
    ds = TrajectoryDataset(rng.normal(size=(K, T + 1, ny)), rng.normal(size=(K, T, nu)), rng.normal(size=(K, T, nd)),
                           np.arange(T + 1)[None].repeat(K, 0) * 900.0, ("train", "val", "test"),
                           tuple(f"y{i}" for i in range(ny)), tuple(f"u{i}" for i in range(nu)),
                           tuple(f"d{i}" for i in range(nd)))
    cfg = SurrogateConfig(kind, lags=lags, hidden=256, layers=4, enc_layers=2, dec_layers=2, lstm_hidden=256,
                          predict_delta=True, seed=seed)
    return Surrogate(cfg).fit(ds, TrainConfig(epochs=1, progress=False))


def _gemm_rate(dtype: type) -> float:
    """GFLOP/s of the products the backward passes are made of (median of 50), for context."""
    rng = np.random.default_rng(0)
    A, W = rng.normal(size=(130, 256)).astype(dtype), rng.normal(size=(256, 256)).astype(dtype)
    ts = []
    for _ in range(60):
        t = time.perf_counter()
        A @ W
        ts.append(time.perf_counter() - t)
    return 2 * 130 * 256 * 256 / float(np.median(ts[10:])) / 1e9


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


def _alternating(args: tuple):  # type: ignore[no-untyped-def, type-arg]
    """Wrap ``f(plan)`` into a call that alternates between two plans (never the previous call's inputs)."""
    plans = [args, (*args[:3], args[3] + 0.1, args[4])]

    def wrap(f):  # type: ignore[no-untyped-def]
        k = [0]

        def call():  # type: ignore[no-untyped-def]
            k[0] ^= 1
            return f(plans[k[0]])
        return call
    return wrap


def _sqp(pr: SurrogatePredictor):  # type: ignore[no-untyped-def]
    """A rollout of a new plan, then the linearisation at it (as ``SQPSolver`` does)."""
    def f(x):  # type: ignore[no-untyped-def]
        pr.rollout(*x)
        return pr.linearize(*x)
    return f


def _calls(s: Surrogate, args: tuple, gy: np.ndarray) -> dict:  # type: ignore[type-arg]
    """The timed MLP calls, each on its own predictor, each alternating between two plans."""
    alternating = _alternating(args)
    def new(der, dt="float64"):
        return SurrogatePredictor(s, dt, derivatives=der)

    r, lt, ln, l32, st, sn, s32, vt, vn = (
        new("numpy"),
        new("torch"),
        new("numpy"),
        new("numpy", "float32"),
        new("torch"),
        new("numpy"),
        new("numpy", "float32"),
        new("torch"),
        new("numpy"),
    )
    out = {
        "rollout, numpy": alternating(lambda x: r.rollout(*x)),
        "linearize, torch vmap(jacrev) (before)": alternating(lambda x: lt.linearize(*x)),
        "linearize, numpy analytic, cold (after)": alternating(lambda x: ln.linearize(*x)),
        "linearize, numpy analytic, float32, cold (after)": alternating(lambda x: l32.linearize(*x)),
        "rollout + linearize at the same plan (SQP), torch (before)": alternating(_sqp(st)),
        "rollout + linearize at the same plan (SQP), numpy (after)": alternating(_sqp(sn)),
        "rollout + linearize at the same plan (SQP), numpy float32 (after)": alternating(_sqp(s32)),
        "rollout_vjp, torch autograd (before)": alternating(lambda x: vt.rollout_vjp(*x, gy)),
        "rollout_vjp, numpy reverse pass, cold (after)": alternating(lambda x: vn.rollout_vjp(*x, gy)),
    }
    if any(isinstance(W, BlockDiagonal) for W, _ in ln._rest):  # an ensemble: its passes with dense hidden layers
        dn = new("numpy")
        dn._rest = [(W.toarray() if isinstance(W, BlockDiagonal) else W, b) for W, b in dn._rest]
        dn._rest_T = [np.ascontiguousarray(W.T) for W, _ in dn._rest]
        out["rollout + linearize at the same plan (SQP), numpy, dense hidden layers (K^2)"] = alternating(_sqp(dn))
    return out


def _lstm_calls(s: Surrogate, args: tuple, gy: np.ndarray) -> dict:  # type: ignore[type-arg]
    """The timed LSTM calls (``G`` and ``Ȳ``), each on its own predictor, each alternating between two plans."""
    alternating = _alternating(args)
    tr = SurrogatePredictor(s)
    module = tr._module

    def torch_rollout(x):  # type: ignore[no-untyped-def]
        with torch.no_grad():
            return module.rollout(*(torch.as_tensor(a) for a in tr._args(*x))).numpy()

    def new(der, dt="float64", mode="auto"):
        return SurrogatePredictor(s, dt, derivatives=der, lstm_mode=mode)

    r, vt, vn = new("numpy"), new("torch"), new("numpy")
    calls = {"rollout, torch (before)": alternating(torch_rollout),
             "rollout, numpy (after)": alternating(lambda x: r.rollout(*x))}
    for dt in ("float64", "float32"):
        for mode in ("rev", "fwd"):
            p = new("torch", dt, mode)
            calls[f"G + Ȳ, torch {'jacrev' if mode == 'rev' else 'jacfwd'}, {dt}, cold (before)"] = \
                alternating(lambda x, p=p: p.linearize(*x))
        p = new("numpy", dt)
        calls[f"G + Ȳ, numpy, {dt}, cold (after)"] = alternating(lambda x, p=p: p.linearize(*x))
    calls["rollout + G at the same plan (SQP), torch float64 (before)"] = alternating(_sqp(new("torch")))
    calls["rollout + G at the same plan (SQP), numpy float64 (after)"] = alternating(_sqp(new("numpy")))
    calls["rollout + G at the same plan (SQP), numpy float32 (after)"] = alternating(_sqp(new("numpy", "float32")))
    calls["rollout_vjp, torch autograd (before)"] = alternating(lambda x: vt.rollout_vjp(*x, gy))
    calls["rollout_vjp, numpy reverse pass, cold (after)"] = alternating(lambda x: vn.rollout_vjp(*x, gy))
    return calls


def _accuracy(s: Surrogate, args: tuple, gy: np.ndarray) -> dict[str, dict[str, float]]:  # type: ignore[type-arg]
    """Max deviation relative to each block's largest entry: numpy float64 vs torch float64, float32 vs float64."""
    def rel(a, b):
        return float(np.abs(a - b).max() / np.abs(b).max())

    p64, p32, pt = SurrogatePredictor(s), SurrogatePredictor(s, "float32"), SurrogatePredictor(s, derivatives="torch")
    blocks = "ABCe" if p64.kind != "lstm" else ("G", "psi")
    l64, l32, lt = p64.linearize(*args), p32.linearize(*args), pt.linearize(*args)
    y64 = p64.rollout(*args)
    with torch.no_grad():
        yt = pt._module.rollout(*(torch.as_tensor(a) for a in pt._args(*args))).numpy()
    out = {"numpy float64 vs torch float64": {b: rel(getattr(l64, b), getattr(lt, b)) for b in blocks},
           "numpy float32 vs numpy float64": {b: rel(getattr(l32, b), getattr(l64, b)) for b in blocks}}
    out["numpy float64 vs torch float64"]["Y"] = rel(y64, yt)
    out["numpy float32 vs numpy float64"]["Y"] = rel(p32.rollout(*args), y64)
    out["numpy float64 vs torch float64"]["VJP"] = rel(p64.rollout_vjp(*args, gy), pt.rollout_vjp(*args, gy))
    out["numpy float32 vs numpy float64"]["VJP"] = rel(p32.rollout_vjp(*args, gy), p64.rollout_vjp(*args, gy))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reps", type=int, default=200)
    ap.add_argument("--N", type=int, default=10)
    ap.add_argument("--kinds", default="mlp,lstm", help="comma-separated: mlp, lstm")
    ap.add_argument("--lags", default="1,5,5", help="M_x,M_u,M_d of every model (default 1,5,5)")
    ap.add_argument("--size", action="append", default=None, metavar="NAME=NY,NU,ND",
                    help="a problem size to time instead of the defaults (repeatable), e.g. bestest=4,2,13")
    ap.add_argument("--ensemble", type=int, default=1, metavar="K",
                    help="time MLP ensembles of K members (surrogates.ensemble: one 4 x 256K block-diagonal MLP)")
    a = ap.parse_args()
    if a.ensemble < 1:
        raise SystemExit(f"--ensemble: expected an integer >= 1, received {a.ensemble}")
    try:
        lags = tuple(int(v) for v in a.lags.split(","))
        if len(lags) != 3 or min(lags) < 1:
            raise ValueError
    except ValueError:
        raise SystemExit(f"--lags: expected three positive integers M_x,M_u,M_d, received {a.lags!r}") from None
    sizes = dict(SIZES)
    if a.size:
        sizes = {}
        for item in a.size:
            name, _, dims = item.partition("=")
            try:
                ny, nu, nd = (int(v) for v in dims.split(","))
                if not name or min(ny, nu, nd) < 1:
                    raise ValueError
            except ValueError:
                raise SystemExit(f"--size: expected NAME=NY,NU,ND with positive integers, received {item!r}") from None
            sizes[name] = (ny, nu, nd)
    kinds = [k for k in a.kinds.split(",") if k]
    bad = [k for k in kinds if k not in ("mlp", "lstm")]
    if bad or not kinds:
        raise SystemExit(f"--kinds: expected a comma-separated subset of mlp,lstm, received {a.kinds!r}")
    torch.set_num_threads(1)
    p, q, r = lags
    print(
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__} (1 thread), "
        f"numpy {np.__version__}, load average {os.getloadavg()[0]:.2f} at start; "
        f"N = {a.N}, {a.reps} calls each; lags {lags}; "
        f"numpy GEMM (130 x 256) @ (256 x 256): {_gemm_rate(np.float64):.1f} GFLOP/s float64, "
        f"{_gemm_rate(np.float32):.1f} GFLOP/s float32"
    )
    print()
    print("| size | model | call | median (ms) | p90 (ms) | CPU median (ms) |")
    print("|---|---|---|---|---|---|")
    acc = []
    for kind in kinds:
        for name, (ny, nu, nd) in sizes.items():
            if kind == "mlp" and a.ensemble > 1:
                s = ensemble([_surrogate(ny, nu, nd, lags, kind, seed=k) for k in range(a.ensemble)])
                label_kind = f"mlp, ensemble of {a.ensemble}"
            else:
                s, label_kind = _surrogate(ny, nu, nd, lags, kind), kind
            rng = np.random.default_rng(1)
            args = (rng.normal(size=(p, ny)), rng.normal(size=(q - 1, nu)), rng.normal(size=(r - 1, nd)),
                    rng.normal(size=(a.N, nu)), rng.normal(size=(a.N, nd)))
            gy = rng.normal(size=(a.N, ny))
            calls = _calls(s, args, gy) if kind == "mlp" else _lstm_calls(s, args, gy)
            for label, (med, p90, cpu) in _time_all(calls, a.reps).items():
                print(
                    f"| {name} (ny={ny}, nu={nu}, nd={nd}) | {label_kind} | {label} | "
                    f"{med:.2f} | {p90:.2f} | {cpu:.2f} |",
                    flush=True,
                )
            acc.append((name, label_kind, _accuracy(s, args, gy)))
    print(f"\nLoad average {os.getloadavg()[0]:.2f} at the end.\n")
    print("| size | model | comparison | max deviation / largest entry, per block |")
    print("|---|---|---|---|")
    for name, kind, res in acc:
        for comp, blocks in res.items():
            print(f"| {name} | {kind} | {comp} | " + ", ".join(f"{b} {v:.1e}" for b, v in blocks.items()) + " |")


if __name__ == "__main__":
    main()
