"""Control-oriented data of a fan-coil case: excitation in delivered thermal power.

Random excitation of BOPTEST's ``(T_sup, fan)`` box spends most steps where no controller
operates (full flow at 40 °C, the zone pulled towards the supply temperature within one step)
and the delivered power then varies strongly within a step. :func:`generate_power_dataset`
instead excites the case the way :mod:`qpmpc.fancoil`'s controller drives it: a random
piecewise-constant net power (heating or cooling kW, held 1–4 steps, within the fan-coil's
capacity at the measured zone temperature), translated each step into ``(T_sup, fan)`` by the
same static inverse map, with a guard that turns heating on below 17 °C and cooling on above
29 °C so that the zone stays near the comfort range. The dataset's inputs are the commanded
powers :data:`qpmpc.fancoil.POWER_INPUTS` as delivered over each step (the applied signals
and the zone temperatures at both ends, :meth:`~qpmpc.fancoil.FanCoil.step_energy_kw`).

>>> ds = generate_power_dataset(n_trajectories=2, n_steps=8, seed=1)  # doctest: +SKIP
"""

from __future__ import annotations

import hashlib
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from surrogates.data import TrajectoryDataset, _forecast_arrays, _forecast_names

__all__ = ["generate_power_dataset", "power_dataset"]

_OUTPUTS = ("zon_reaTRooAir_y", "fcu_reaPCoo_y", "fcu_reaPFan_y", "fcu_reaPHea_y")
_DISTURBANCES = ("TDryBul", "HGloHor", "HDirNor", "HDifHor", "InternalGainsRad[1]", "InternalGainsCon[1]")


def generate_power_dataset(case: str = "bestest_air", *, n_trajectories: int = 24, n_steps: int = 400,
                           seed: int = 0, step_s: float = 900.0, warmup_s: float = 86400.0,
                           outputs: Sequence[str] = _OUTPUTS, disturbances: Sequence[str] = _DISTURBANCES,
                           fan_coil: Any = None, heat_kw: float = 3.0, cool_kw: float = 2.0,
                           emulator_factory: Any = None) -> TrajectoryDataset:
    """Trajectories of ``case`` under random delivered-power excitation (module docstring).

    Parameters
    ----------
    case : str
        A case with a fan-coil unit (``bestest_air``).
    n_trajectories, n_steps : int
        Trajectories and steps per trajectory; starts spread over the year
        (``numpy.random.default_rng(seed)``), every fifth trajectory labelled ``val``.
    step_s, warmup_s : float
        Control step and warmup before each trajectory (s).
    outputs, disturbances : sequence of str
        Recorded measurements and forecast points.
    fan_coil : qpmpc.fancoil.FanCoil, optional
    heat_kw, cool_kw : float
        Largest commanded heating and cooling powers (kW; also capped by the capacity).
    emulator_factory : callable, optional
        ``() -> emulator`` (default the embedded ``cases.emulators.make_emulator(case)``).
    """
    from qpmpc.fancoil import POWER_INPUTS, FanCoil

    fc = FanCoil() if fan_coil is None else fan_coil
    _check_counts(n_trajectories, n_steps)
    if factory_missing := emulator_factory is None:
        from cases.emulators import make_emulator
    outs, dists = list(outputs), list(disturbances)
    if fc.zone_output not in outs:
        raise ValueError(f"outputs: expected the zone temperature {fc.zone_output!r} among them, got {outs}")
    iz = outs.index(fc.zone_output)
    rng = np.random.default_rng(seed)
    # starts on the control grid (multiples of step_s), as in a closed loop: a schedule change (the
    # internal gains at 08:00) then falls on a step boundary, where the step's disturbance sample sees it
    starts = np.sort(np.round(rng.uniform(10 * 86400.0, 350 * 86400.0, size=n_trajectories) / step_s) * step_s)
    points = _forecast_names(dists)
    acc: _Trajectories = ([], [], [], [])
    for k in range(n_trajectories):
        emu = make_emulator(case) if factory_missing else emulator_factory()
        emu.set_step(step_s)
        state = emu.initialize(float(starts[k]), float(warmup_s))
        fcst = emu.get_forecast(points, n_steps * step_s, step_s) if points else {"time": []}
        y = np.empty((n_steps + 1, len(outs)))
        u = np.empty((n_steps, 2))
        times = np.empty(n_steps + 1)
        y[0] = [state[n] for n in outs]
        times[0] = state["time"]
        net, left = 0.0, 0
        for t in range(n_steps):
            tz = float(y[t, iz])
            if left <= 0:
                r = rng.uniform()
                net = 0.0 if r < 0.25 else (rng.uniform(0.0, heat_kw) if r < 0.7 else -rng.uniform(0.0, cool_kw))
                left = int(rng.integers(1, 5))
            left -= 1
            if tz < 290.15:
                net = abs(net) + 1.0
            elif tz > 302.15:
                net = -abs(net) - 1.0
            cap = fc.capacity_kw(tz)
            q = np.array([min(max(net, 0.0), cap[0]), min(max(-net, 0.0), cap[1])])
            t_sup, fan = fc.signals(q, tz)
            state = emu.advance({fc.supply_input: t_sup, fc.supply_input[:-2] + "_activate": 1.0,
                                 fc.fan_input: fan, fc.fan_input[:-2] + "_activate": 1.0})
            y[t + 1] = [state[n] for n in outs]
            # the power delivered over the step, from the applied signals and both zone temperatures
            qd = float(fc.step_energy_kw(state.get(fc.supply_input, t_sup), state.get(fc.fan_input, fan), tz,
                                         y[t + 1, iz]))
            u[t] = [max(qd, 0.0), max(-qd, 0.0)]
            times[t + 1] = state["time"]
        _record(acc, emu, fcst, dists, y, u, times)
    meta = {"case": case, "step_s": step_s, "seed": seed, "generation": {
        "kind": "delivered-power excitation", "n_trajectories": n_trajectories, "n_steps": n_steps,
        "heat_kw": heat_kw, "cool_kw": cool_kw, "warmup_s": warmup_s, "fixed_inputs": {}}}
    return _assemble(acc, outs, POWER_INPUTS, dists, meta)


_Trajectories = tuple[list[Any], list[Any], list[Any], list[Any]]


def _check_counts(n_trajectories: object, n_steps: object) -> None:
    for name, v in (("n_trajectories", n_trajectories), ("n_steps", n_steps)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{name}: expected a positive integer, got {v!r}")


def _record(acc: _Trajectories, emu: Any, forecast: Any, disturbances: Sequence[str], y: np.ndarray, u: np.ndarray,
            times: np.ndarray) -> None:
    """Append one trajectory (its disturbances from ``forecast`` at the step times) and stop its emulator."""
    d, _ = _forecast_arrays(forecast, list(disturbances), [], times[:-1])
    for store, v in zip(acc, (y, u, d, times)):
        store.append(v)
    stop = getattr(emu, "stop", None)
    if callable(stop):
        stop()


def _assemble(acc: _Trajectories, outputs: Sequence[str], inputs: Sequence[str], disturbances: Sequence[str],
              meta: dict[str, Any]) -> TrajectoryDataset:
    """Return the dataset of the recorded trajectories, every fifth one labelled ``val``."""
    split = tuple("val" if k % 5 == 4 else "train" for k in range(len(acc[0])))
    Y, U, D, TT = (np.array(a) for a in acc)
    return TrajectoryDataset(Y, U, D, TT, split, tuple(outputs), tuple(inputs), tuple(disturbances), metadata=meta)


def power_dataset(cache_dir: str | os.PathLike[str], config: Any, *, progress: bool = False) -> TrajectoryDataset:
    """Return the delivered-power excitation data of a closed-loop configuration, collected once and cached.

    Parameters
    ----------
    cache_dir : path
        Folder of the cached ``.npz`` files.
    config : qpmpc.loop.defaults.ControlConfig
        Its ``case``, ``n_trajectories``, ``n_steps``, ``data_seed`` and ``step_s`` fix the excitation
        data; its ``refit_iterations`` and ``refit_runs`` the closed-loop refits.
    progress : bool
        Say on stderr when the data are collected.

    Returns
    -------
    TrajectoryDataset
        What :func:`generate_power_dataset` returns for those settings, followed by
        ``config.refit_iterations`` rounds of the configuration's own closed-loop data
        (:func:`surrogates.refit.refit_dataset`; cached under a key of the whole configuration).
    """
    path = Path(cache_dir) / (f"{config.case}-power-data-{config.n_trajectories}x{config.n_steps}"
                              f"-s{config.data_seed}-grid.npz")
    if path.exists():
        ds = TrajectoryDataset.load(path)
    else:
        if progress:
            print(f"[data] delivered-power excitation of {config.case}: {config.n_trajectories} trajectories of "
                  f"{config.n_steps} steps …", file=sys.stderr)
        ds = generate_power_dataset(config.case, n_trajectories=config.n_trajectories, n_steps=config.n_steps,
                                    seed=config.data_seed, step_s=config.step_s)
        path.parent.mkdir(parents=True, exist_ok=True)
        ds.save(path)
    iterations = int(getattr(config, "refit_iterations", 0))
    if iterations <= 0:
        return ds
    from surrogates.refit import refit_dataset

    runs = max(1, min(int(config.refit_runs), config.n_trajectories))
    # the closed-loop data depend on the whole configuration (its controller collects them)
    key = hashlib.sha1(repr(config).encode()).hexdigest()[:10]
    rpath = path.with_name(f"{path.stem}-refit{iterations}x{runs}-{key}.npz")
    if rpath.exists():
        return TrajectoryDataset.load(rpath)
    if progress:
        print(f"[data] closed-loop refits: {iterations} rounds of {runs} runs of {config.n_steps} steps on training "
              "periods outside the test windows …", file=sys.stderr)
    ds = refit_dataset(ds, config, iterations=iterations, runs=runs, seed=config.data_seed)
    ds.save(rpath)
    return ds
