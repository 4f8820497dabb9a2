"""Control-oriented data of the multizone VAV case: the baseline's loops under set-point excitation.

The excitation drives ``multizone_office_simple_air`` where :mod:`qpmpc.vav`'s supervisory
controller operates: in occupancy, the baseline's local loops with random zone heating and
cooling set points inside the comfort band (held 1–6 steps, heating between the lower bound and
2.5 K above it, cooling anywhere between 1 K above the heating set point and the upper bound,
which includes pre-cooling); outside occupancy, random pre-conditioning windows (the fan at
:attr:`~qpmpc.vav.VAVMap.fan_speed`, the supply-air set point at 35 °C or 12 °C, each zone's set
point 0.5–3 K beyond its temperature or left at the unoccupied value) between released
windows (the baseline's own off / setback / warm-up modes). The dataset's inputs are the powers
delivered to each zone measured at the end of each step (:meth:`~qpmpc.vav.VAVMap.delivered_kw`),
the same quantity the closed loop's lag history holds.

>>> ds = generate_vav_dataset(n_trajectories=2, n_steps=8, seed=1)  # doctest: +SKIP
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from surrogates.control_data import _assemble, _check_counts, _record, _Trajectories
from surrogates.data import TrajectoryDataset, _forecast_names

__all__ = ["generate_vav_dataset", "vav_dataset"]

CASE = "multizone_office_simple_air"


def generate_vav_dataset(*, n_trajectories: int = 12, n_steps: int = 384, seed: int = 0, step_s: float = 900.0,
                         warmup_s: float = 86400.0, vav: Any = None, emulator_factory: Any = None,
                         progress: bool = False) -> TrajectoryDataset:
    """Trajectories of the multizone case under set-point and pre-conditioning excitation (module docstring).

    Parameters
    ----------
    n_trajectories, n_steps : int
        Trajectories and steps per trajectory; starts on the control grid spread over the year
        (``numpy.random.default_rng(seed)``), every fifth trajectory labelled ``val``.
    step_s, warmup_s : float
        Control step and warmup under the baseline before each trajectory (s).
    vav : qpmpc.vav.VAVMap, optional
    emulator_factory : callable, optional
        ``() -> emulator`` (default the embedded ``cases.emulators.make_emulator``).
    progress : bool
        One line per trajectory on stderr.
    """
    from qpmpc.vav import ZONES, VAVMap

    m = VAVMap() if vav is None else vav
    _check_counts(n_trajectories, n_steps)
    if emulator_factory is None:
        from cases.emulators import make_emulator

        def emulator_factory() -> Any:
            return make_emulator(CASE)
    outs, dists = list(m.zone_outputs), list(m.disturbances)
    bounds = list(m.bound_points())
    n = len(ZONES)
    rng = np.random.default_rng(seed)
    starts = np.sort(np.round(rng.uniform(10 * 86400.0, 350 * 86400.0, size=n_trajectories) / 86400.0) * 86400.0
                     + np.round(rng.uniform(0.0, 86400.0, size=n_trajectories) / step_s) * step_s)
    points = _forecast_names(dists + bounds)
    acc: _Trajectories = ([], [], [], [])
    for k in range(n_trajectories):
        if progress:
            print(f"[data] multizone excitation {k + 1}/{n_trajectories} (day {starts[k] / 86400.0:.1f})",
                  file=sys.stderr)
        emu = emulator_factory()
        emu.set_step(step_s)
        state = emu.initialize(float(starts[k]), float(warmup_s))
        fc = emu.get_forecast(points, (n_steps + 1) * step_s, step_s)
        lo_all = np.array([np.asarray(fc[b], dtype=np.float64) for b in bounds[:n]]).T
        hi_all = np.array([np.asarray(fc[b], dtype=np.float64) for b in bounds[n:]]).T
        y = np.empty((n_steps + 1, n))
        u = np.empty((n_steps, 2 * n))
        times = np.empty(n_steps + 1)
        y[0] = [state[o] for o in outs]
        times[0] = state["time"]
        left, payload = 0, {}
        for t in range(n_steps):
            ts = float(times[t])
            lo, hi = lo_all[min(t + 1, len(lo_all) - 1)], hi_all[min(t + 1, len(hi_all) - 1)]
            if left <= 0:
                left = int(rng.integers(1, 7))
                payload = _excitation(m, rng, ts, y[t], lo, hi)
            left -= 1
            state = emu.advance(payload)
            y[t + 1] = [state[o] for o in outs]
            u[t] = m.delivered_kw(state)
            times[t + 1] = state["time"]
        _record(acc, emu, fc, dists, y, u, times)
    meta = {"case": CASE, "step_s": step_s, "seed": seed, "generation": {
        "kind": "set-point and pre-conditioning excitation of the baseline's loops",
        "n_trajectories": n_trajectories, "n_steps": n_steps, "warmup_s": warmup_s, "fan_speed": m.fan_speed}}
    return _assemble(acc, outs, m.input_names, dists, meta)


def _excitation(m: Any, rng: np.random.Generator, t_s: float, tz: np.ndarray, lo: np.ndarray, hi: np.ndarray
                ) -> dict[str, float]:
    """One random payload of the excitation (module docstring)."""
    from qpmpc.vav import ZONES

    n = len(ZONES)
    if bool(m.occupied(t_s)):
        out: dict[str, float] = m.release_payload()
        for k, z in enumerate(ZONES):
            th = lo[k] + rng.uniform(0.0, 2.5)
            tc = rng.uniform(min(th + 1.0, hi[k]), hi[k] + 1e-9)
            m.set_zone_setpoints(out, z, th, max(tc, th + 0.5))
        return out
    r = rng.uniform()
    if r < 0.4 or tz.min() < 286.0 or tz.max() > 302.0:
        return m.release_payload()
    heating = r < 0.75
    u = np.zeros(2 * n)
    tp = tz.copy()
    for k in range(n):
        if rng.uniform() < 0.8:
            u[k if heating else n + k] = 5.0
            tp[k] = tz[k] + (1.0 if heating else -1.0) * rng.uniform(0.5, 3.0)
    if u.sum() <= m.threshold_kw:
        return m.release_payload()
    return m.payload(u, t_s, tp, lo, hi)


def vav_dataset(cache_dir: str | os.PathLike[str], config: Any, *, progress: bool = False) -> TrajectoryDataset:
    """Return the excitation data of a multizone configuration, collected once and cached.

    Parameters
    ----------
    cache_dir : path
        Folder of the cached ``.npz`` files.
    config : qpmpc.loop.defaults.ControlConfig
        Its ``n_trajectories``, ``n_steps``, ``data_seed`` and ``step_s`` fix the data.
    progress : bool
        Say on stderr when the data are collected.
    """
    path = Path(cache_dir) / (f"{CASE}-vav-data-{config.n_trajectories}x{config.n_steps}"
                              f"-s{config.data_seed}.npz")
    if path.exists():
        return TrajectoryDataset.load(path)
    if progress:
        print(f"[data] set-point excitation of {CASE}: {config.n_trajectories} trajectories of "
              f"{config.n_steps} steps …", file=sys.stderr)
    ds = generate_vav_dataset(n_trajectories=config.n_trajectories, n_steps=config.n_steps, seed=config.data_seed,
                              step_s=config.step_s, progress=progress)
    path.parent.mkdir(parents=True, exist_ok=True)
    ds.save(path)
    return ds
