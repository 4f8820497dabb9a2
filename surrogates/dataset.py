"""The trajectory dataset: :class:`TrajectoryDataset` (validation, selection, ``.npz`` persistence).

Also :func:`with_time_of_day`, which appends the derived clock disturbances of :mod:`cases.clock`
to a dataset generated without them. How datasets are generated: :mod:`surrogates.data`.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from surrogates.errors import SurrogateError

__all__ = ["DATASET_VERSION", "TrajectoryDataset", "with_time_of_day"]

#: Version of the on-disk dataset format.
DATASET_VERSION = "1"
_SPLITS = ("train", "val", "test")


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

