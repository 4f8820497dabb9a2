"""``qpmpc train`` and ``qpmpc evaluate``: surrogates (Linear / MLP / LSTM with lags) on a dataset."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from qpmpc.cli._common import (
    add_case_arguments,
    add_command,
    fmt,
    load_case_arguments,
    nonnegative_float,
    nonnegative_int,
    positive_float,
    positive_int,
)

__all__ = ["register"]

_KINDS = ("linear", "mlp", "lstm")
_EVAL_HORIZON = 40  # the paper's "average prediction error for 40 steps"

_TRAIN_EPILOG = """\
Linear models are fitted by least squares unless --adam is given. The printed metric is the
paper's: the mean squared error of --eval-horizon-step rollouts from every window start of the
val and test trajectories, in the model's normalised units (surrogates.evaluate).

examples:
  qpmpc train --data data/bestest_air --kind linear --lags 1 5 5 --out models/linear.pt
  qpmpc train --data data/bestest_air --kind mlp --lags 1 5 5 --epochs 1000 --rollout-horizon 10
"""

_EVALUATE_EPILOG = """\
Prints a Markdown table (MSE x 1e5, as the paper's Tables 1-2), one row per model; the same as
`qpmpc surrogates table` (python -m surrogates table).

examples:
  qpmpc evaluate --data data/bestest_air models/linear.pt models/mlp.pt
  qpmpc evaluate --data data/bestest_air models/mlp.pt --horizon 40 --plot mlp.png
"""


def _model_defaults() -> dict[str, Any]:
    """Return ``SurrogateConfig`` / ``TrainConfig`` defaults, without importing torch to build the parser.

    tests/qpmpc/test_cli.py checks that they agree.
    """
    return {"kind": "mlp", "lags": (1, 1, 1), "hidden": 256, "layers": 4, "lstm_hidden": 256,
            "normalization": "standard", "epochs": 1000, "lr": 1e-3, "batch_size": 256, "rollout_horizon": 1,
            "patience": 50, "weight_decay": 0.0, "ridge": 1e-8, "device": "auto", "seed": 0}


def register(sub: Any) -> None:
    m = _model_defaults()
    t = add_command(
        sub, "train", handler=_train,
        help="fit a Linear / MLP / LSTM surrogate on a dataset",
        description="Fit a surrogate (normalisation on the train trajectories, early stopping on val), "
                    "save it and print its val/test rollout MSE.",
        epilog=_TRAIN_EPILOG,
    )
    t.add_argument("--data", required=True, metavar="PATH",
                   help="dataset folder from qpmpc collect (its dataset.npz) or a dataset .npz file")
    t.add_argument("--kind", choices=_KINDS, default=m["kind"], help="model family")
    t.add_argument("--lags", type=positive_int, nargs=3, default=list(m["lags"]), metavar=("P", "Q", "R"),
                   help="lagged outputs, inputs and disturbances (the paper's M_x, M_u, M_d)")
    t.add_argument("--hidden", type=positive_int, default=m["hidden"], help="width of the MLP layers")
    t.add_argument("--layers", type=positive_int, default=m["layers"], help="hidden layers of the MLP")
    t.add_argument("--lstm-hidden", type=positive_int, default=m["lstm_hidden"], help="LSTM hidden/cell size")
    t.add_argument("--normalization", choices=("standard", "minmax"), default=m["normalization"],
                   help="per-signal normalisation fitted on the train trajectories")
    t.add_argument("--absolute", action="store_true",
                   help="predict y[t+1] itself instead of the increment y[t+1] - y[t]")
    t.add_argument("--epochs", type=positive_int, default=m["epochs"], help="maximum epochs (paper: 1000)")
    t.add_argument("--lr", type=positive_float, default=m["lr"], help="Adam learning rate")
    t.add_argument("--batch-size", type=positive_int, default=m["batch_size"], help="windows per mini-batch")
    t.add_argument("--rollout-horizon", type=positive_int, default=m["rollout_horizon"], metavar="H",
                   help="steps of the training loss (1: one-step)")
    t.add_argument("--val-horizon", type=positive_int, default=None, metavar="H",
                   help="steps of the early-stopping loss (default: --rollout-horizon)")
    t.add_argument("--patience", type=nonnegative_int, default=m["patience"],
                   help="stop after this many epochs without a val improvement (0: never stop early)")
    t.add_argument("--weight-decay", type=nonnegative_float, default=m["weight_decay"], help="Adam weight decay")
    t.add_argument("--windows-per-epoch", type=positive_int, default=None, metavar="N",
                   help="sample this many training windows per epoch (default: all)")
    t.add_argument("--adam", action="store_true", help="train a linear model with Adam instead of least squares")
    t.add_argument("--ridge", type=nonnegative_float, default=m["ridge"],
                   help="Tikhonov weight of the least-squares fit (normalised units)")
    t.add_argument("--device", choices=("auto", "cpu", "cuda"), default=m["device"],
                   help="auto: CUDA when available, else CPU")
    t.add_argument("--seed", type=int, default=m["seed"], help="seed of the initialisation and the shuffling")
    t.add_argument("--eval-horizon", type=positive_int, default=_EVAL_HORIZON, metavar="H",
                   help="steps of the printed val/test rollout MSE")
    t.add_argument("--out", default=None, metavar="FILE.pt",
                   help="where to save the model (default: models/<kind>_<P>-<Q>-<R>.pt beside the dataset)")
    t.add_argument("--time-of-day", action="store_true",
                   help="add the clock disturbances tod_sin, tod_cos (cases.clock) to a dataset recorded without them")
    t.add_argument("--quiet", action="store_true", help="no per-epoch progress on stderr")
    add_case_arguments(t, emulator=False, name=False)

    e = add_command(
        sub, "evaluate", handler=_evaluate,
        help="rollout-MSE table of saved surrogates on a dataset",
        description="Evaluate saved surrogates on every split of a dataset: mean squared error of multi-step "
                    "rollouts from every window start, and optionally plot their predictions.",
        epilog=_EVALUATE_EPILOG,
    )
    e.add_argument("models", nargs="+", metavar="MODEL.pt", help="saved models (qpmpc train --out)")
    e.add_argument("--data", required=True, metavar="PATH",
                   help="dataset folder from qpmpc collect (its dataset.npz) or a dataset .npz file")
    e.add_argument("--horizon", type=positive_int, default=_EVAL_HORIZON, metavar="H", help="rollout steps")
    add_case_arguments(e, emulator=False, name=False)
    e.add_argument("--stride", type=positive_int, default=1, help="distance between window starts")
    e.add_argument("--units", choices=("model", "minmax"), default="model",
                   help="model: each model's normalisation; minmax: errors divided by each output's range over "
                        "the train trajectories")
    e.add_argument("--plot", default=None, metavar="PNG",
                   help="plot --horizon-step predictions against the data (several models: PNG_<model>.png)")
    e.add_argument("--plot-split", choices=("train", "val", "test"), default=None,
                   help="split of the plotted trajectory (default: test, else the first split present)")
    e.add_argument("--plot-trajectory", type=nonnegative_int, default=0, metavar="K",
                   help="trajectory of that split to plot")
    e.add_argument("--plot-output", default="0", metavar="NAME_OR_INDEX", help="output to plot")
    e.add_argument("--plot-every", type=positive_int, default=24, metavar="STEPS",
                   help="start a prediction every this many steps")


# ------------------------------------------------------------------------------------ helpers
def _dataset(ap: argparse.ArgumentParser, text: str) -> Any:
    """Load the dataset at ``--data`` (a collect folder or an ``.npz``), or a usage error."""
    from surrogates.data import TrajectoryDataset
    from surrogates.errors import SurrogateError

    path = Path(text)
    if path.is_dir():
        if not (path / "dataset.npz").is_file():
            unfinished = (path / "generation.json").exists()
            hint = " (an unfinished qpmpc collect run? rerun it to finish)" if unfinished else ""
            ap.error(f"--data: expected a folder with dataset.npz or a dataset .npz file, received {text!r}, "
                     f"a folder without dataset.npz{hint}")
        path = path / "dataset.npz"
    elif not path.is_file():
        ap.error(f"--data: expected a folder with dataset.npz or a dataset .npz file, received {text!r} (not found)")
    try:
        return TrajectoryDataset.load(path)
    except (SurrogateError, OSError, ValueError, KeyError) as exc:
        ap.error(f"--data: expected a dataset written by qpmpc collect, cannot read {str(path)!r}: {exc}")


def _check_horizon(ap: argparse.ArgumentParser, flag: str, horizon: int, lags: tuple[int, ...], steps: int) -> None:
    most = steps - max(lags) + 1
    if horizon > most:
        ap.error(f"{flag}: expected at most {most} (trajectories of {steps} steps minus max(lags) - 1 = "
                 f"{max(lags) - 1}), received {horizon}")


# -------------------------------------------------------------------------------------- train
def _train(args: argparse.Namespace) -> int:
    ap: argparse.ArgumentParser = args.parser
    lags = tuple(args.lags)
    if args.adam and args.kind != "linear":
        ap.error(f"--adam: only applies to --kind linear (the others always train with Adam), "
                 f"received --kind {args.kind}")
    out = Path(args.out) if args.out is not None else None
    if out is not None and out.is_dir():
        ap.error(f"--out: expected a file path such as model.pt, received the folder {args.out!r}")
    load_case_arguments(args, ap)  # a dataset of a case of your own names it
    ds = _dataset(ap, args.data)
    if args.time_of_day:
        from surrogates.data import with_time_of_day

        ds = with_time_of_day(ds)
    if "train" not in ds.split:
        ap.error(f"--data: expected trajectories labelled train, received labels {sorted(set(ds.split))}")
    for flag, h in (("--rollout-horizon", args.rollout_horizon), ("--val-horizon", args.val_horizon),
                    ("--eval-horizon", args.eval_horizon)):
        if h is not None:
            _check_horizon(ap, flag, h, lags, ds.n_steps)

    from surrogates.errors import SurrogateError
    from surrogates.evaluate import rollout_mse
    from surrogates.models import SurrogateConfig
    from surrogates.surrogate import Surrogate
    from surrogates.training import TrainConfig

    try:
        cfg = SurrogateConfig(args.kind, lags=lags, hidden=args.hidden, layers=args.layers,
                              lstm_hidden=args.lstm_hidden, predict_delta=not args.absolute,
                              normalization=args.normalization, seed=args.seed)
        tc = TrainConfig(epochs=args.epochs, lr=args.lr, batch_size=args.batch_size,
                         rollout_horizon=args.rollout_horizon, val_horizon=args.val_horizon,
                         patience=args.patience or None, weight_decay=args.weight_decay,
                         windows_per_epoch=args.windows_per_epoch, seed=args.seed, device=args.device,
                         progress=not args.quiet, closed_form=not args.adam, ridge=args.ridge)
        model = Surrogate(cfg).fit(ds, tc)
    except SurrogateError as exc:
        msg = str(exc)
        if msg.startswith("device:"):
            ap.error(f"--device: {msg.split(':', 1)[1].strip()}")
        ap.error(msg)
    except KeyboardInterrupt:
        print(f"\n{ap.prog}: interrupted, nothing saved", file=sys.stderr)
        return 130
    if out is None:
        base = Path(args.data) if Path(args.data).is_dir() else Path(args.data).parent
        out = base / "models" / f"{args.kind}_{lags[0]}-{lags[1]}-{lags[2]}.pt"
    path = model.save(out)
    h = model.history_
    detail = ("least squares" if h.method == "least-squares" else
              f"{h.method}, {len(h.train_loss)} epochs, best epoch {h.best_epoch}"
              + (", stopped early" if h.stopped_early else ""))
    print(f"trained {args.kind} {lags} on {ds.split.count('train')} train trajectories in {h.seconds:.1f} s "
          f"({detail}, {h.device})")
    mse = {s: (rollout_mse(model, ds.select(s), args.eval_horizon) if s in ds.split else None) for s in ("val", "test")}
    print(f"{args.eval_horizon}-step rollout MSE (model units): val {fmt(mse['val'], '-')}, "
          f"test {fmt(mse['test'], '-')}")
    print(f"model: {path}")
    return 0


# ----------------------------------------------------------------------------------- evaluate
def _evaluate(args: argparse.Namespace) -> int:
    ap: argparse.ArgumentParser = args.parser
    for text in args.models:
        if not Path(text).is_file():
            ap.error(f"MODEL.pt: expected a model file saved by qpmpc train, received {text!r} (not found)")
    load_case_arguments(args, ap)  # a dataset of a case of your own names it
    ds = _dataset(ap, args.data)

    from surrogates.errors import SurrogateError
    from surrogates.evaluate import evaluation_table
    from surrogates.persist import load

    models = []
    for text in args.models:
        try:
            models.append(load(text))
        except Exception as exc:  # noqa: BLE001 - any unreadable file is a bad argument
            ap.error(f"MODEL.pt: expected a model file saved by qpmpc train, cannot read {text!r}: {exc}")
    from cases.clock import CLOCK_SIGNALS

    clock = [n for m in models for n in m.disturbance_names_ if n in CLOCK_SIGNALS and n not in ds.disturbance_names]
    if clock:  # derived from the recorded times: added as the models were trained (qpmpc train --time-of-day)
        from surrogates.data import with_time_of_day

        ds = with_time_of_day(ds, list(dict.fromkeys(clock)))
    for m in models:
        _check_horizon(ap, "--horizon", args.horizon, m.config.lags, ds.n_steps)
    try:
        print(evaluation_table(ds, models, args.horizon, args.stride, args.units))
    except SurrogateError as exc:  # e.g. a model of other signals than the dataset's
        ap.error(str(exc))
    if args.plot is not None:
        return _plot(args, ds, models)
    return 0


def _plot(args: argparse.Namespace, ds: Any, models: list[Any]) -> int:
    ap: argparse.ArgumentParser = args.parser
    from surrogates.errors import SurrogateError
    from surrogates.evaluate import plot_predictions

    split = args.plot_split or ("test" if "test" in ds.split else ds.split[0])
    if split not in ds.split:
        ap.error(f"--plot-split: expected a split of this dataset {sorted(set(ds.split))}, received {split!r}")
    part = ds.select(split)
    if args.plot_trajectory >= part.n_trajectories:
        ap.error(f"--plot-trajectory: expected an index below {part.n_trajectories} (trajectories in "
                 f"{split}), received {args.plot_trajectory}")
    output: int | str = args.plot_output
    if str(output).isdigit():
        output = int(output)
        if output >= len(ds.output_names):
            ap.error(f"--plot-output: expected an index below {len(ds.output_names)} or one of "
                     f"{list(ds.output_names)}, received {args.plot_output!r}")
    elif output not in ds.output_names:
        ap.error(f"--plot-output: expected an index or one of {list(ds.output_names)}, received {args.plot_output!r}")
    target = Path(args.plot)
    target.parent.mkdir(parents=True, exist_ok=True)
    for text, m in zip(args.models, models, strict=True):
        name = f"{target.stem}_{Path(text).stem}{target.suffix or '.png'}"
        path = target if len(models) == 1 else target.with_name(name)
        try:
            fig = plot_predictions(m, part, trajectory=args.plot_trajectory, output=output, horizon=args.horizon,
                                   every=args.plot_every, path=path)
        except SurrogateError as exc:  # matplotlib missing
            print(f"{ap.prog}: error: {exc}", file=sys.stderr)
            return 1
        import matplotlib.pyplot as plt

        plt.close(fig)
        print(f"plot: {path}")
    return 0
