"""From a case to a trained surrogate, and a surrogate as the closed loop's planning model.

The surrogates side of the seam between the models and the closed loop (``qpmpc.loop``), which
never imports this package: a surrogate reaches the loop as a
:class:`qpmpc.loop.pipeline.PlanningModel`, which :class:`SurrogateModel` is.

* :func:`default_dataset` — a random-excitation dataset of the case (generated once, cached);
* :func:`default_surrogate` — a surrogate of the case trained on it (cached as ``.pt``);
* :func:`benchmark_surrogate` — the surrogate of one row of the closed-loop benchmark (cached);
* :func:`fixed_inputs_of` — the inputs a surrogate's training data held constant;
* :func:`predictor_for` — the surrogate as a :class:`qpmpc.sqp.Linearizable`;
* :func:`planning_model` — the surrogate as a :class:`~qpmpc.loop.pipeline.PlanningModel`.

Imports the qpmpc core and :mod:`cases` (through the data generation) only.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Mapping
from functools import cached_property
from pathlib import Path
from typing import Any

from qpmpc.arx import ARXModel
from qpmpc.errors import ProblemError
from qpmpc.sqp import Linearizable
from surrogates.data import GenerationConfig, TrajectoryDataset, generate_dataset
from surrogates.errors import SurrogateError
from surrogates.models import SurrogateConfig
from surrogates.planning import SurrogatePredictor
from surrogates.surrogate import Surrogate
from surrogates.training import TrainConfig

__all__ = ["PRECISIONS", "SurrogateModel", "benchmark_surrogate", "default_dataset", "default_surrogate",
           "fixed_inputs_of", "planning_model", "predictor_for"]

#: Excitation of the default dataset: 1-day warmup, each random input held 1-4 steps.
_WARMUP_S = 86400.0
_HOLD_STEPS = (1, 4)

#: Arithmetic of a surrogate's rollouts and derivatives (:func:`predictor_for`); ``mixed``: float64 rollouts,
#: float32 Jacobians of the linearisations.
PRECISIONS = ("float64", "float32", "mixed")


def default_dataset(case: str, folder: str | os.PathLike[str], *, n_trajectories: int = 30, n_steps: int = 500,
                    seed: int = 0, progress: bool = True, max_workers: int | None = None) -> TrajectoryDataset:
    """Generate (or reuse, resuming) a random-excitation dataset of ``case`` in ``folder``.

    Parameters
    ----------
    case : str
        BOPTEST test case of the embedded emulator.
    folder : path
        Dataset folder; a finished dataset of the same size there is reused.
    n_trajectories, n_steps, seed : int
        Size and master seed of the dataset (the defaults: about 15 s for bestest_air on one core).
    progress : bool
        Progress line on stderr.
    max_workers : int, optional
        Worker processes (default: the CPU count).

    Returns
    -------
    TrajectoryDataset
    """
    folder = Path(folder)
    cfg = GenerationConfig(case, n_trajectories=n_trajectories, n_steps=n_steps, step_s=900.0,
                           warmup_s=_WARMUP_S, hold_steps=_HOLD_STEPS, seed=seed)
    if (folder / "dataset.npz").exists():
        ds = TrajectoryDataset.load(folder / "dataset.npz")
        if ds.n_trajectories == n_trajectories and ds.n_steps == n_steps:
            return ds
    return generate_dataset(cfg, folder, max_workers=max_workers, progress=progress)


def default_surrogate(case: str, cache_dir: str | os.PathLike[str], *, kind: str = "linear",
                      lags: tuple[int, int, int] = (1, 5, 5), progress: bool = True,
                      dataset: TrajectoryDataset | None = None, epochs: int = 40) -> Surrogate:
    """Load a surrogate of ``case`` from ``cache_dir`` (trained on :func:`default_dataset` if absent).

    ``linear`` is fitted in closed form (seconds); ``mlp``/``lstm`` train for ``epochs`` epochs.

    Parameters
    ----------
    case : str
        BOPTEST test case.
    cache_dir : path
        Folder of the cached ``<case>-<kind>-<lags>.pt`` and of the default dataset.
    kind : str
        ``"linear"``, ``"mlp"`` or ``"lstm"``.
    lags : (int, int, int)
        Lagged outputs, inputs and disturbances.
    progress : bool
        Progress output on stderr.
    dataset : TrajectoryDataset, optional
        Training data (default: :func:`default_dataset` in ``cache_dir``).
    epochs : int
        Epochs of an MLP/LSTM.

    Returns
    -------
    Surrogate
    """
    cache = Path(cache_dir)
    path = cache / f"{case}-{kind}-{'-'.join(map(str, lags))}.pt"
    if path.exists():
        return Surrogate.load(path)
    ds = dataset if dataset is not None else default_dataset(case, cache / f"{case}-data", progress=progress)
    tc = TrainConfig(epochs=epochs, progress=progress, device="cpu", closed_form=kind == "linear")
    s = Surrogate(SurrogateConfig(kind, lags=lags)).fit(ds, tc)  # type: ignore[arg-type]
    s.save(path)
    return s


def benchmark_surrogate(case: str, kind: str, *, data: tuple[int, int], epochs: int, hidden: int,
                        models_dir: str | os.PathLike[str], progress: bool = True) -> Surrogate:
    """Return the surrogate of the closed-loop benchmark's rows for ``(case, kind)``, trained once and cached.

    Parameters
    ----------
    case, kind : str
        BOPTEST test case and model family.
    data : (int, int)
        Trajectories and steps of its :func:`default_dataset`.
    epochs, hidden : int
        Training epochs and network width (MLP layers, LSTM state).
    models_dir : path
        Cache of the datasets and the trained surrogates.
    progress : bool
        Dataset progress and the training time on stderr.

    Returns
    -------
    Surrogate
    """
    K, T = data
    models = Path(models_dir)
    path = models / f"{case}-{kind}-h{hidden}-{K}x{T}-e{epochs}.pt"
    if path.exists():
        return Surrogate.load(path)
    ds = default_dataset(case, models / f"{case}-data-{K}x{T}", n_trajectories=K, n_steps=T, progress=progress)
    cfg = SurrogateConfig(kind, lags=(1, 5, 5), hidden=hidden, lstm_hidden=hidden)  # type: ignore[arg-type]
    tc = TrainConfig(epochs=epochs, progress=False, device="cpu", closed_form=kind == "linear",
                     rollout_horizon=1 if kind == "linear" else 5, batch_size=512,
                     windows_per_epoch=None if kind == "linear" else 8192, patience=None)
    t0 = time.perf_counter()
    sur = Surrogate(cfg).fit(ds, tc)
    if progress:
        print(f"[train] {case} {kind}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    sur.save(path)
    return sur


def fixed_inputs_of(surrogate: Any) -> dict[str, float]:
    """Return the inputs a surrogate's training data held constant.

    They are ``GenerationConfig.fixed_inputs``, from its dataset metadata; empty for data without them.

    Parameters
    ----------
    surrogate : Surrogate
        Anything with a ``metadata_`` mapping (none: no fixed inputs).

    Returns
    -------
    dict of str to float
    """
    meta = getattr(surrogate, "metadata_", None) or {}
    generation = (meta.get("dataset") or {}).get("generation") or {}
    return {str(k): float(v) for k, v in dict(generation.get("fixed_inputs") or {}).items()}


def _check_precision(precision: str) -> None:
    if precision not in PRECISIONS:
        raise ProblemError(f"precision: expected one of {PRECISIONS}, got {precision!r}")


def predictor_for(surrogate: Surrogate, precision: str = "float64") -> SurrogatePredictor:
    """Wrap the surrogate as a qpmpc :class:`~qpmpc.sqp.Linearizable` (:class:`~surrogates.SurrogatePredictor`).

    Parameters
    ----------
    surrogate : Surrogate
        A fitted surrogate.
    precision : str
        Arithmetic of its rollouts and derivatives: ``"float64"`` (exact to rounding) or
        ``"float32"`` (about twice as fast on CPUs; deviates from float64 by about 1e-6 of each
        block's largest entry, ``benchmarks/RESULTS_surrogates.md``) or ``"mixed"`` (float64
        rollouts, gradients and linearisation values; the Jacobians of :meth:`linearize` in
        float32: ``jacobian_dtype`` of :class:`~surrogates.SurrogatePredictor`). Results are
        float64 arrays either way.

    Returns
    -------
    SurrogatePredictor
    """
    _check_precision(precision)
    if precision == "mixed":
        return SurrogatePredictor(surrogate, dtype="float64", jacobian_dtype="float32")
    return SurrogatePredictor(surrogate, dtype=precision)


class SurrogateModel:
    """A fitted surrogate as the closed loop's planning model (:class:`qpmpc.loop.pipeline.PlanningModel`).

    Parameters
    ----------
    surrogate : Surrogate
        A fitted surrogate (or anything with its ``*_names_``, ``metadata_``, ``config.kind``
        and ``to_arx()``).
    precision : str
        Arithmetic of the predictor (:func:`predictor_for`); ignored when ``predictor`` is given.
    predictor : Linearizable, optional
        The predictor to plan with (default: :func:`predictor_for`, made on first use and kept, so
        every planner built on this model shares it).
    """

    def __init__(self, surrogate: Any, precision: str = "float64", *, predictor: Linearizable | None = None) -> None:
        _check_precision(precision)
        self.surrogate = surrogate
        self.precision = precision
        self._predictor = predictor

    def __repr__(self) -> str:
        return f"SurrogateModel(kind={self.kind!r}, precision={self.precision!r})"

    @property
    def kind(self) -> str:
        """The surrogate's family: ``"linear"`` (its ARX model is exact) or a nonlinear one."""
        return str(self.surrogate.config.kind)

    @property
    def output_names(self) -> tuple[str, ...]:
        """Output signals, in the model's order."""
        return tuple(self.surrogate.output_names_)

    @property
    def input_names(self) -> tuple[str, ...]:
        """Input signals, in the model's order."""
        return tuple(self.surrogate.input_names_)

    @property
    def disturbance_names(self) -> tuple[str, ...]:
        """Disturbance signals, in the model's order."""
        return tuple(self.surrogate.disturbance_names_)

    @cached_property
    def fixed_inputs(self) -> Mapping[str, float]:
        """Inputs held constant in the training data (:func:`fixed_inputs_of`)."""
        return fixed_inputs_of(self.surrogate)

    def predictor(self) -> Linearizable:
        """Return the nonlinear model the SQP/GDM/SLSQP planners roll out and linearise (one per model)."""
        if self._predictor is None:
            self._predictor = predictor_for(self.surrogate, self.precision)
        return self._predictor

    def arx(self) -> ARXModel:
        """Return the exact ARX model of a linear surrogate; the predictor's skeleton (lags, sizes) otherwise."""
        if self.kind == "linear":
            return self.surrogate.to_arx()
        predictor = self.predictor()
        skeleton = getattr(predictor, "arx_skeleton", None)
        if not callable(skeleton):
            raise SurrogateError(
                f"predictor: expected a predictor with an arx_skeleton() method (e.g. a SurrogatePredictor), "
                f"received {type(predictor).__name__}"
            )
        return skeleton()


def planning_model(surrogate: Any, precision: str = "float64", *,
                   predictor: Linearizable | None = None) -> SurrogateModel:
    """``surrogate`` as the closed loop's :class:`~qpmpc.loop.pipeline.PlanningModel`.

    Parameters
    ----------
    surrogate : Surrogate
        A fitted surrogate.
    precision : str
        ``"float64"`` or ``"float32"``: arithmetic of its predictor (:func:`predictor_for`).
    predictor : Linearizable, optional
        A predictor to share (default: made on first use).

    Returns
    -------
    SurrogateModel

    Examples
    --------
    >>> from qpmpc.loop.pipeline import build_controller, formulation_for  # doctest: +SKIP
    >>> model = planning_model(Surrogate.load("models/linear.pt"))          # doctest: +SKIP
    >>> f = formulation_for(model, "bestest_air")                            # doctest: +SKIP
    >>> controller = build_controller("qp-clarabel", f, model)              # doctest: +SKIP
    """
    return SurrogateModel(surrogate, precision, predictor=predictor)
