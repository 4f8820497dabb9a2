"""Control-oriented refits: the model refitted on the MPC's own closed-loop data, iterated.

Excitation data (:func:`surrogates.control_data.generate_power_dataset`) cover the fan-coil's
power range evenly, but the closed loop lives in a narrow part of it: the zone held at the edge
of the comfort band, heating or cooling in short bursts after the set-point steps. A model
fitted on excitation alone spends its accuracy where the controller never goes. The refit
(:func:`refit_dataset`) runs the controller built on the current data in closed loop on
**training periods that are not the test windows** (:func:`training_starts`: no overlap with
any BOPTEST scenario's warmup or test of the case, so nothing here sees a scoreboard row),
records each run as trajectories of the same signals as the excitation data (the delivered
power over each step from the applied supply temperature and fan signal and the zone
temperatures at both ends, :meth:`qpmpc.fancoil.FanCoil.step_energy_kw`), appends them to the
data and refits; ``iterations`` times.

How much the refits change the model: ``python benchmarks/refit_errors.py`` prints the zone
temperature's open-loop prediction RMSE at 1, 4 and 16 steps of the default configuration's
model fitted on the excitation data alone and with two closed-loop rounds, on fresh closed-loop
data (other training periods, seed 11) and on the excitation data's validation trajectories.

>>> starts = training_starts("bestest_air", 4, 400 * 900.0, seed=0)  # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from surrogates.dataset import TrajectoryDataset
from surrogates.forecasts import _forecast_arrays, _forecast_names

__all__ = ["closed_loop_dataset", "concatenate", "prediction_errors", "refit_dataset", "scenario_windows",
           "training_starts"]

_WARMUP_S = 7 * 86400.0
_TEST_S = 14 * 86400.0


def scenario_windows(case: str) -> list[tuple[float, float]]:
    """Return ``(start, end)`` (s of the year) of every BOPTEST scenario's warmup + test period of ``case``."""
    from cases.specs import get_spec

    out = []
    for day in get_spec(case).days.values():
        start = float(day) * 86400.0 - _WARMUP_S  # the test's start; its warmup runs the 7 days before
        out.append((start - _WARMUP_S, start + _TEST_S))
    return sorted(out)


def training_starts(case: str, n: int, length_s: float, *, warmup_s: float = 86400.0, seed: int = 0,
                    step_s: float = 900.0) -> NDArray[np.float64]:
    """Return ``n`` start times on the control grid whose runs (warmup included) miss every test window.

    The starts are stratified over the days of the year left free (``numpy.random.default_rng(seed)``),
    so heating, cooling and mid seasons all appear.

    Parameters
    ----------
    case : str
    n : int
        Number of starts.
    length_s : float
        Length of each run after its warmup (s).
    warmup_s : float
        Warmup before each run (s).
    seed : int
    step_s : float
        Control step: starts are multiples of it.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n: expected a positive integer, got {n!r}")
    if not length_s > 0:
        raise ValueError(f"length_s: expected a positive length (s), got {length_s!r}")
    windows = scenario_windows(case)
    lo, hi = warmup_s + 86400.0, 365 * 86400.0 - length_s - 86400.0
    grid = np.arange(np.ceil(lo / step_s) * step_s, hi, step_s)
    ok = np.ones(grid.size, dtype=bool)
    for a, b in windows:
        ok &= (grid + length_s <= a) | (grid - warmup_s >= b)
    free = grid[ok]
    if free.size < n:
        raise ValueError(f"n: only {free.size} start times of {case} miss the test windows, asked for {n}")
    rng = np.random.default_rng(seed)
    edges = np.linspace(0, free.size, n + 1)
    idx = [int(edges[k] + rng.uniform() * (edges[k + 1] - edges[k])) for k in range(n)]
    return np.asarray(free[np.minimum(idx, free.size - 1)])


class _Recording:
    """An emulator that keeps what a closed loop sent and measured (the pieces of one trajectory)."""

    def __init__(self, inner: Any, fan_coil: Any) -> None:
        self._inner, self._fc = inner, fan_coil
        self.states: list[Mapping[str, Any]] = []
        self.signals: list[tuple[float, float]] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)

    def initialize(self, *args: Any, **kwargs: Any) -> Any:
        state = self._inner.initialize(*args, **kwargs)
        self.states = [dict(state)]
        self.signals = []
        return state

    def advance(self, payload: Mapping[str, Any]) -> Any:
        state = self._inner.advance(payload)
        fc = self._fc
        sig = []
        for name in (fc.supply_input, fc.fan_input):
            v = state.get(name)
            if v is None or name[:-2] + "_activate" not in payload:
                v = payload.get(name, np.nan)
            sig.append(float(v) if v is not None else np.nan)
        self.signals.append((sig[0], sig[1]))
        self.states.append(dict(state))
        return state


def closed_loop_dataset(fit_data: TrajectoryDataset, config: Any, starts: Sequence[float] | NDArray[np.float64],
                        n_steps: int, *,
                        electricity_price: str = "dynamic", warmup_s: float = 86400.0,
                        disturbances: Sequence[str] | None = None, progress: bool = False) -> TrajectoryDataset:
    """Run the controller of ``config`` fitted on ``fit_data`` from each of ``starts``; return the trajectories.

    Parameters
    ----------
    fit_data : TrajectoryDataset
        Delivered-power data the controller is built on (``config.closed_loop`` builds it).
    config : qpmpc.loop.defaults.ControlConfig
        Its ``closed_loop`` runs the controller (this package never imports the closed loop's).
    starts : sequence of float
        Start times (s of the year) of the runs, e.g. :func:`training_starts`.
    n_steps : int
        Steps of each run.
    electricity_price : str
        Price scenario the controller plans with.
    warmup_s : float
        Warmup (the case's own controller) before each run.
    disturbances : sequence of str, optional
        Disturbances to record (default ``fit_data``'s).
    progress : bool
        Say on stderr how each run went.

    Returns
    -------
    TrajectoryDataset
        The signals of ``fit_data`` (outputs, the delivered powers as inputs, disturbances), every
        trajectory labelled ``train``.
    """
    from cases.emulators import make_emulator
    from qpmpc.fancoil import FanCoil

    run = getattr(config, "closed_loop", None)
    if not callable(run):
        raise ValueError("config: expected a configuration with closed_loop(dataset, emulator, ...) "
                         f"(qpmpc.loop.defaults.ControlConfig), got {type(config).__name__}")
    outs = tuple(fit_data.output_names)
    dists = tuple(fit_data.disturbance_names if disturbances is None else disturbances)
    Y, U, D, TT = [], [], [], []
    for start in starts:
        fc = FanCoil()  # its signal names: what the recording reads
        emu = _Recording(make_emulator(config.case), fc)
        res = run(fit_data, emu, start_time_s=float(start), warmup_s=warmup_s, steps=int(n_steps),
                  electricity_price=electricity_price)
        states = emu.states
        if len(states) != n_steps + 1:
            raise RuntimeError(f"closed loop from {start} s: expected {n_steps} steps, got {len(states) - 1}")
        y = np.array([[float(s.get(n, np.nan)) for n in outs] for s in states])
        times = np.array([float(s["time"]) for s in states])
        iz = outs.index(fc.zone_output)
        sig = np.asarray(emu.signals)
        q = np.asarray(fc.step_energy_kw(sig[:, 0], sig[:, 1], y[:-1, iz], y[1:, iz]), dtype=np.float64)
        u = np.column_stack([np.maximum(q, 0.0), np.maximum(-q, 0.0)])
        fe = make_emulator(config.case)
        fe.set_step(config.step_s)
        fe.initialize(float(start), float(warmup_s))
        fcst = fe.get_forecast(_forecast_names(dists), n_steps * config.step_s, config.step_s)
        d, _ = _forecast_arrays(fcst, dists, [], times[:-1])
        Y.append(y)
        U.append(u)
        D.append(d)
        TT.append(times)
        if progress:
            print(f"[refit] closed loop from day {start / 86400.0:.2f}: {n_steps} steps, fallbacks {res.fallbacks}",
                  file=sys.stderr)
    meta = {"case": config.case, "step_s": config.step_s, "generation": {
        "kind": "closed loop", "starts": [float(s) for s in starts], "n_steps": int(n_steps),
        "electricity_price": electricity_price, "warmup_s": warmup_s, "config": config.label}}
    return TrajectoryDataset(np.array(Y), np.array(U), np.array(D), np.array(TT), tuple("train" for _ in starts),
                             outs, tuple(fit_data.input_names), dists, metadata=meta)


def concatenate(a: TrajectoryDataset, b: TrajectoryDataset) -> TrajectoryDataset:
    """Return the trajectories of ``a`` followed by ``b`` (same signals and length)."""
    for name in ("output_names", "input_names", "disturbance_names"):
        if tuple(getattr(a, name)) != tuple(getattr(b, name)):
            raise ValueError(f"{name}: expected the same signals, got {getattr(a, name)} and {getattr(b, name)}")
    if a.n_steps != b.n_steps:
        raise ValueError(f"n_steps: expected trajectories of the same length, got {a.n_steps} and {b.n_steps}")
    meta = dict(a.metadata)
    meta["appended"] = [*meta.get("appended", []), dict(b.metadata)]
    return dataclasses.replace(a, y=np.concatenate([a.y, b.y]), u=np.concatenate([a.u, b.u]),
                               d=np.concatenate([a.d, b.d]), time_s=np.concatenate([a.time_s, b.time_s]),
                               split=tuple(a.split) + tuple(b.split), extra=None, extra_names=(), metadata=meta)


def refit_dataset(excitation: TrajectoryDataset, config: Any, *, iterations: int = 2, runs: int = 8,
                  seed: int = 0, electricity_price: str = "dynamic", progress: bool = False) -> TrajectoryDataset:
    """Excitation data plus ``iterations`` rounds of the controller's own closed-loop data (module docstring).

    Round ``k`` builds the controller on the data so far, runs it from ``runs`` fresh training starts
    (:func:`training_starts`, seed ``seed + k``) for as many steps as the excitation trajectories and appends
    the runs.

    Parameters
    ----------
    excitation : TrajectoryDataset
        Delivered-power excitation data.
    config : qpmpc.loop.defaults.ControlConfig
    iterations, runs, seed : int
    electricity_price : str
    progress : bool
    """
    for name, v in (("iterations", iterations), ("runs", runs)):
        if isinstance(v, bool) or not isinstance(v, int) or v < (0 if name == "iterations" else 1):
            raise ValueError(f"{name}: expected a {'non-negative' if name == 'iterations' else 'positive'} "
                             f"integer, got {v!r}")
    ds = excitation
    n = excitation.n_steps
    for k in range(iterations):
        starts = training_starts(config.case, runs, n * config.step_s, seed=seed + k, step_s=config.step_s)
        new = closed_loop_dataset(ds, config, starts, n, electricity_price=electricity_price, progress=progress)
        ds = concatenate(ds, new)
    return ds


def prediction_errors(model: Any, dataset: TrajectoryDataset, disturbances: Sequence[str], output: str,
                      steps: Sequence[int] = (1, 4, 16), stride: int = 2) -> dict[int, float]:
    """Return the RMSE of ``output``'s open-loop prediction ``steps`` ahead over every start of ``dataset``.

    Parameters
    ----------
    model : qpmpc.ARXModel
        A model of ``dataset``'s outputs (in order) with inputs its inputs and ``disturbances``.
    dataset : TrajectoryDataset
    disturbances : sequence of str
        The model's disturbances among the dataset's.
    output : str
        The output scored.
    steps : sequence of int
        Prediction lengths.
    stride : int
        Every ``stride``-th start of each trajectory.
    """
    H = max(steps)
    p, q, r = model.p, model.q, model.r
    lag = max(p, q, r)
    io = list(dataset.output_names).index(output)
    idist = [list(dataset.disturbance_names).index(n) for n in disturbances]
    err: dict[int, list[float]] = {h: [] for h in steps}
    for k in range(dataset.n_trajectories):
        y, u = np.asarray(dataset.y[k]), np.asarray(dataset.u[k])
        d = np.asarray(dataset.d[k])[:, idist]
        for t in range(lag - 1, y.shape[0] - H - 1, stride):
            sim = model.simulate(y[t - p + 1:t + 1], u[t - max(q - 1, 1):t], d[t - (r - 1):t] if r > 1 else d[:0],
                                 u[t:t + H], d[t:t + H])
            for h in steps:
                err[h].append(float(sim[h - 1, io] - y[t + h, io]))
    return {h: float(np.sqrt(np.mean(np.square(v)))) for h, v in err.items()}

