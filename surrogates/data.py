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
import os
import sys
import time
from collections.abc import Callable
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from surrogates.dataset import DATASET_VERSION, TrajectoryDataset, _atomic_npz, _clock_metadata, with_time_of_day
from surrogates.errors import SurrogateError
from surrogates.forecasts import _forecast_arrays as _forecast_arrays  # re-exported (surrogates.control_data)
from surrogates.forecasts import _forecast_names as _forecast_names
from surrogates.generation_config import GenerationConfig
from surrogates.generation_workers import (
    EmbeddedFactory,
    ServiceFactory,
    _batch_simulator,
    generate_batch,
    generate_trajectory,
)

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

#: Smallest automatic batch: below it, per-sample array overheads make a lockstep batch slower
#: than the trajectories one by one.
_MIN_AUTO_BATCH = 32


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
    _record_config(out, resolved)
    if batch_size is not None and (isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer))
                                   or batch_size < 1):
        raise SurrogateError(f"batch_size: expected an integer >= 1, received {batch_size!r}")
    batched = (factory is None or type(factory) is EmbeddedFactory and factory.case == config.case) \
        and batch_size != 1 and _batch_simulator(config.case, resolved) is not None
    factory = factory if factory is not None else EmbeddedFactory(config.case)
    starts = config.start_times()
    K = config.n_trajectories
    done = _finished_trajectories(folder, K, config.n_steps)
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
            size = 1
            if batched:
                from cases.emulators.base import SAMPLE_S

                n_warm = int(config.warmup_s / SAMPLE_S) + 1
                size = batch_size or max(1, min(-(-len(todo) // workers), int(1e6 // n_warm)))
                batched = size >= (2 if batch_size else _MIN_AUTO_BATCH)
            chunks = [todo[i:i + size] for i in range(0, len(todo), size)] if batched else None
            _run_trajectories(ex, factory, resolved, todo, chunks, starts, folder, done, report)
    finally:
        if own and ex is not None:
            ex.shutdown(wait=True, cancel_futures=True)
    ds = _assemble(config, resolved, starts, [done[k] for k in range(K)])
    ds.save(out / "dataset.npz")
    return ds


def _record_config(out: Path, resolved: dict[str, Any]) -> None:
    """Write ``out/generation.json``, or check that the one there (a run to resume) holds the same config."""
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


def _finished_trajectories(folder: Path, K: int, n_steps: int) -> dict[int, dict[str, NDArray[np.float64]]]:
    """Return the trajectories already in ``folder``; delete corrupt or wrong-length ones and stale temporaries."""
    done: dict[int, dict[str, NDArray[np.float64]]] = {}
    for k in range(K):
        p = _traj_path(folder, k)
        if p.exists():
            arrays = _load_traj(p)
            if arrays is None or arrays["y"].shape[0] != n_steps + 1:
                p.unlink()
            else:
                done[k] = arrays
    for stale in folder.glob("*.tmp"):
        stale.unlink()
    return done


def _run_trajectories(ex: Executor, factory: Callable[[], Any], resolved: dict[str, Any], todo: list[int],
                      chunks: list[list[int]] | None, starts: NDArray[np.float64], folder: Path,
                      done: dict[int, dict[str, NDArray[np.float64]]], report: Callable[[int, int], None]) -> None:
    """Run ``todo`` on ``ex`` (in batches ``chunks``, else one by one), writing each into ``folder`` and ``done``."""
    K = len(starts)
    batched = chunks is not None
    if chunks is not None:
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


def _assemble(config: GenerationConfig, resolved: dict[str, Any], starts: NDArray[np.float64],
              trajectories: list[dict[str, NDArray[np.float64]]]) -> TrajectoryDataset:
    """Stack the trajectories (in index order) into the dataset, with its metadata."""

    def stack(key: str) -> np.ndarray:
        return np.stack([t[key] for t in trajectories])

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
    return TrajectoryDataset(stack("y"), stack("u"), stack("d"), stack("time_s"), config.splits(),
                             tuple(resolved["outputs"]), tuple(resolved["inputs"]), tuple(resolved["disturbances"]),
                             resolved["units"], stack("extra"), tuple(resolved["extra_points"]), meta)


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

