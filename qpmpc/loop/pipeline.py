"""From a case to a running controller: default data, default surrogate, planner by name.

These glue functions import :mod:`surrogates` (torch) and :mod:`cases` lazily.

* :func:`default_dataset` — a random-excitation dataset of the case (generated once, cached);
* :func:`default_surrogate` — a surrogate of the case trained on it (cached as ``.pt``);
* :func:`build_controller` — the formulation's problem with the surrogate's model and a planner
  by benchmark name (``qp-osqp``, ``sqp-clarabel``, ``gdm``, …) inside an
  :class:`~qpmpc.controller.MPCController`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from qpmpc.controller import MPCController
from qpmpc.errors import ProblemError
from qpmpc.loop.formulation import CaseFormulation, Weights, formulate
from qpmpc.loop.planners import make_planner

__all__ = ["build_controller", "default_dataset", "default_surrogate", "fixed_inputs_of", "formulation_for", "predictor_for"]

#: Excitation of the default dataset: 1-day warmup, each random input held 1-4 steps.
_WARMUP_S = 86400.0
_HOLD_STEPS = (1, 4)


def default_dataset(case: str, folder: str | os.PathLike[str], *, n_trajectories: int = 30, n_steps: int = 500,
                    seed: int = 0, progress: bool = True, max_workers: int | None = None) -> Any:
    """Generate (or reuse, resuming) a random-excitation dataset of ``case`` in ``folder``
    (the defaults: about 15 s for bestest_air on one core)."""
    from surrogates import GenerationConfig, TrajectoryDataset, generate_dataset

    folder = Path(folder)
    cfg = GenerationConfig(case, n_trajectories=n_trajectories, n_steps=n_steps, step_s=900.0,
                           warmup_s=_WARMUP_S, hold_steps=_HOLD_STEPS, seed=seed)
    if (folder / "dataset.npz").exists():
        ds = TrajectoryDataset.load(folder / "dataset.npz")
        if ds.n_trajectories == n_trajectories and ds.n_steps == n_steps:
            return ds
    return generate_dataset(cfg, folder, max_workers=max_workers, progress=progress)


def default_surrogate(case: str, cache_dir: str | os.PathLike[str], *, kind: str = "linear",
                      lags: tuple[int, int, int] = (1, 5, 5), progress: bool = True, dataset: Any = None,
                      epochs: int = 40) -> Any:
    """A surrogate of ``case`` from ``cache_dir`` (trained on :func:`default_dataset` if absent).

    ``linear`` is fitted in closed form (seconds); ``mlp``/``lstm`` train for ``epochs`` epochs.
    """
    from surrogates import Surrogate, SurrogateConfig, TrainConfig

    cache = Path(cache_dir)
    path = cache / f"{case}-{kind}-{'-'.join(map(str, lags))}.pt"
    if path.exists():
        return Surrogate.load(path)
    ds = dataset if dataset is not None else default_dataset(case, cache / f"{case}-data", progress=progress)
    tc = TrainConfig(epochs=epochs, progress=progress, device="cpu", closed_form=kind == "linear")
    s = Surrogate(SurrogateConfig(kind, lags=lags)).fit(ds, tc)  # type: ignore[arg-type]
    s.save(path)
    return s


def formulation_for(surrogate: Any, case: str, *, horizon: int = 10, step_s: float = 900.0,
                    electricity_price: str = "constant", weights: Weights | None = None) -> CaseFormulation:
    """The case's formulation in the surrogate's signal order, holding the inputs its data held
    constant (:func:`fixed_inputs_of`) at the same values."""
    return formulate(case, surrogate.output_names_, surrogate.input_names_, surrogate.disturbance_names_,
                     horizon=horizon, step_s=step_s, electricity_price=electricity_price, weights=weights,
                     fixed_inputs=fixed_inputs_of(surrogate))


def fixed_inputs_of(surrogate: Any) -> dict[str, float]:
    """The inputs a surrogate's training data held constant (``GenerationConfig.fixed_inputs``,
    from its dataset metadata); empty for data without them."""
    meta = getattr(surrogate, "metadata_", None) or {}
    generation = (meta.get("dataset") or {}).get("generation") or {}
    return {str(k): float(v) for k, v in dict(generation.get("fixed_inputs") or {}).items()}


PRECISIONS = ("float64", "float32")


def predictor_for(surrogate: Any, precision: str = "float64") -> Any:
    """The surrogate as a qpmpc :class:`~qpmpc.sqp.Linearizable` (``surrogates.SurrogatePredictor``).

    ``precision`` is the arithmetic of its rollouts and derivatives: ``"float64"`` (exact to
    rounding) or ``"float32"`` (about twice as fast on CPUs; deviates from float64 by about
    1e-6 of each block's largest entry, ``benchmarks/RESULTS_surrogates.md``). Results are
    float64 arrays either way.
    """
    if precision not in PRECISIONS:
        raise ProblemError(f"precision: expected one of {PRECISIONS}, got {precision!r}")
    from surrogates import SurrogatePredictor  # type: ignore[attr-defined]

    return SurrogatePredictor(surrogate, dtype=precision)


def build_controller(planner: str, formulation: CaseFormulation, surrogate: Any, *, options: Any = None,
                     sqp: Any = None, baseline_options: Any = None, predictor: Any = None,
                     precision: str = "float64") -> MPCController:
    """An :class:`MPCController` running ``planner`` on ``surrogate`` for ``formulation``.

    ``qp-*`` needs a linear surrogate (its ARX model gives the QP directly); ``sqp-*`` a
    nonlinear one; ``gdm``/``slsqp`` take either (through the surrogate's torch rollout and
    autograd gradient, as in the paper). ``precision`` (``"float64"``/``"float32"``) is the
    arithmetic of the surrogate's rollouts and derivatives (:func:`predictor_for`); it is
    ignored when ``predictor`` is given.
    """
    kind = surrogate.config.kind
    if planner.startswith("qp-"):
        if kind != "linear":
            raise ProblemError(f"planner: {planner!r} solves a linear model's QP; got a {kind!r} surrogate (use 'sqp-…')")
        pb = formulation.problem(surrogate.to_arx())
        solver = make_planner(planner, pb, options=options)
    else:
        pred = predictor if predictor is not None else predictor_for(surrogate, precision)
        skeleton = surrogate.to_arx() if kind == "linear" else pred.arx_skeleton()
        dense = planner.startswith("sqp-")
        pb = formulation.problem(skeleton, dense_coefficients=True if dense else None)
        solver = make_planner(planner, pb, formulation.scaled(pred), options=options, sqp=sqp, baseline_options=baseline_options)
    return MPCController(solver, safe_input=formulation.u_min)
