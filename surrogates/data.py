r"""Training data: random-input trajectories from a BOPTEST emulator, and the dataset they form.

Protocol (the paper's, docs/design.md §7): for trajectory ``k = 0..K-1``

1. start day of year ``s_k`` stratified over the year
   (:math:`s_k = (k + \xi_k)\,S/K`, :math:`\xi_k \sim U(0, 1)`, ``S`` the usable span), then
   ``initialize(start, warmup)``: the warmup runs under the baseline controller;
2. ``T`` steps of inputs drawn uniformly from each MPC input's box ``[Minimum, Maximum]`` (spec),
   each held for a random number of steps in ``hold_steps`` (excites slow dynamics too);
3. record outputs ``y[0..T]`` (measurements), applied inputs ``u[0..T-1]``, disturbances
   ``d[0..T-1]`` (the forecast points the MPC later uses, read once per trajectory from the
   emulator's deterministic forecast) and extra forecast points (comfort bounds).

Disturbances may also name the derived clock signals of :mod:`cases.clock` (``tod_sin``,
``tod_cos``: sin/cos of :math:`2\pi (t \bmod 86400)/86400` of each step's start time ``t``, the
recorded ``time_s[:, :-1]``); they are computed, never requested from the emulator.
:func:`with_time_of_day` adds them to a dataset generated without them, with the same values.

Trajectories are split into train/val/test **by trajectory** (seeded permutation, so every split
spans the seasons). Each trajectory is written atomically (temporary file + ``os.replace``) as
soon as it is done: a killed run resumes with the finished ones kept, and a half-written file
never enters the set.

Trajectories run one per task through the emulator interface (:func:`generate_trajectory`), or,
for an embedded case whose physics steps many buildings in lockstep
(``multizone_office_simple_air``), many per task (:func:`generate_batch`) with the same results.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from surrogates.errors import SurrogateError

__all__ = [
    "DATASET_VERSION",
    "EmbeddedFactory",
    "GenerationConfig",
    "ServiceFactory",
    "TrajectoryDataset",
    "generate_batch",
    "generate_dataset",
    "generate_trajectory",
    "with_time_of_day",
]

#: Version of the on-disk dataset format.
DATASET_VERSION = "1"
_SPLITS = ("train", "val", "test")


# ------------------------------------------------------------------------------------- dataset
@dataclass(frozen=True, eq=False)
class TrajectoryDataset:
    """``K`` trajectories of equal length ``T`` (time-major arrays, physical units).

    Parameters
    ----------
    y : ndarray
        ``(K, T+1, ny)`` outputs ``y[0..T]``.
    u : ndarray
        ``(K, T, nu)`` inputs ``u[0..T-1]`` (``u[t]`` applied over ``[t, t+1)``).
    d : ndarray
        ``(K, T, nd)`` disturbances ``d[0..T-1]``.
    time_s : ndarray
        ``(K, T+1)`` times (s of the year) of the ``y`` samples.
    split : tuple of str
        ``K`` labels in ``{"train", "val", "test"}``.
    output_names, input_names, disturbance_names : tuple of str
        Signal names (BOPTEST point names).
    units : Mapping[str, str]
        Unit of every signal.
    extra : ndarray
        ``(K, T, ne)`` extra forecast points (e.g. comfort bounds), not model inputs.
    extra_names : tuple of str
        Their names.
    metadata : Mapping[str, Any]
        JSON-serialisable: case, step, seeds, generation config, version.

    Examples
    --------
    >>> import numpy as np
    >>> ds = TrajectoryDataset(np.zeros((2, 4, 1)), np.zeros((2, 3, 1)), np.zeros((2, 3, 0)),
    ...                        np.zeros((2, 4)), ("train", "test"), ("y",), ("u",), ())
    >>> ds.select("train").n_trajectories, ds.n_steps
    (1, 3)
    """

    y: NDArray[np.float64]
    u: NDArray[np.float64]
    d: NDArray[np.float64]
    time_s: NDArray[np.float64]
    split: tuple[str, ...]
    output_names: tuple[str, ...]
    input_names: tuple[str, ...]
    disturbance_names: tuple[str, ...]
    units: Mapping[str, str] = field(default_factory=dict)
    extra: NDArray[np.float64] | None = None
    extra_names: tuple[str, ...] = ()
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        y = _float_array("y", self.y, 3)
        K, T1, ny = y.shape
        if T1 < 2:
            raise SurrogateError(f"y: expected at least 2 samples per trajectory, received shape {y.shape}")
        u = _float_array("u", self.u, 3)
        d = _float_array("d", self.d, 3)
        for name, a in (("u", u), ("d", d)):
            if a.shape[:2] != (K, T1 - 1):
                raise SurrogateError(
                    f"{name}: expected shape ({K}, {T1 - 1}, n) to match y {y.shape}, received {a.shape}"
                )
        t = _float_array("time_s", self.time_s, 2)
        if t.shape != (K, T1):
            raise SurrogateError(f"time_s: expected shape ({K}, {T1}), received {t.shape}")
        split = tuple(str(s) for s in self.split)
        if len(split) != K or any(s not in _SPLITS for s in split):
            raise SurrogateError(f"split: expected {K} labels in {_SPLITS}, received {split[:5]}... ({len(split)})")
        for name, names, n in (("output_names", self.output_names, ny), ("input_names", self.input_names, u.shape[2]),
                               ("disturbance_names", self.disturbance_names, d.shape[2])):
            if len(tuple(names)) != n:
                raise SurrogateError(f"{name}: expected {n} names, received {len(tuple(names))}")
        extra = np.zeros((K, T1 - 1, 0)) if self.extra is None else _float_array("extra", self.extra, 3, allow_nan=True)
        if extra.shape[:2] != (K, T1 - 1) or extra.shape[2] != len(self.extra_names):
            raise SurrogateError(
                f"extra: expected shape ({K}, {T1 - 1}, {len(self.extra_names)}), received {extra.shape}"
            )

        for k, v in (("y", y), ("u", u), ("d", d), ("time_s", t), ("split", split), ("extra", extra),
                     ("output_names", tuple(self.output_names)), ("input_names", tuple(self.input_names)),
                     ("disturbance_names", tuple(self.disturbance_names)),
                     ("extra_names", tuple(self.extra_names)), ("units", dict(self.units)),
                     ("metadata", dict(self.metadata))):
            object.__setattr__(self, k, v)

    @property
    def n_trajectories(self) -> int:
        return int(self.y.shape[0])

    @property
    def n_steps(self) -> int:
        """``T``, the number of transitions per trajectory."""
        return int(self.u.shape[1])

    @property
    def sizes(self) -> tuple[int, int, int]:
        """``(ny, nu, nd)``."""
        return int(self.y.shape[2]), int(self.u.shape[2]), int(self.d.shape[2])

    def _extra(self) -> NDArray[np.float64]:
        # ``__post_init__`` replaces a None ``extra`` with a ``(K, T, 0)`` array
        return cast(NDArray[np.float64], self.extra)

    def select(self, split: str | Sequence[str]) -> TrajectoryDataset:
        """Return the trajectories of one split (or several)."""
        wanted = (split,) if isinstance(split, str) else tuple(split)
        for s in wanted:
            if s not in _SPLITS:
                raise SurrogateError(f"split: expected one of {_SPLITS}, received {s!r}")
        idx = np.array([i for i, s in enumerate(self.split) if s in wanted], dtype=int)
        if idx.size == 0:
            raise SurrogateError(
                f"split: no trajectory labelled {wanted} in this dataset (labels: {sorted(set(self.split))})"
            )
        return TrajectoryDataset(self.y[idx], self.u[idx], self.d[idx], self.time_s[idx],
                                 tuple(self.split[i] for i in idx), self.output_names, self.input_names,
                                 self.disturbance_names, self.units, self._extra()[idx], self.extra_names,
                                 self.metadata)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write one ``.npz`` (no pickles; metadata as a JSON string), atomically."""
        path = Path(path)
        meta = {"version": DATASET_VERSION, "split": list(self.split), "output_names": list(self.output_names),
                "input_names": list(self.input_names), "disturbance_names": list(self.disturbance_names),
                "extra_names": list(self.extra_names), "units": dict(self.units), "metadata": dict(self.metadata)}
        _atomic_npz(path, y=self.y, u=self.u, d=self.d, time_s=self.time_s, extra=self._extra(),
                    meta=np.array(json.dumps(meta)))
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> TrajectoryDataset:
        """Read a dataset written by :meth:`save` (``allow_pickle=False``)."""
        with np.load(Path(path), allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("version") != DATASET_VERSION:
                raise SurrogateError(
                    f"version: expected dataset format {DATASET_VERSION}, received {meta.get('version')!r}"
                )
            return cls(z["y"], z["u"], z["d"], z["time_s"], tuple(meta["split"]), tuple(meta["output_names"]),
                       tuple(meta["input_names"]), tuple(meta["disturbance_names"]), meta["units"], z["extra"],
                       tuple(meta["extra_names"]), meta["metadata"])


def with_time_of_day(dataset: TrajectoryDataset, names: Sequence[str] | None = None) -> TrajectoryDataset:
    r"""``dataset`` with the derived clock disturbances appended (for data generated without them).

    ``tod_sin``, ``tod_cos`` (:mod:`cases.clock`) are sin/cos of
    :math:`2\pi (t \bmod 86400) / 86400` with ``t = time_s[:, :-1]`` the start time of each
    step (s since 1 January 00:00), unit ``"1"``: exactly what :func:`generate_dataset` records
    when they are among ``GenerationConfig.disturbances``. Names the dataset already has are
    left as they are (calling this twice adds nothing).

    Parameters
    ----------
    dataset : TrajectoryDataset
    names : sequence of str, optional
        Clock signals to add, in this order; default ``("tod_sin", "tod_cos")``.

    Examples
    --------
    >>> import numpy as np
    >>> ds = TrajectoryDataset(np.zeros((1, 3, 1)), np.zeros((1, 2, 1)), np.zeros((1, 2, 0)),
    ...                        [[0.0, 21600.0, 43200.0]], ("train",), ("y",), ("u",), ())
    >>> tod = with_time_of_day(ds)
    >>> tod.disturbance_names, (tod.d[0].round(12) + 0.0).tolist(), tod.units["tod_sin"]
    (('tod_sin', 'tod_cos'), [[0.0, 1.0], [1.0, 0.0]], '1')
    """
    from cases.clock import CLOCK_SIGNALS, TIME_OF_DAY, clock_values

    if not isinstance(dataset, TrajectoryDataset):
        raise SurrogateError(f"dataset: expected a TrajectoryDataset, received {type(dataset).__name__}")
    if names is None:
        wanted = list(TIME_OF_DAY)
    elif isinstance(names, str) or not all(isinstance(n, str) for n in names):
        raise SurrogateError(f"names: expected a sequence of clock signal names, received {names!r}")
    else:
        wanted = list(names)
    bad = [n for n in wanted if n not in CLOCK_SIGNALS]
    if bad:
        raise SurrogateError(f"names: expected clock signals {list(CLOCK_SIGNALS)}, received unknown {bad}")
    new = [n for n in dict.fromkeys(wanted) if n not in dataset.disturbance_names]
    if not new:
        return dataset
    d = np.concatenate([dataset.d, clock_values(new, dataset.time_s[:, :-1])], axis=-1)
    names_all = tuple(dataset.disturbance_names) + tuple(new)
    meta = dict(dataset.metadata)
    derived = meta.get("derived_disturbances", {})
    if not isinstance(derived, Mapping):
        raise SurrogateError("dataset.metadata['derived_disturbances']: expected a mapping name -> description, "
                             f"received {type(derived).__name__}")
    meta["derived_disturbances"] = {**dict(derived), **_clock_metadata(new)}
    return replace(dataset, d=d, disturbance_names=names_all,
                   units={**dict(dataset.units), **{n: CLOCK_SIGNALS[n].unit for n in new}}, metadata=meta)


def _clock_metadata(names: Sequence[str]) -> dict[str, str]:
    """``{name: description}`` of the clock signals among ``names`` (how they were derived)."""
    from cases.clock import CLOCK_SIGNALS

    return {n: CLOCK_SIGNALS[n].description for n in names if n in CLOCK_SIGNALS}


def _float_array(name: str, v: Any, ndim: int, allow_nan: bool = False) -> NDArray[np.float64]:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise SurrogateError(f"{name}: expected a numeric array, received {type(v).__name__} ({exc})") from exc
    if a.ndim != ndim:
        raise SurrogateError(f"{name}: expected {ndim} dimensions, received shape {a.shape}")
    if not allow_nan and not np.isfinite(a).all():
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
        raise SurrogateError(f"{name}: expected finite values, received {a[bad]} at index {bad}")
    return a


def _atomic_npz(path: Path, **arrays: NDArray[Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, allow_pickle=True, **arrays)  # numpy's default, named so that **arrays cannot be it
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


# ---------------------------------------------------------------------------------- generation
@dataclass(frozen=True)
class GenerationConfig:
    """How to generate a dataset (frozen; validated against the case spec by :func:`generate_dataset`).

    Parameters
    ----------
    case : str
        BOPTEST test case (``cases.specs.get_spec``).
    n_trajectories : int
        ``K`` (paper: 120 for bestest_air, 600 for multizone_office_simple_air).
    n_steps : int
        ``T`` steps per trajectory (paper: 500, 1000).
    step_s : float, optional
        Control step; default the spec's.
    warmup_s : float
        Warmup under the baseline controller before each trajectory.
    hold_steps : tuple of int
        ``(min, max)`` steps each random input value is held (``(1, 1)``: a new value every step).
    fractions : tuple of float
        ``(train, val)`` fractions; the rest is test. Default ``(5/6, 1/12)``: 100/10/10 of 120.
    inputs, outputs, disturbances, extra_points : tuple of str, optional
        Signals; default the spec's ``control_inputs``, ``outputs``, ``disturbances`` and the comfort
        bound forecast points. ``disturbances`` are forecast points or derived clock signals
        (:data:`cases.clock.CLOCK_SIGNALS`: ``tod_sin``, ``tod_cos``, computed from each step's
        start time), e.g. ``spec.disturbances + ("tod_sin", "tod_cos")``.
    seed : int
        Master seed; trajectory ``k`` draws from ``numpy.random.default_rng([seed, k])``, so results
        do not depend on the executor or the order of completion.
    fixed_inputs : mapping of str to float, optional
        Case inputs (``…_u``, not among ``inputs``) overridden with a constant value at every
        step of every trajectory (after the warmup), e.g. ``{"hvac_oveAhu_yFan_u": 0.6}`` for a
        constant AHU fan speed. Stored as sorted ``(name, value)`` pairs and recorded in the
        dataset metadata; a controller using a model of these data must apply the same values.
    """

    case: str
    n_trajectories: int = 120
    n_steps: int = 500
    step_s: float | None = None
    warmup_s: float = 7 * 86400.0
    hold_steps: tuple[int, int] = (1, 1)
    fractions: tuple[float, float] = (5 / 6, 1 / 12)
    inputs: tuple[str, ...] | None = None
    outputs: tuple[str, ...] | None = None
    disturbances: tuple[str, ...] | None = None
    extra_points: tuple[str, ...] | None = None
    seed: int = 0
    fixed_inputs: Mapping[str, float] | tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        fixed = self.fixed_inputs
        try:
            pairs = fixed.items() if isinstance(fixed, Mapping) else fixed
            items = sorted((str(n), float(v)) for n, v in pairs)
        except (TypeError, ValueError):
            raise SurrogateError(
                f"fixed_inputs: expected a mapping of input names to numbers, received {fixed!r}"
            ) from None
        names = [n for n, _ in items]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise SurrogateError(f"fixed_inputs: expected distinct names, received {repeated} more than once")
        object.__setattr__(self, "fixed_inputs", tuple(items))
        for name in ("n_trajectories", "n_steps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise SurrogateError(f"{name}: expected an integer >= 1, received {v!r}")
        if self.step_s is not None and not (math.isfinite(self.step_s) and self.step_s > 0):
            raise SurrogateError(f"step_s: expected a positive number of seconds, received {self.step_s!r}")
        if not (math.isfinite(self.warmup_s) and self.warmup_s >= 0):
            raise SurrogateError(f"warmup_s: expected a non-negative number of seconds, received {self.warmup_s!r}")
        lo, hi = self.hold_steps
        if not (1 <= lo <= hi):
            raise SurrogateError(f"hold_steps: expected (min, max) with 1 <= min <= max, received {self.hold_steps!r}")
        ftr, fva = self.fractions
        if not (0 < ftr and 0 <= fva and ftr + fva <= 1):
            raise SurrogateError(
                f"fractions: expected (train, val) with train > 0 and train + val <= 1, received {self.fractions!r}"
            )

    def resolved(self) -> dict[str, Any]:
        """Plain dict with every default filled in from the case spec (validates signal names)."""
        from cases.clock import CLOCK_SIGNALS, disturbance_points
        from cases.specs import get_spec

        try:
            spec = get_spec(self.case)
        except ValueError as exc:
            raise SurrogateError(f"case: {exc}") from exc
        out = asdict(self)
        out["step_s"] = float(self.step_s if self.step_s is not None else spec.step_s)
        out["inputs"] = list(self.inputs if self.inputs is not None else spec.control_inputs)
        out["outputs"] = list(self.outputs if self.outputs is not None else spec.outputs)
        out["disturbances"] = list(self.disturbances if self.disturbances is not None else spec.disturbances)
        out["extra_points"] = list(self.extra_points if self.extra_points is not None else
                                   [c.lower_bound for c in spec.comfort] + [c.upper_bound for c in spec.comfort])
        dist_pool = disturbance_points(spec)
        for key, pool, what in (("inputs", spec.inputs, "inputs (…_u)"), ("outputs", spec.measurements, "measurements"),
                                ("disturbances", dist_pool, f"forecast points or clock signals {list(CLOCK_SIGNALS)}"),
                                ("extra_points", spec.forecast_points, "forecast points")):
            bad = [s for s in out[key] if s not in pool]
            if bad:
                raise SurrogateError(f"{key}: expected {what} of {self.case}, received unknown {bad}")
            repeated = sorted({s for s in out[key] if out[key].count(s) > 1})
            if repeated:
                raise SurrogateError(f"{key}: expected distinct names, received {repeated} more than once")
        out["bounds"] = {n: [spec.inputs[n].minimum, spec.inputs[n].maximum] for n in out["inputs"]}
        fixed_inputs = dict(self.fixed_inputs)
        out["fixed_inputs"] = fixed_inputs
        for n, v in fixed_inputs.items():
            if n not in spec.inputs:
                raise SurrogateError(f"fixed_inputs: expected inputs (…_u) of {self.case}, received unknown {n!r}")
            if n in out["inputs"]:
                raise SurrogateError(f"fixed_inputs: {n!r} is also a random input; expected an input not in inputs")
            lo, hi = spec.inputs[n].minimum, spec.inputs[n].maximum
            if not (math.isfinite(v) and lo <= v <= hi):
                raise SurrogateError(
                    f"fixed_inputs: expected {n} in [{lo}, {hi}] ({spec.inputs[n].unit}), received {v!r}"
                )
        units = {n: spec.inputs[n].unit for n in out["inputs"]}
        units.update({n: spec.measurements[n].unit for n in out["outputs"]})
        units.update({n: dist_pool[n].unit for n in out["disturbances"]})
        units.update({n: spec.forecast_points[n].unit for n in out["extra_points"]})
        out["units"] = units
        out["hold_steps"] = list(self.hold_steps)
        out["fractions"] = list(self.fractions)
        return out

    def start_times(self) -> NDArray[np.float64]:
        """Return ``(K,)`` start times (s of the year).

        The times are stratified over the days of the case's start window (``CaseSpec.start_window_s``,
        the whole year for BOPTEST) that fit a whole trajectory.
        """
        from cases.specs import get_spec

        step = self.resolved()["step_s"]
        duration = self.n_steps * step
        first, last = get_spec(self.case).start_window_s  # the case's season (default the whole year)
        first = max(float(first), self.warmup_s)
        span = max(float(last) - duration - first, 86400.0)
        rng = np.random.default_rng([int(self.seed), 2**31 - 1])
        xi = rng.uniform(size=self.n_trajectories)
        k = np.arange(self.n_trajectories)
        start = first + (k + xi) * span / self.n_trajectories
        return np.floor(start / step) * step

    def splits(self) -> tuple[str, ...]:
        """Train/val/test label of every trajectory (seeded permutation)."""
        K = self.n_trajectories
        n_tr = max(1, int(round(self.fractions[0] * K)))
        n_va = min(K - n_tr, int(round(self.fractions[1] * K)))
        labels = np.array(["test"] * K, dtype=object)
        perm = np.random.default_rng([int(self.seed), 2**31 - 2]).permutation(K)
        labels[perm[:n_tr]] = "train"
        labels[perm[n_tr:n_tr + n_va]] = "val"
        return tuple(str(s) for s in labels)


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


#: Smallest automatic batch: below it, per-sample array overheads make a lockstep batch slower
#: than the trajectories one by one.
_MIN_AUTO_BATCH = 32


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


def _forecast_names(names: Sequence[str]) -> list[str]:
    """Return the forecast points among ``names`` (what an emulator is asked for): all but the clock signals."""
    from cases.clock import split_names

    return split_names(names)[0]


def _forecast_arrays(fc: Mapping[str, Any], dists: Sequence[str], extra: Sequence[str], start_s: NDArray[np.float64]
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return ``(T, nd)`` disturbances and ``(T, ne)`` extra points of one trajectory.

    They come from its forecast ``fc``; clock signals among ``dists`` from the step start times
    ``start_s (T,)``.
    """
    from cases.clock import clock_values, is_clock_signal

    T = len(start_s)
    short = {n: len(fc[n]) for n in [*dists, *extra] if not is_clock_signal(n) and len(fc[n]) < T}
    if short:
        raise SurrogateError(f"forecast: expected {T} values of each point (one per step), received {short}")
    d = np.empty((T, len(dists)))
    for j, n in enumerate(dists):
        d[:, j] = clock_values([n], start_s)[:, 0] if is_clock_signal(n) else np.asarray(fc[n][:T], dtype=np.float64)
    e = np.array([fc[n][:T] for n in extra], dtype=np.float64).T.reshape(T, len(extra))
    return d, e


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


def _traj_path(folder: Path, k: int) -> Path:
    return folder / f"traj_{k:05d}.npz"


def _load_traj(path: Path) -> dict[str, NDArray[np.float64]] | None:
    try:
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except Exception:  # noqa: BLE001 - a corrupt file is regenerated
        return None


def generate_dataset(
    config: GenerationConfig,
    out_dir: str | os.PathLike[str],
    *,
    executor: Executor | None = None,
    max_workers: int | None = None,
    factory: Callable[[], Any] | None = None,
    progress: bool | Callable[[int, int], None] = True,
    batch_size: int | None = None,
) -> TrajectoryDataset:
    """Generate (or resume) a dataset of random-input trajectories; see the module docstring.

    Parameters
    ----------
    config : GenerationConfig
        What to generate.
    out_dir : path
        Folder: ``generation.json`` (config), ``trajectories/traj_#####.npz`` (one per finished
        trajectory) and finally ``dataset.npz``. Rerunning with the same config resumes.
    executor : concurrent.futures.Executor, optional
        Where trajectories run (a ``ThreadPoolExecutor`` for a BOPTEST service with many test
        ids, a Dask ``client.get_executor()``...). Default: a ``ProcessPoolExecutor`` of
        ``max_workers`` (default ``os.cpu_count()``) processes, shut down at the end.
    factory : callable, optional
        Zero-argument, picklable for processes, returning a fresh :class:`cases.Emulator`;
        default :class:`EmbeddedFactory` of ``config.case``.
    progress : bool or callable
        Print progress to stderr, or call ``progress(done, total)``.
    batch_size : int, optional
        With the default factory, for a case whose embedded physics steps many buildings in
        lockstep (``multizone_office_simple_air``): trajectories per task of
        :func:`generate_batch` (same results as one by one, many times faster for large
        batches). Default: the remaining trajectories shared evenly over ``max_workers`` tasks,
        at most ``1e6 / warmup samples`` per task (memory), one by one when that is under 32.
        ``1``: one trajectory per task through the emulator interface
        (:func:`generate_trajectory`).

    Returns
    -------
    TrajectoryDataset
        Also saved as ``out_dir/dataset.npz``.

    Examples
    --------
    >>> from concurrent.futures import ThreadPoolExecutor
    >>> import tempfile
    >>> cfg = GenerationConfig("bestest_air", n_trajectories=3, n_steps=4, step_s=900.0,
    ...                        warmup_s=0.0, fractions=(1/3, 1/3))
    >>> with ThreadPoolExecutor(1) as ex, tempfile.TemporaryDirectory() as tmp:
    ...     ds = generate_dataset(cfg, tmp, executor=ex, progress=False)
    >>> ds.y.shape, sorted(ds.split)
    ((3, 5, 4), ['test', 'train', 'val'])
    """
    if not isinstance(config, GenerationConfig):
        raise SurrogateError(f"config: expected a GenerationConfig, received {type(config).__name__}")
    resolved = config.resolved()
    out = Path(out_dir)
    folder = out / "trajectories"
    folder.mkdir(parents=True, exist_ok=True)
    cfg_path = out / "generation.json"
    if cfg_path.exists():
        old = json.loads(cfg_path.read_text())
        old.setdefault("fixed_inputs", {})  # folders written before fixed inputs existed held none
        diff = sorted(k for k in set(old) | set(resolved) if old.get(k) != json.loads(json.dumps(resolved)).get(k))
        if diff:
            raise SurrogateError(f"out_dir: {out} holds a run with a different config (fields {diff}); "
                                 "use a new folder or the same config to resume")
    else:
        tmp = cfg_path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(resolved, indent=1, sort_keys=True))
        os.replace(tmp, cfg_path)
    if batch_size is not None and (isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer))
                                   or batch_size < 1):
        raise SurrogateError(f"batch_size: expected an integer >= 1, received {batch_size!r}")
    batched = (factory is None or type(factory) is EmbeddedFactory and factory.case == config.case) \
        and batch_size != 1 and _batch_simulator(config.case, resolved) is not None
    factory = factory if factory is not None else EmbeddedFactory(config.case)
    starts = config.start_times()
    K = config.n_trajectories
    done: dict[int, dict[str, NDArray[np.float64]]] = {}
    for k in range(K):
        p = _traj_path(folder, k)
        if p.exists():
            arrays = _load_traj(p)
            if arrays is None or arrays["y"].shape[0] != config.n_steps + 1:
                p.unlink()
            else:
                done[k] = arrays
    for stale in folder.glob("*.tmp"):
        stale.unlink()
    todo = [k for k in range(K) if k not in done]
    report = _progress_printer(progress, K)
    report(len(done), K)
    own = executor is None and todo
    workers = max_workers or os.cpu_count() or 1
    ex: Executor | None = executor
    if own:
        ex = ProcessPoolExecutor(max_workers=workers)
    try:
        if todo and ex is not None:
            if batched:
                from cases.emulators.base import SAMPLE_S

                n_warm = int(config.warmup_s / SAMPLE_S) + 1
                size = batch_size or max(1, min(-(-len(todo) // workers), int(1e6 // n_warm)))
                batched = size >= (2 if batch_size else _MIN_AUTO_BATCH)
            if batched:
                chunks = [todo[i:i + size] for i in range(0, len(todo), size)]
                futures: dict[Future[Any], list[int]] = {
                    ex.submit(generate_batch, resolved, c, [float(starts[k]) for k in c]): c for c in chunks}
            else:
                futures = {ex.submit(generate_trajectory, factory, resolved, k, float(starts[k])): [k] for k in todo}
            try:
                for fut in as_completed(futures):
                    ks = futures[fut]
                    try:
                        res = fut.result()
                    except Exception as exc:
                        which = (f"trajectory {ks[0]} (start {starts[ks[0]]:.0f} s)" if len(ks) == 1 else
                                 f"trajectories {ks[0]}-{ks[-1]} (one batch)")
                        raise RuntimeError(f"{which} failed: {exc}; finished trajectories are kept in "
                                           f"{folder}, rerun to resume") from exc
                    for k, arrays in zip(ks, res if batched else [res]):
                        _atomic_npz(_traj_path(folder, k), **arrays)
                        done[k] = arrays
                        report(len(done), K)
            except BaseException:
                for f in futures:
                    f.cancel()
                raise
    finally:
        if own and ex is not None:
            ex.shutdown(wait=True, cancel_futures=True)

    def stack(key: str) -> np.ndarray:
        return np.stack([done[k][key] for k in range(K)])

    meta = {"case": config.case, "step_s": resolved["step_s"], "seed": int(config.seed),
            "generation": resolved, "start_s": [float(s) for s in starts], "dataset_version": DATASET_VERSION,
            "created_unix": time.time()}
    clock = _clock_metadata(resolved["disturbances"])
    if clock:
        meta["derived_disturbances"] = clock
    try:
        from importlib.metadata import version as _v

        meta["package_version"] = _v("qpmpc-buildings")
    except Exception:  # noqa: BLE001 - not installed as a distribution
        meta["package_version"] = "unknown"
    ds = TrajectoryDataset(stack("y"), stack("u"), stack("d"), stack("time_s"), config.splits(),
                           tuple(resolved["outputs"]), tuple(resolved["inputs"]), tuple(resolved["disturbances"]),
                           resolved["units"], stack("extra"), tuple(resolved["extra_points"]), meta)
    ds.save(out / "dataset.npz")
    return ds


def _progress_printer(progress: bool | Callable[[int, int], None], total: int) -> Callable[[int, int], None]:
    if callable(progress):
        return progress
    if not progress:
        return lambda done, tot: None
    t0 = time.perf_counter()
    first: list[int] = []

    def show(done: int, tot: int) -> None:
        if not first:
            first.append(done)
        el = time.perf_counter() - t0
        new = done - first[0]
        eta = f", ETA {el / new * (tot - done):.0f} s" if new > 0 and done < tot else ""
        print(f"\r[generate] {done}/{tot} trajectories, {el:.0f} s{eta}   ", end="" if done < tot else "\n",
              file=sys.stderr, flush=True)

    return show

