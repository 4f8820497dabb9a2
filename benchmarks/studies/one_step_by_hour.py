"""Where a surrogate's one-step error sits in the day: squared one-step errors (min-max units)
of a split, by output and by the hour of the predicted step's start.

    .venv/bin/python benchmarks/studies/one_step_by_hour.py MODEL.pt DATASET.npz [--split test] [--outputs NAME ...]

A dataset without the model's clock disturbances gets them added (``surrogates.with_time_of_day``).
Prints the one-step min-max MSE (x1e-5) per output, then for the chosen outputs (default: the
three with the largest error) and for all outputs together the share of the error in each hour.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the repository root

from cases.clock import CLOCK_SIGNALS  # noqa: E402
from surrogates import TrajectoryDataset, load, with_time_of_day  # noqa: E402
from surrogates.evaluate import output_ranges  # noqa: E402
from surrogates.training import make_windows  # noqa: E402


def one_step_errors(model, dataset: TrajectoryDataset, split: str) -> tuple[np.ndarray, np.ndarray]:
    """``(windows, ny)`` squared one-step errors in min-max units of ``split``, and each predicted step's start (s)."""
    import torch

    module = model._check_fitted()
    part = dataset.select(split)
    w = make_windows(module, part.y, part.u, part.d, model.config.lags, 1, stride=1)
    with torch.no_grad():
        y_past, u_past, d_past, u, d, target = w.gather()
        pred = module.rollout_normalized(y_past, u_past, d_past, u, d)
    scale = model.normalizer_.y_scale / output_ranges(dataset)
    err = ((pred.double() - target.double())[:, 0, :].numpy() * scale) ** 2
    return err, part.time_s[w.k.numpy(), w.t.numpy()]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("model", type=Path)
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--split", default="test")
    ap.add_argument("--outputs", nargs="*", default=None, help="outputs to split by hour (default: the 3 largest)")
    a = ap.parse_args(argv)
    model = load(a.model)
    ds = TrajectoryDataset.load(a.dataset)
    clock = [n for n in model.disturbance_names_ if n in CLOCK_SIGNALS]
    if clock:
        ds = with_time_of_day(ds, clock)
    err, start = one_step_errors(model, ds, a.split)
    hour = ((start % 86400.0) // 3600.0).astype(int)
    names = list(model.output_names_)
    mse = err.mean(axis=0)
    print(f"one-step min-max MSE (x1e-5), {a.split} split, {err.shape[0]} windows: "
          + ", ".join(f"{n} {1e5 * v:.1f}" for n, v in zip(names, mse)))
    unknown = [n for n in (a.outputs or []) if n not in names]
    if unknown:
        raise SystemExit(f"--outputs: expected names among {names}, received unknown {unknown}")
    chosen = a.outputs or [names[j] for j in np.argsort(mse)[::-1][:3]]

    def shares(e: np.ndarray) -> str:
        by = np.array([e[hour == h].sum() for h in range(24)]) / max(e.sum(), 1e-300)
        return " ".join(f"{h:02d}h {100 * v:.0f}%" for h, v in enumerate(by) if v >= 0.02)

    for n in chosen:
        print(f"{n}: {shares(err[:, names.index(n)])}")
    print(f"all outputs: {shares(err.sum(axis=1))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
