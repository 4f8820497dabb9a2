"""``qpmpc surrogates table | lag-study | ensemble`` (also ``python -m surrogates ...``)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from qpmpc.cli._common import Formatter, add_command, positive_int

__all__ = ["main", "register", "register_commands"]

_LAG_GRID = [(1, 1, 1), (1, 1, 5), (1, 5, 1), (5, 1, 1), (1, 5, 5), (5, 1, 5), (5, 5, 1), (5, 5, 5)]


def _lags(s: str) -> tuple[int, int, int]:
    try:
        parts = tuple(int(v) for v in s.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected p,q,r, received {s!r}") from None
    if len(parts) != 3 or min(parts) < 1:
        raise argparse.ArgumentTypeError(f"expected p,q,r, received {s!r}")
    return parts


def register(sub: Any) -> None:
    """``qpmpc surrogates``: the command group of :func:`register_commands`."""
    g = add_command(
        sub, "surrogates", handler=None,
        help="surrogate studies: rollout-MSE table, lag study, ensembles (python -m surrogates)",
        description="Surrogate studies on datasets of qpmpc collect: evaluation tables with per-output "
                    "breakdowns, lag studies and ensembles of saved models.",
        epilog="examples:\n  qpmpc surrogates table data/bestest_air/dataset.npz models/mlp.pt --per-output\n"
               "  qpmpc surrogates ensemble models/ens.pt models/mlp-s0.pt models/mlp-s1.pt",
    )
    register_commands(g.add_subparsers(dest="surrogates_command", required=True, metavar="command"))


def register_commands(sub: Any) -> None:
    """Add ``table``, ``lag-study`` and ``ensemble`` to ``sub``."""
    t = add_command(sub, "table", handler=_table, help="evaluate saved models on a dataset",
                    description="Rollout-MSE table (x 1e5) of saved models on every split of a dataset.",
                    epilog="example:\n  table data/bestest_air/dataset.npz models/linear.pt --units minmax")
    t.add_argument("dataset", help="dataset .npz (qpmpc collect)")
    t.add_argument("models", nargs="+", help="saved models (qpmpc train)")
    t.add_argument("--horizon", type=positive_int, default=40, help="rollout steps")
    t.add_argument("--stride", type=positive_int, default=1, help="distance between window starts")
    t.add_argument("--units", choices=("model", "minmax"), default="model", help="error units")
    t.add_argument("--outputs", nargs="+", default=None, help="average over these outputs only (names)")
    t.add_argument("--per-output", action="store_true",
                   help="also print each model's per-output / per-step breakdown on --split")
    t.add_argument("--split", default="test", help="split of the --per-output breakdown")
    s = add_command(sub, "lag-study", handler=_lag_study, help="train one model per lag triple and tabulate",
                    description="Train one surrogate per lag triple (M_x, M_u, M_d) and tabulate their "
                                "rollout MSE.",
                    epilog="example:\n  lag-study data/bestest_air/dataset.npz --kind mlp --lags 1,1,1 1,5,5 "
                           "--epochs 50")
    s.add_argument("dataset", help="dataset .npz (qpmpc collect)")
    s.add_argument("--kind", default="mlp", choices=("linear", "mlp", "lstm"), help="model family")
    s.add_argument("--lags", type=_lags, nargs="+", default=list(_LAG_GRID), metavar="P,Q,R",
                   help="lag triples (default: the paper's grid of 1s and 5s)")
    s.add_argument("--epochs", type=positive_int, default=1000, help="maximum epochs")
    s.add_argument("--batch-size", type=positive_int, default=256, help="windows per mini-batch")
    s.add_argument("--rollout-horizon", type=positive_int, default=1, help="steps of the training loss")
    s.add_argument("--patience", type=int, default=50, help="early-stopping patience (epochs)")
    s.add_argument("--horizon", type=positive_int, default=40, help="rollout steps of the table")
    s.add_argument("--stride", type=positive_int, default=1, help="distance between window starts")
    s.add_argument("--seed", type=int, default=0, help="seed of every model")
    e = add_command(sub, "ensemble", handler=_ensemble,
                    help="merge saved linear/MLP models into one (surrogates.ensemble) and save it",
                    description="Merge saved linear/MLP surrogates of the same kind, lags and dataset into one "
                                "ensemble surrogate (surrogates.ensemble) and save it.",
                    epilog="example:\n  ensemble models/ens.pt models/mlp-s0.pt models/mlp-s1.pt")
    e.add_argument("out", help="path of the merged model")
    e.add_argument("members", nargs="+", help="two or more saved models of the same kind, lags and dataset")


def _ensemble(a: argparse.Namespace) -> int:
    from surrogates.ensemble import ensemble
    from surrogates.persist import load

    merged = ensemble([load(path) for path in a.members])
    path = merged.save(a.out)
    print(f"{path}: ensemble of {len(a.members)} {merged.config.kind} {merged.config.lags} surrogates "
          f"(hidden {merged.config.hidden})")
    return 0


def _table(a: argparse.Namespace) -> int:
    from surrogates.data import TrajectoryDataset
    from surrogates.evaluate import evaluation_table, format_per_output, per_output
    from surrogates.persist import load

    ds = TrajectoryDataset.load(a.dataset)
    models = [load(path) for path in a.models]
    print(evaluation_table(ds, models, a.horizon, a.stride, a.units, a.outputs))
    if a.per_output:
        for path, m in zip(a.models, models, strict=True):
            res = per_output(m, ds, a.split, a.horizon, a.stride, a.units)
            print()
            print(format_per_output(res, f"{m.config.kind} {m.config.lags} ({Path(path).name}), {a.split}, "
                                         f"{a.units} units: per-output {a.horizon}-step rollout MSE"))
    return 0


def _lag_study(a: argparse.Namespace) -> int:
    from surrogates.data import TrajectoryDataset
    from surrogates.evaluate import format_table, lag_study
    from surrogates.models import SurrogateConfig
    from surrogates.training import TrainConfig

    ds = TrajectoryDataset.load(a.dataset)
    cfg = SurrogateConfig(a.kind, seed=a.seed)
    tc = TrainConfig(epochs=a.epochs, batch_size=a.batch_size, rollout_horizon=a.rollout_horizon,
                     patience=a.patience, seed=a.seed)
    rows = lag_study(ds, cfg, a.lags, tc, a.horizon, a.stride)
    print(format_table(rows, f"{a.kind} lag study, {a.horizon}-step rollout MSE", first="(M_x, M_u, M_d)"))
    return 0


def main(argv: Sequence[str] | None = None, *, prog: str = "python -m surrogates") -> int:
    """``python -m surrogates``: the commands of ``qpmpc surrogates`` under another name.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments after the program name (default: ``sys.argv[1:]``).
    prog : str
        Program name in usage and error messages.

    Returns
    -------
    int
        Exit code (usage errors exit 2).
    """
    ap = argparse.ArgumentParser(prog=prog, description="Surrogate studies: evaluation tables, lag studies, "
                                 "ensembles (the same as qpmpc surrogates).", formatter_class=Formatter)
    register_commands(ap.add_subparsers(dest="surrogates_command", required=True, metavar="command"))
    args = ap.parse_args(None if argv is None else list(argv))
    return int(args.handler(args))
