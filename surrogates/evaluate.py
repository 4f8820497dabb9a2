r"""Evaluation: the paper's multi-step metric, its tables, a lag study and prediction plots.

Metric (the paper's "average prediction error for 40 steps"): for every window start ``t`` of
every trajectory of a split (stride ``stride``), roll the model out ``H = 40`` steps from the true
past with the recorded inputs and disturbances, and average the squared error over windows,
steps and outputs **in the model's normalised units** (``z = (y - offset) / scale``, offset and
scale from the training trajectories, :class:`~surrogates.Normalizer`), or in min-max units
(each output divided by its range over the training trajectories, ``units="minmax"``):

.. math::

    \mathrm{MSE}_H = \frac{1}{|W| H n_y} \sum_{w \in W} \sum_{h=1}^{H}
        \lVert z(\hat y_w[t_w+h]) - z(y_w[t_w+h]) \rVert^2

Tables report ``MSE x 1e5`` like the paper's Tables 1-2. The same rollouts in **physical units**
(:func:`physical_errors`, :func:`format_physical`): per output, the root-mean-square error in the
output's own unit (K for temperatures, so a kelvin error is a °C error; W for powers) at chosen
steps of the horizon and over all of it.

Command line (:mod:`qpmpc.cli.surrogates`; ``qpmpc surrogates`` is the same)::

    python -m surrogates table DATASET.npz MODEL.pt [MODEL.pt ...] [--units minmax] [--per-output]
    python -m surrogates lag-study DATASET.npz --kind mlp --lags 1,1,1 1,5,5 --epochs 50
    python -m surrogates ensemble OUT.pt MEMBER.pt MEMBER.pt [MEMBER.pt ...]
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from surrogates.data import TrajectoryDataset
from surrogates.errors import SurrogateError
from surrogates.models import SurrogateConfig
from surrogates.training import TrainConfig, make_windows

__all__ = ["evaluate", "evaluation_table", "format_per_output", "format_physical", "format_table", "lag_study",
           "output_ranges", "per_output", "physical_errors", "plot_predictions", "rollout_errors", "rollout_mse"]


def output_ranges(dataset: TrajectoryDataset) -> np.ndarray:
    """``(ny,)`` range ``max - min`` of every output over the ``train`` trajectories (1 where constant)."""
    y = dataset.select("train").y
    rng = y.max(axis=(0, 1)) - y.min(axis=(0, 1))
    return np.where(rng > 0, rng, 1.0)


def _output_index(model: Any, outputs: Sequence[str | int] | None) -> np.ndarray:
    """Return the indices of ``outputs`` (names or indices of the model's outputs; ``None``: all)."""
    names = tuple(model.output_names_)
    if outputs is None:
        return np.arange(len(names))
    if isinstance(outputs, (str, int, np.integer)):
        outputs = [outputs]
    idx = []
    for o in outputs:
        if isinstance(o, str):
            if o not in names:
                raise SurrogateError(f"outputs: expected names among {list(names)}, received {o!r}")
            idx.append(names.index(o))
        elif isinstance(o, (int, np.integer)) and not isinstance(o, bool) and 0 <= o < len(names):
            idx.append(int(o))
        else:
            raise SurrogateError(f"outputs: expected output names or indices in [0, {len(names)}), received {o!r}")
    if not idx or len(set(idx)) != len(idx):
        raise SurrogateError(f"outputs: expected a non-empty list without repeats, received {list(outputs)!r}")
    return np.asarray(idx)


def rollout_errors(model: Any, dataset: TrajectoryDataset, horizon: int = 40, stride: int = 1, batch: int = 2048,
                   scale: np.ndarray | None = None) -> np.ndarray:
    """``(horizon, ny)`` mean squared rollout error per prediction step and output.

    Entry ``[h - 1, j]`` averages the squared error of output ``j`` at step ``h`` over all windows
    (same windows, units and ``scale`` as :func:`rollout_mse`, whose value is the mean of this
    array): the per-output breakdown and the growth of the error along the horizon.

    Examples
    --------
    >>> import numpy as np
    >>> from surrogates import Surrogate, SurrogateConfig, TrainConfig, TrajectoryDataset
    >>> y = np.cumsum(np.ones((2, 11, 1)), axis=1)
    >>> ds = TrajectoryDataset(y, np.ones((2, 10, 1)), np.zeros((2, 10, 0)), np.zeros((2, 11)), ("train", "val"),
    ...                        ("y",), ("u",), ())
    >>> m = Surrogate(SurrogateConfig("linear")).fit(ds, TrainConfig(progress=False))
    >>> rollout_errors(m, ds, horizon=5).shape
    (5, 1)
    """
    module = model._check_fitted()
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise SurrogateError(f"horizon: expected an integer >= 1, received {horizon!r}")
    names = (tuple(dataset.output_names), tuple(dataset.input_names), tuple(dataset.disturbance_names))
    want = (model.output_names_, model.input_names_, model.disturbance_names_)
    for what, got, exp in zip(("output_names", "input_names", "disturbance_names"), names, want):
        if got != exp:
            from cases.clock import CLOCK_SIGNALS

            hint = ("; add the clock signals to a dataset generated without them with surrogates.with_time_of_day"
                    if what == "disturbance_names" and any(n in CLOCK_SIGNALS and n not in got for n in exp) else "")
            raise SurrogateError(
                f"dataset.{what}: expected {list(exp)} (the model's signals), received {list(got)}{hint}"
            )
    w = make_windows(module, dataset.y, dataset.u, dataset.d, model.config.lags, int(horizon), stride=stride)
    factor = None
    if scale is not None:
        sc = np.asarray(scale, dtype=np.float64).reshape(-1)
        if sc.shape != (len(model.output_names_),) or not (np.isfinite(sc).all() and (sc > 0).all()):
            raise SurrogateError(f"scale: expected {len(model.output_names_)} positive finite values, received {sc}")
        factor = torch.as_tensor(model.normalizer_.y_scale / sc)
    total = torch.zeros(int(horizon), len(model.output_names_), dtype=torch.float64)
    with torch.no_grad():
        for s in range(0, w.count, batch):
            idx = torch.arange(s, min(s + batch, w.count))
            y_past, u_past, d_past, u, d, target = w.gather(idx)
            pred = module.rollout_normalized(y_past, u_past, d_past, u, d)
            err = pred.double() - target.double()
            if factor is not None:
                err = err * factor
            total += (err ** 2).sum(dim=0)
    return (total / w.count).numpy()


def rollout_mse(model: Any, dataset: TrajectoryDataset, horizon: int = 40, stride: int = 1, batch: int = 2048,
                scale: np.ndarray | None = None, outputs: Sequence[str | int] | None = None) -> float:
    """Normalised ``horizon``-step rollout MSE over every window of ``dataset`` (see the module docstring).

    ``scale`` (``(ny,)``, physical units) replaces the model's normalisation scale in the error,
    e.g. :func:`output_ranges` of the training trajectories for min-max units
    (``(y - min) / (max - min)``, offsets cancel in an error). ``outputs`` (names or indices)
    restricts the average to those outputs (default all); :func:`rollout_errors` gives the
    full per-step, per-output array.

    Examples
    --------
    >>> import numpy as np
    >>> from surrogates import Surrogate, SurrogateConfig, TrainConfig, TrajectoryDataset
    >>> y = np.cumsum(np.ones((2, 11, 1)), axis=1)
    >>> ds = TrajectoryDataset(y, np.ones((2, 10, 1)), np.zeros((2, 10, 0)), np.zeros((2, 11)), ("train", "val"),
    ...                        ("y",), ("u",), ())
    >>> m = Surrogate(SurrogateConfig("linear")).fit(ds, TrainConfig(progress=False))
    >>> rollout_mse(m, ds, horizon=5) < 1e-8
    True
    """
    model._check_fitted()
    idx = _output_index(model, outputs)
    return float(rollout_errors(model, dataset, horizon, stride, batch, scale)[:, idx].mean())


def _units_scale(dataset: TrajectoryDataset, units: str) -> np.ndarray | None:
    if units not in ("model", "minmax"):
        raise SurrogateError(f"units: expected 'model' or 'minmax', received {units!r}")
    return output_ranges(dataset) if units == "minmax" else None


def evaluate(model: Any, dataset: TrajectoryDataset, horizon: int = 40, stride: int = 1,
             units: str = "model", outputs: Sequence[str | int] | None = None) -> dict[str, float]:
    """``{split: MSE}`` for every split present in ``dataset`` (train, val, test order).

    ``units="model"``: the model's normalisation (z-score by default); ``"minmax"``: errors divided
    by each output's range over the dataset's training trajectories (:func:`output_ranges`).
    ``outputs``: average over these outputs only (names or indices; default all).
    """
    scale = _units_scale(dataset, units)
    out: dict[str, float] = {}
    for split in ("train", "val", "test"):
        if split in dataset.split:
            out[split] = rollout_mse(model, dataset.select(split), horizon, stride, scale=scale, outputs=outputs)
    return out


def per_output(model: Any, dataset: TrajectoryDataset, split: str = "test", horizon: int = 40, stride: int = 1,
               units: str = "model") -> dict[str, Any]:
    """Per-output and per-step breakdown of the rollout MSE on one split.

    Returns ``{"outputs": names, "errors": (horizon, ny) array`` (:func:`rollout_errors`)
    ``, "mse": overall MSE, "per_output": (ny,) MSE over steps, "share": (ny,) fraction of the
    summed error, "per_step": (horizon,) MSE over outputs}``.
    """
    scale = _units_scale(dataset, units)
    if split not in dataset.split:
        raise SurrogateError(f"split: expected one of {sorted(set(dataset.split))}, received {split!r}")
    e = rollout_errors(model, dataset.select(split), horizon, stride, scale=scale)
    po = e.mean(axis=0)
    tot = po.sum()
    return {"outputs": tuple(model.output_names_), "errors": e, "mse": float(e.mean()), "per_output": po,
            "share": po / tot if tot > 0 else np.zeros_like(po), "per_step": e.mean(axis=1)}


def physical_errors(model: Any, dataset: TrajectoryDataset, split: str = "test", horizon: int = 40,
                    stride: int = 1) -> dict[str, Any]:
    """Rollout errors of one split in physical units: per output, the RMSE in the output's unit.

    Same windows as :func:`rollout_errors`, with the error taken in the dataset's units (scale 1).

    Returns
    -------
    dict
        ``{"outputs": names, "units": units (the dataset's, "" when unknown), "rmse": (ny,) RMSE
        over the horizon, "rmse_step": (horizon, ny) RMSE at each step}``.

    Examples
    --------
    >>> import numpy as np
    >>> from surrogates import Surrogate, SurrogateConfig, TrainConfig, TrajectoryDataset
    >>> y = np.cumsum(np.ones((2, 11, 1)), axis=1)
    >>> ds = TrajectoryDataset(y, np.ones((2, 10, 1)), np.zeros((2, 10, 0)), np.zeros((2, 11)), ("train", "test"),
    ...                        ("y",), ("u",), (), units={"y": "K"})
    >>> m = Surrogate(SurrogateConfig("linear")).fit(ds, TrainConfig(progress=False))
    >>> r = physical_errors(m, ds, horizon=5)
    >>> r["units"], bool(r["rmse"][0] < 1e-4)
    (('K',), True)
    """
    if split not in dataset.split:
        raise SurrogateError(f"split: expected one of {sorted(set(dataset.split))}, received {split!r}")
    ones = np.ones(len(model.output_names_))
    e = rollout_errors(model, dataset.select(split), horizon, stride, scale=ones)
    units = tuple(str(dataset.units.get(n, "")) for n in model.output_names_)
    return {"outputs": tuple(model.output_names_), "units": units, "rmse": np.sqrt(e.mean(axis=0)),
            "rmse_step": np.sqrt(e)}


def format_physical(result: dict[str, Any], title: str = "", steps: Sequence[int] = (1, 10, 40)) -> str:
    """Markdown table of :func:`physical_errors`: one row per output, RMSE in its unit (powers in kW)."""
    e = result["rmse_step"]
    st = [h for h in steps if 1 <= h <= e.shape[0]]
    lines = [f"**{title}**", ""] if title else []
    lines += ["| Output | unit | RMSE | " + " | ".join(f"step {h}" for h in st) + " |",
              "|---|---|---|" + "---|" * len(st)]
    for j, (name, unit) in enumerate(zip(result["outputs"], result["units"])):
        f, u = (1e-3, "kW") if unit == "W" else (1.0, unit or "?")
        cells = [f"{result['rmse'][j] * f:.4g}"] + [f"{e[h - 1, j] * f:.4g}" for h in st]
        lines.append(f"| {name} | {u} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def format_per_output(result: dict[str, Any], title: str = "", steps: Sequence[int] = (1, 5, 10, 20, 40)) -> str:
    """Return a Markdown table of :func:`per_output`.

    One row per output (MSE x 1e5, share of the error, MSE at the prediction ``steps``), then the
    all-outputs row.
    """
    e = result["errors"]
    H = e.shape[0]
    st = [h for h in steps if 1 <= h <= H]
    lines = [f"**{title}**", ""] if title else []
    lines += ["| Output | MSE (x1e-5) | share | " + " | ".join(f"step {h}" for h in st) + " |",
              "|---|---|---|" + "---|" * len(st)]
    for j, name in enumerate(result["outputs"]):
        cells = [f"{result['per_output'][j] * 1e5:.4g}", f"{100 * result['share'][j]:.1f} %"]
        cells += [f"{e[h - 1, j] * 1e5:.4g}" for h in st]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    cells = [f"{result['mse'] * 1e5:.4g}", "100 %"] + [f"{result['per_step'][h - 1] * 1e5:.4g}" for h in st]
    lines.append("| all outputs | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def format_table(rows: Sequence[tuple[str, dict[str, float]]], title: str = "", first: str = "Model") -> str:
    """Markdown table ``| first | Train MSE | Val MSE | Test MSE |`` with MSE x 1e5 (as the paper)."""
    lines = [f"**{title}**", ""] if title else []
    lines += [f"| {first} | Train MSE (x1e-5) | Val MSE (x1e-5) | Test MSE (x1e-5) |", "|---|---|---|---|"]
    for name, res in rows:
        cells = [f"{res[s] * 1e5:.4g}" if s in res else "-" for s in ("train", "val", "test")]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def lag_study(
    dataset: TrajectoryDataset,
    config: SurrogateConfig,
    lags_grid: Sequence[tuple[int, int, int]],
    training: TrainConfig,
    horizon: int = 40,
    stride: int = 1,
) -> list[tuple[str, dict[str, float]]]:
    """Train ``config`` with every lag triple of ``lags_grid`` and evaluate it (the paper's Table 2)."""
    from surrogates.surrogate import Surrogate

    rows = []
    for lags in lags_grid:
        m = Surrogate(replace(config, lags=(*lags,))).fit(dataset, training)
        rows.append((str(tuple(lags)), evaluate(m, dataset, horizon, stride)))
    return rows


def plot_predictions(
    model: Any,
    dataset: TrajectoryDataset,
    trajectory: int = 0,
    output: int | str = 0,
    horizon: int = 50,
    every: int = 24,
    path: str | Path | None = None,
) -> Any:
    """Plot ``horizon``-step predictions started every ``every`` steps against the emulator.

    Like the paper's prediction figure: the emulator's output (black), each rollout (orange) from
    its starting point, and the outdoor temperature below when ``TDryBul`` is a disturbance.
    Needs matplotlib; returns the figure (saved to ``path`` when given).
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:
        raise SurrogateError("plot_predictions needs matplotlib: pip install matplotlib") from exc
    j = dataset.output_names.index(output) if isinstance(output, str) else int(output)
    p, q, r = model.config.lags
    y, u, d = dataset.y[trajectory], dataset.u[trajectory], dataset.d[trajectory]
    T = dataset.n_steps
    hours = (dataset.time_s[trajectory] - dataset.time_s[trajectory, 0]) / 3600.0
    has_t = "TDryBul" in dataset.disturbance_names
    fig, axes = plt.subplots(2 if has_t else 1, 1, sharex=True, figsize=(10, 5), squeeze=False)
    ax = axes[0, 0]
    ax.plot(hours, y[:, j], "k-", lw=1.2, label="emulator")
    first = True
    for t in range(max(p, q, r) - 1, T - horizon + 1, every):
        pred = model.predict(y[t - p + 1:t + 1], u[t - q + 1:t], d[t - r + 1:t], u[t:t + horizon], d[t:t + horizon])
        ax.plot(hours[t:t + horizon + 1], np.concatenate([[y[t, j]], pred[:, j]]), color="tab:orange", lw=1,
                label=f"{horizon}-step prediction" if first else None)
        first = False
    ax.set_ylabel(f"{dataset.output_names[j]} [{dataset.units.get(dataset.output_names[j], '')}]")
    ax.legend(loc="best")
    if has_t:
        k = dataset.disturbance_names.index("TDryBul")
        axes[1, 0].plot(hours[:-1], d[:, k], "r-", lw=1)
        axes[1, 0].set_ylabel("TDryBul [K]")
    axes[-1, 0].set_xlabel("hours from trajectory start")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig


def evaluation_table(dataset: TrajectoryDataset, models: Sequence[Any], horizon: int = 40, stride: int = 1,
                     units: str = "model", outputs: Sequence[str | int] | None = None, *,
                     physical: bool = True) -> str:
    """Return the Markdown table (:func:`format_table`) of :func:`evaluate` for fitted ``models`` on ``dataset``.

    It is followed (``physical=True``) by each model's RMSE per output in physical units on the test split
    (:func:`format_physical`).

    The ``table`` command of ``python -m surrogates`` and ``qpmpc evaluate``; ``outputs``
    restricts the MSE to those outputs (named in the title).
    """
    rows = [(f"{m.config.kind} {m.config.lags}", evaluate(m, dataset, horizon, stride, units, outputs)) for m in models]
    title = f"{horizon}-step rollout MSE ({units} units), {dataset.metadata.get('case', '')}"
    if outputs is not None and models:
        names = tuple(models[0].output_names_)
        title += f", outputs {', '.join(names[i] for i in _output_index(models[0], outputs))}"
    table = format_table(rows, title)
    split = "test" if "test" in dataset.split else ("val" if "val" in dataset.split else None)
    if not physical or split is None:
        return table
    parts = [table]
    for m in models:
        r = physical_errors(m, dataset, split, horizon, stride)
        parts.append(format_physical(r, f"{m.config.kind} {m.config.lags}: {horizon}-step rollout RMSE on {split}, "
                                        "physical units", steps=(1, max(1, horizon // 4), horizon)))
    return "\n\n".join(parts)
