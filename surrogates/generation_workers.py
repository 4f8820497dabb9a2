"""Generation workers: one trajectory per task through the emulator interface, or many in lockstep.

:func:`generate_trajectory` runs one trajectory on a fresh emulator of a picklable factory
(:class:`EmbeddedFactory`, :class:`ServiceFactory`); :func:`generate_batch` runs many together on
the lockstep batch simulator of an embedded case, with the same results. Both return plain arrays;
:func:`surrogates.data.generate_dataset` schedules them and assembles the dataset.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from surrogates.errors import SurrogateError
from surrogates.forecasts import _forecast_arrays, _forecast_names

__all__ = ["EmbeddedFactory", "ServiceFactory", "generate_batch", "generate_trajectory"]


@dataclass(frozen=True)
class EmbeddedFactory:
    """Picklable factory of an embedded emulator (``cases.emulators.make_emulator(case)``)."""

    case: str

    def __call__(self) -> Any:
        from cases.emulators import make_emulator

        return make_emulator(self.case)


@dataclass(frozen=True)
class ServiceFactory:
    """Picklable factory of a fresh test on a BOPTEST web service (one test id per trajectory).

    Each call selects ``case`` on the service at ``base_url`` through
    :class:`cases.client.BoptestClient`; :func:`generate_trajectory` stops the test when done.
    Use it with a ``ThreadPoolExecutor`` whose workers are the concurrent test ids.
    """

    base_url: str
    case: str
    timeout_s: float = 300.0

    def __call__(self) -> Any:
        from cases.client import BoptestClient

        return BoptestClient(self.base_url, testcase=self.case, timeout_s=self.timeout_s)


def generate_trajectory(
    factory: Callable[[], Any],
    config: Mapping[str, Any],
    index: int,
    start_s: float,
) -> dict[str, NDArray[np.float64]]:
    """Run one trajectory on a fresh emulator from ``factory``; returns its arrays.

    ``config`` is :meth:`GenerationConfig.resolved`. Runs anywhere (process, thread, Dask
    worker): the emulator is created, used and stopped inside this call.
    """
    T, step = int(config["n_steps"]), float(config["step_s"])
    ins, outs = list(config["inputs"]), list(config["outputs"])
    dists, extra = list(config["disturbances"]), list(config["extra_points"])
    points = _forecast_names(dists + extra)
    values = _random_inputs(config, index)
    fixed = _fixed_command(config)
    emu = factory()
    try:
        emu.set_step(step)
        state = emu.initialize(float(start_s), float(config["warmup_s"]))
        fc = emu.get_forecast(points, T * step, step) if points else {"time": []}
        y = np.empty((T + 1, len(outs)))
        times = np.empty(T + 1)
        y[0] = [state[n] for n in outs]
        times[0] = state["time"]
        u = np.empty((T, len(ins)))
        for t in range(T):
            cmd: dict[str, float] = dict(fixed)
            for j, n in enumerate(ins):
                cmd[n] = float(values[t, j])
                cmd[n[:-2] + "_activate"] = 1.0
            state = emu.advance(cmd)
            u[t] = [state.get(n, cmd[n]) for n in ins]
            y[t + 1] = [state[n] for n in outs]
            times[t + 1] = state["time"]
        d, e = _forecast_arrays(fc, dists, extra, times[:-1])
    finally:
        stop = getattr(emu, "stop", None)
        if callable(stop):
            try:
                stop()
            except Exception:  # noqa: BLE001, S110 - stopping is best effort; the data are already read
                pass
    return {"y": y, "u": u, "d": d, "extra": e, "time_s": times,
            "index": np.array(index), "start_s": np.array(start_s)}


def _fixed_command(config: Mapping[str, Any]) -> dict[str, float]:
    """``/advance`` keys of the constant overrides ``config["fixed_inputs"]`` (value and activate)."""
    out: dict[str, float] = {}
    for n, v in dict(config.get("fixed_inputs", {})).items():
        out[n] = float(v)
        out[n[:-2] + "_activate"] = 1.0
    return out


def _random_inputs(config: Mapping[str, Any], index: int) -> NDArray[np.float64]:
    """Return ``(T, nu)`` input values of trajectory ``index`` (before the emulator's clipping).

    The values are uniform in each input's box, each held for a random number of steps in
    ``hold_steps``, drawn from ``numpy.random.default_rng([seed, index])``.
    """
    rng = np.random.default_rng([int(config["seed"]), int(index)])
    ins = list(config["inputs"])
    lo = np.array([config["bounds"][n][0] for n in ins])
    hi = np.array([config["bounds"][n][1] for n in ins])
    hmin, hmax = config["hold_steps"]
    out = np.empty((int(config["n_steps"]), len(ins)))
    value = rng.uniform(lo, hi)
    left = rng.integers(hmin, hmax + 1, size=len(ins))
    for t in range(out.shape[0]):
        renew = left <= 0
        if renew.any():
            value = np.where(renew, rng.uniform(lo, hi), value)
            left = np.where(renew, rng.integers(hmin, hmax + 1, size=len(ins)), left)
        left = left - 1
        out[t] = value
    return out


def _batch_simulator(case: str, config: Mapping[str, Any]) -> Any | None:
    """Return a lockstep batch simulator of the embedded ``case`` (``physics.batch(boundary)``), or None.

    There is one when its physics has one and every generated signal is one of its output columns.
    """
    from cases.emulators import available_emulators, make_emulator
    from cases.registry import registered_spec

    if case not in available_emulators() or registered_spec(case) is not None:  # a registered case: one by one
        return None
    emu = make_emulator(case)
    make = getattr(emu.physics, "batch", None)
    if not callable(make):
        return None
    sim = make(emu.boundary)
    columns = set(getattr(sim, "columns", ()))
    if not set(config["inputs"]) | set(config["outputs"]) | set(config.get("fixed_inputs", {})) <= columns:
        return None
    return sim


def generate_batch(
    config: Mapping[str, Any],
    indices: Sequence[int],
    starts_s: Sequence[float],
) -> list[dict[str, NDArray[np.float64]]]:
    """Run trajectories ``indices`` together on the lockstep batch simulator of an embedded emulator.

    Returns, per trajectory, exactly what :func:`generate_trajectory` returns with
    :class:`EmbeddedFactory` (same warmup, clipping, inputs, forecasts and sample times).

    ``config`` is :meth:`GenerationConfig.resolved`; raises ``SurrogateError`` when the case
    has no batch simulator for these signals.
    """
    from cases.emulators.base import sample_times

    case = str(config["case"])
    sim = _batch_simulator(case, config)
    if sim is None:
        raise SurrogateError(f"case: {case!r} has no batch simulator for the signals of this config")
    idx = [int(k) for k in indices]
    starts = np.asarray(starts_s, dtype=float)
    if starts.shape != (len(idx),):
        raise SurrogateError(f"starts_s: expected {len(idx)} start times, received shape {starts.shape}")
    warmup = float(config["warmup_s"])
    t_w = np.maximum(starts - warmup, 0.0)
    # one lockstep group per number of warmup samples (equal for every start past the warmup)
    n_warm = [sample_times(float(a), float(b)).size for a, b in zip(t_w, starts)]
    out: dict[int, dict[str, NDArray[np.float64]]] = {}
    for n in sorted(set(n_warm)):
        sel = [i for i, m in enumerate(n_warm) if m == n]
        for i, arrays in zip(sel, _run_group(sim, config, [idx[i] for i in sel], starts[sel], t_w[sel])):
            out[i] = arrays
    return [out[i] for i in range(len(idx))]


def _run_group(sim: Any, config: Mapping[str, Any], indices: list[int], starts: NDArray[np.float64],
               t_w: NDArray[np.float64]) -> list[dict[str, NDArray[np.float64]]]:
    T, step = int(config["n_steps"]), float(config["step_s"])
    ins, outs = list(config["inputs"]), list(config["outputs"])
    dists, extra = list(config["disturbances"]), list(config["extra_points"])
    col = {n: j for j, n in enumerate(sim.columns)}
    c_in = [col[n] for n in ins]
    c_out = [col[n] for n in outs]
    from cases.specs import get_spec

    spec = get_spec(str(config["case"]))
    lo = np.array([spec.inputs[n].minimum for n in ins])
    hi = np.array([spec.inputs[n].maximum for n in ins])
    B = len(indices)
    values = np.stack([_random_inputs(config, k) for k in indices], axis=1)  # (T, B, nu)
    # the emulator's clipping of an out-of-bounds value (base.EmbeddedEmulator._parse_advance)
    values = np.where(values > hi, hi, np.where(values < lo, lo, values))
    last = sim.reset(t_w)
    time_now = t_w.copy()
    if np.any(starts > t_w):
        times, rows = sim.simulate(starts, {})
        last, time_now = rows[-1], times[:, -1].copy()
    y = np.empty((B, T + 1, len(outs)))
    u = np.empty((B, T, len(ins)))
    times_s = np.empty((B, T + 1))
    y[:, 0] = last[:, c_out]
    times_s[:, 0] = time_now
    points = _forecast_names(dists + extra)
    fcs: list[Mapping[str, Any]] = [sim.boundary.forecast(points, float(t), T * step, step) if points else {"time": []}
           for t in time_now]
    fixed = {n: np.full(B, float(v)) for n, v in dict(config.get("fixed_inputs", {})).items()}
    for t in range(T):
        times, rows = sim.simulate(time_now + step, {**fixed, **{n: values[t, :, j] for j, n in enumerate(ins)}})
        last, time_now = rows[-1], times[:, -1].copy()
        u[:, t] = last[:, c_in]
        y[:, t + 1] = last[:, c_out]
        times_s[:, t + 1] = time_now
    result = []
    for b, k in enumerate(indices):
        d, e = _forecast_arrays(fcs[b], dists, extra, times_s[b, :-1])
        result.append({"y": y[b].copy(), "u": u[b].copy(), "d": d, "extra": e, "time_s": times_s[b].copy(),
                       "index": np.array(k), "start_s": np.array(float(starts[b]))})
    return result
