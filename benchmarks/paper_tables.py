"""Reproduce the paper's surrogate accuracy tables on the embedded emulators.

* Table 1 (``bestest_air``): Linear / MLP / LSTM, 40-step rollout MSE on train/val/test.
* Table 2 (``multizone_office_simple_air``): MLP over the lag grid ``(M_x, M_u, M_d)``.

Metric: :func:`surrogates.rollout_mse` -- 40-step rollouts from every window start, squared
error averaged over windows, steps and outputs in the model's normalised units
(``z = (y - mean) / std`` per output, mean and std over the training trajectories), reported
x 1e5 as in the paper, and again in min-max units (each output divided by its range over the
training trajectories). The paper does not state its normalisation; the min-max figures of our
Linear and MLP models land on the paper's, which suggests min-max is what it used.

Usage (datasets from :func:`surrogates.generate_dataset`)::

    nice -n 19 taskset -c 1 .venv/bin/python benchmarks/paper_tables.py generate bestest_air 120 500 DATA_B
    nice -n 19 taskset -c 1 .venv/bin/python benchmarks/paper_tables.py generate \
        multizone_office_simple_air 600 1000 DATA_MZ
    nice -n 19 taskset -c 1 .venv/bin/python benchmarks/paper_tables.py table1 DATA/dataset.npz \
        --epochs 1000 --output table1.csv
    nice -n 19 taskset -c 1 .venv/bin/python benchmarks/paper_tables.py table2 DATA/dataset.npz --epochs 1000
    nice -n 19 taskset -c 1 .venv/bin/python benchmarks/paper_tables.py ensembles DATA/dataset.npz A=a.pt B=b.pt C=c.pt

Paper settings are the defaults (1000 epochs, Adam 1e-3, MLP 4x256 tanh, LSTM 256 with 2x256
encoder/decoder); ``--epochs``, ``--windows-per-epoch`` and ``--horizon-*`` reduce the cost.
Every trained model is saved next to ``--models`` for ``python -m surrogates table``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import torch
from render import read_csv, to_csv  # noqa: E402  (benchmarks/render.py, beside this script)

from surrogates import (
    GenerationConfig,
    Normalizer,
    Surrogate,
    SurrogateConfig,
    TrainConfig,
    TrajectoryDataset,
    format_table,
    generate_dataset,
    load,
    with_time_of_day,
)
from surrogates.evaluate import output_ranges, rollout_errors
from surrogates.training import make_windows, resolve_device, train

GRID = [(1, 1, 1), (1, 1, 5), (1, 5, 1), (5, 1, 1), (1, 5, 5), (5, 1, 5), (5, 5, 1), (5, 5, 5)]


def _f(v: float | None) -> str:
    """An MSE in x1e-5 with 4 significant digits, '' when absent."""
    return f"{v * 1e5:.4g}" if v is not None else ""


def _append_output(path: str, header: list[str], rows: list[list[str]], block: str) -> None:
    """``--output``: append ``rows`` to a CSV file (header written when the file is new), or ``block`` to any other."""
    out = Path(path)
    if out.suffix != ".csv":
        with out.open("a", encoding="utf-8") as fh:
            fh.write(block + "\n")
        return
    if out.exists() and out.stat().st_size:
        have = read_csv(out)[0]
        if have != header:
            raise SystemExit(f"--output {path}: expected the columns {header} in the existing file, found {have}")
        text = to_csv(header, rows).split("\n", 1)[1]
    else:
        text = to_csv(header, rows)
    with out.open("a", encoding="utf-8") as fh:
        fh.write(text)


def _temperatures(ds: TrajectoryDataset) -> list[str]:
    """Outputs in K: the zone temperatures (and the AHU supply temperature), the paper's state vector."""
    return [n for n in ds.output_names if ds.units.get(n) == "K"]


def _train_config(ds: TrajectoryDataset, H: int, a: argparse.Namespace) -> TrainConfig:
    weights = None
    if a.weights == "minmax":  # (std / range)^2: the z-score training loss weighted like the min-max metric
        tr = ds.select("train")
        norm = Normalizer.fit(tr.y, tr.u, tr.d, "standard")
        weights = tuple(float(v) for v in (norm.y_scale / output_ranges(ds)) ** 2)
    return TrainConfig(epochs=a.epochs, lr=a.lr, batch_size=a.batch_size, rollout_horizon=H, patience=a.patience,
                       val_horizon=a.val_horizon, windows_per_epoch=a.windows_per_epoch, seed=a.seed,
                       progress=a.progress, lr_schedule=a.lr_schedule, lr_min=a.lr_min, lr_step=a.lr_step,
                       lr_gamma=a.lr_gamma, grad_clip=a.grad_clip, horizon_warmup=a.horizon_warmup,
                       weight_decay=a.weight_decay, output_weights=weights)


def _finetune(ds: TrajectoryDataset, kind: str, lags: tuple[int, int, int], tc: TrainConfig,
              path: str, minmax_weights: bool = False) -> Surrogate:
    """Continue training the saved model ``path`` (its config, normalisation and weights) with ``tc``."""
    m = load(path)
    if m.config.kind != kind or m.config.lags != tuple(lags):
        raise SystemExit(
            f"--init: expected a {kind} {tuple(lags)} model, received {m.config.kind} {m.config.lags} ({path})"
        )
    for field, have, want in (("output_names", m.output_names_, ds.output_names),
                              ("input_names", m.input_names_, ds.input_names),
                              ("disturbance_names", m.disturbance_names_, ds.disturbance_names)):
        if tuple(have) != tuple(want):
            raise SystemExit(f"--init: the model's {field} must equal the dataset's (same --time-of-day setting?): "
                             f"expected {tuple(want)}, received {tuple(have)} ({path})")
    if minmax_weights:  # weights from the loaded model's own output scale
        tc = dataclasses.replace(
            tc, output_weights=tuple(float(v) for v in (m.normalizer_.y_scale / output_ranges(ds)) ** 2)
        )
    dev = resolve_device(tc.device)
    module = m._check_fitted().to(dev)
    tr, va = ds.select("train"), ds.select("val")
    w = make_windows(module, tr.y, tr.u, tr.d, lags, tc.rollout_horizon, device=dev)
    wv = make_windows(module, va.y, va.u, va.d, lags, int(tc.val_horizon or 1), device=dev)
    m.history_ = train(module, w, wv, tc)
    m.metadata_ = {**getattr(m, "metadata_", {}), "finetune": {
        "init": str(path), "train_config": {k: getattr(tc, k) for k in tc.__dataclass_fields__},
        "history": m.history_.to_dict()}}
    return m


def _scores(m: Surrogate, ds: TrajectoryDataset, stride: int,
            splits: tuple[str, ...] = ("train", "val", "test")) -> tuple[dict, dict, dict, np.ndarray]:
    """40-step rollout MSE per split in z units, min-max units and min-max over the temperatures,
    and the test split's ``(40, ny)`` min-max errors, from one set of rollouts per split."""
    rng = output_ranges(ds)
    to_z = (rng / m.normalizer_.y_scale) ** 2  # min-max squared error -> the model's z units
    idx = [ds.output_names.index(n) for n in _temperatures(ds)]
    res, res_mm, res_t, test = {}, {}, {}, np.full((40, len(rng)), np.nan)  # NaN: no test split
    for split in splits:
        if split in ds.split:
            e = rollout_errors(m, ds.select(split), 40, stride, scale=rng)
            res[split], res_mm[split] = float((e * to_z).mean()), float(e.mean())
            res_t[split] = float(e[:, idx].mean()) if idx else float("nan")
            if split == "test":
                test = e
    return res, res_mm, res_t, test


def _train(
    ds: TrajectoryDataset, kind: str, lags: tuple[int, int, int], a: argparse.Namespace
) -> tuple[Surrogate, dict]:
    H = {"linear": 1, "mlp": a.horizon_mlp, "lstm": a.horizon_lstm}[kind]
    tc = _train_config(ds, H, a)
    if a.delta == "all":
        delta: bool | tuple[bool, ...] = True
    elif a.delta == "none":
        delta = False
    else:  # increments for temperatures (unit K), absolute values for powers and the rest
        delta = tuple(ds.units.get(n) == "K" for n in ds.output_names)
    t = time.perf_counter()
    if a.init and kind != "linear":
        m = _finetune(ds, kind, lags, tc, a.init, minmax_weights=a.weights == "minmax")
    else:
        m = Surrogate(SurrogateConfig(kind, lags=lags, seed=a.seed, predict_delta=delta)).fit(ds, tc)
    fit_s = time.perf_counter() - t
    res, res_mm, res_t, br = _scores(m, ds, a.stride)
    info = {"kind": kind, "lags": list(lags), "fit_s": fit_s, "epochs_run": len(m.history_.train_loss),
            "best_epoch": m.history_.best_epoch, "s_per_epoch": m.history_.seconds_per_epoch,
            "rollout_horizon": H, "weight_decay": tc.weight_decay,
            "predict_delta": list(m.config.predict_delta) if isinstance(m.config.predict_delta, tuple)
            else m.config.predict_delta, "init": a.init if kind != "linear" else None, "mse": res, "mse_minmax": res_mm,
            "mse_minmax_temperatures": res_t, "temperatures": _temperatures(ds),
            "test_minmax_per_output": dict(zip(ds.output_names, map(float, br.mean(axis=0)))),
            "test_minmax_per_step": {h: float(br[h - 1].mean()) for h in (1, 5, 10, 20, 40)}}
    if a.models:
        Path(a.models).mkdir(parents=True, exist_ok=True)
        m.save(Path(a.models) / f"{kind}_{'-'.join(map(str, lags))}.pt")
    print(json.dumps(info), flush=True)
    return m, info


def generate(argv: list[str]) -> None:
    """``generate CASE K T OUT [--hold H] [--workers W] [--warmup-days D] [--seed S] [--extra-outputs NAME ...]
    [--extra-disturbances NAME ...] [--fixed-input NAME=VALUE ...]`` (900-s steps; the extra names are
    recorded after the case's default outputs / disturbances; a fixed input is held at VALUE on every step,
    e.g. ``hvac_oveAhu_yFan_u=0.6``: a constant multizone fan speed, as in the paper's setup)."""
    ap = argparse.ArgumentParser(prog="paper_tables.py generate")
    ap.add_argument("case")
    ap.add_argument("K", type=int)
    ap.add_argument("T", type=int)
    ap.add_argument("out")
    ap.add_argument("--hold", type=int, default=4, help="inputs held 1..hold steps")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--warmup-days", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--extra-outputs", nargs="*", default=[], help="measurements recorded as more outputs")
    ap.add_argument(
        "--extra-disturbances",
        nargs="*",
        default=[],
        help="forecast points or clock signals recorded as more disturbances (e.g. TBlaSky solZen tod_sin tod_cos)",
    )
    ap.add_argument("--fixed-input", nargs="*", default=[], metavar="NAME=VALUE",
                    help="case inputs held constant on every step (e.g. hvac_oveAhu_yFan_u=0.6)")
    a = ap.parse_args(argv)
    from cases.specs import get_spec

    fixed = []  # (name, value) pairs: GenerationConfig refuses a name given twice
    for item in a.fixed_input:
        name, _, value = item.partition("=")
        try:
            fixed.append((name, float(value)))
        except ValueError:
            ap.error(f"--fixed-input: expected NAME=VALUE with a number, received {item!r}")
    spec = get_spec(a.case)
    outputs = spec.outputs + tuple(a.extra_outputs) if a.extra_outputs else None
    disturbances = spec.disturbances + tuple(a.extra_disturbances) if a.extra_disturbances else None
    cfg = GenerationConfig(a.case, n_trajectories=a.K, n_steps=a.T, step_s=900.0, warmup_s=a.warmup_days * 86400.0,
                           hold_steps=(1, a.hold), seed=a.seed, outputs=outputs, disturbances=disturbances,
                           fixed_inputs=tuple(fixed))
    t = time.perf_counter()
    ds = generate_dataset(cfg, a.out, max_workers=a.workers)
    print(f"{ds.y.shape} in {time.perf_counter() - t:.0f} s -> {a.out}/dataset.npz")


def ensembles(argv: list[str]) -> None:
    """``ensembles DATASET NAME=MODEL.pt ...``: every model alone and every ensemble of 2..K of them.

    Each ensemble is :func:`surrogates.ensemble` of its members (the mean of their one-step maps);
    rows as in Table 2 plus the test split's per-step errors, the best on validation in bold.
    """
    import itertools

    from surrogates import ensemble

    ap = argparse.ArgumentParser(prog="paper_tables.py ensembles", description=ensembles.__doc__.split("\n")[0])
    ap.add_argument("dataset")
    ap.add_argument("models", nargs="+", metavar="NAME=MODEL.pt", help="saved linear/MLP models of one dataset")
    ap.add_argument("--max-members", type=int, default=None, help="largest ensemble (default: all models)")
    ap.add_argument("--stride", type=int, default=20, help="stride of the 40-step evaluation windows")
    ap.add_argument("--no-train", action="store_true", help="skip the train split (the costliest rollouts)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--output", default=None, metavar="FILE",
                    help="append the rows to FILE.csv, or the Markdown tables to a FILE of another suffix")
    a = ap.parse_args(argv)
    named = {}
    for item in a.models:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise SystemExit(f"models: expected NAME=MODEL.pt, received {item!r}")
        if name in named:
            raise SystemExit(f"models: expected distinct names, received {name!r} twice")
        named[name] = path
    kmax = len(named) if a.max_members is None else a.max_members
    if not 1 <= kmax <= len(named):
        raise SystemExit(f"--max-members: expected 1..{len(named)}, received {a.max_members}")
    torch.set_num_threads(a.threads)
    ds = TrajectoryDataset.load(a.dataset)
    models = {n: load(p) for n, p in named.items()}
    splits = ("val", "test") if a.no_train else ("train", "val", "test")
    rows = []
    for k in range(1, kmax + 1):
        for combo in itertools.combinations(models, k):
            t = time.perf_counter()
            m = models[combo[0]] if k == 1 else ensemble([models[n] for n in combo])
            res, res_mm, res_t, br = _scores(m, ds, a.stride, splits)
            info = {"members": list(combo), "hidden": m.config.hidden, "mse": res, "mse_minmax": res_mm,
                    "mse_minmax_temperatures": res_t,
                    "test_minmax_per_output": dict(zip(ds.output_names, map(float, br.mean(axis=0)))),
                    "test_minmax_per_step": {h: float(br[h - 1].mean()) for h in (1, 5, 10, 20, 40)},
                    "eval_s": time.perf_counter() - t}
            print(json.dumps(info), flush=True)
            rows.append(info)
    best = min(range(len(rows)), key=lambda i: rows[i]["mse_minmax"].get("val", np.inf))

    f = _f
    lines = [
        f"**Ensembles on {ds.metadata.get('case')}: 40-step rollout MSE (x1e-5), min-max units "
        f"(z: the members' z units), eval stride {a.stride}; bold: best on validation**",
        "",
        "| members | hidden | z: Test | Train | Val | Test | Test, temperatures | Test by step 1 / 5 / 10 / 20 / 40 |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for i, r in enumerate(rows):
        mm = r["mse_minmax"]
        cells = [f(r["mse"].get("test")), f(mm.get("train")), f(mm.get("val")), f(mm.get("test")),
                 f(r["mse_minmax_temperatures"].get("test"))]
        if i == best:
            cells = [f"**{c}**" if c else c for c in cells]
        steps = " / ".join(f"{v * 1e5:.3g}" for v in r["test_minmax_per_step"].values())
        lines.append(f"| {' + '.join(r['members'])} | {r['hidden']} | " + " | ".join(cells) + f" | {steps} |")
    block = "\n".join(lines) + "\n\nModels: " + ", ".join(f"{n} = {p}" for n, p in named.items()) + ".\n"
    print(block)
    if a.output:
        header = ["members", "hidden", "z: Test", "min-max: Train", "min-max: Val", "min-max: Test",
                  "min-max test, temperatures", "test by step 1 / 5 / 10 / 20 / 40"]
        _append_output(a.output, header, [
            [" + ".join(r["members"]), str(r["hidden"]), f(r["mse"].get("test")), f(r["mse_minmax"].get("train")),
             f(r["mse_minmax"].get("val")), f(r["mse_minmax"].get("test")), f(r["mse_minmax_temperatures"].get("test")),
             " / ".join(f"{v * 1e5:.3g}" for v in r["test_minmax_per_step"].values())] for r in rows], block)


def main() -> None:
    import sys

    if len(sys.argv) > 1 and sys.argv[1] == "generate":
        generate(sys.argv[2:])
        return
    if len(sys.argv) > 1 and sys.argv[1] == "ensembles":
        ensembles(sys.argv[2:])
        return
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("table", choices=("table1", "table2"))
    ap.add_argument("dataset")
    ap.add_argument("--kinds", nargs="+", default=["linear", "mlp", "lstm"])
    ap.add_argument("--lags", default="1,5,5", help="lags of table1 models")
    ap.add_argument("--grid", nargs="+", default=None, help="lag triples of table2, e.g. 1,5,5 5,5,5")
    ap.add_argument("--epochs", type=int, default=1000)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--batch-size", type=int, default=256)
    ap.add_argument("--patience", type=int, default=50)
    ap.add_argument("--windows-per-epoch", type=int, default=None)
    ap.add_argument("--horizon-mlp", type=int, default=1, help="rollout-loss horizon of the MLP")
    ap.add_argument("--horizon-lstm", type=int, default=40, help="rollout-loss horizon of the LSTM")
    ap.add_argument("--stride", type=int, default=1, help="stride of the 40-step evaluation windows")
    ap.add_argument("--delta", choices=("temperatures", "all", "none"), default="temperatures",
                    help="outputs predicted as increments: temperatures (unit K), all, or none")
    ap.add_argument(
        "--val-horizon", type=int, default=None, help="loss horizon of early stopping (default: the training one)"
    )
    ap.add_argument("--lr-schedule", choices=("cosine", "step", "plateau"), default=None, help="learning-rate decay")
    ap.add_argument("--lr-min", type=float, default=0.0)
    ap.add_argument("--lr-step", type=int, default=10, help="period (step) / patience (plateau) of the decay, epochs")
    ap.add_argument("--lr-gamma", type=float, default=0.5)
    ap.add_argument("--grad-clip", type=float, default=None, help="clip the gradient 2-norm")
    ap.add_argument("--weight-decay", type=float, default=0.0,
                    help="Adam weight decay (L2 penalty coefficient, TrainConfig.weight_decay)")
    ap.add_argument("--horizon-warmup", type=int, default=0, help="epochs over which the loss horizon grows from 1")
    ap.add_argument("--weights", choices=("equal", "minmax"), default="equal",
                    help="per-output loss weights: equal (z units) or (std/range)^2 (the min-max metric)")
    ap.add_argument("--time-of-day", action="store_true",
                    help="add sin/cos of the time of day (tod_sin, tod_cos: surrogates.with_time_of_day) as two more "
                         "disturbances (models and evaluation); a dataset that has them already is used as it is")
    ap.add_argument("--init", default=None, help="continue training this saved model (same kind and lags)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--models", default=None, help="folder for the trained models")
    ap.add_argument("--progress", action="store_true")
    ap.add_argument("--output", default=None, metavar="FILE",
                    help="append the rows to FILE.csv, or the Markdown tables to a FILE of another suffix")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    ds = TrajectoryDataset.load(a.dataset)
    if a.time_of_day:
        ds = with_time_of_day(ds)
    rows, rows_mm, rows_t, infos = [], [], [], []
    if a.table == "table1":
        lags = tuple(int(v) for v in a.lags.split(","))
        for kind in a.kinds:
            _, info = _train(ds, kind, lags, a)  # type: ignore[arg-type]
            rows.append((f"{kind} {lags}", info["mse"]))
            rows_mm.append((f"{kind} {lags}", info["mse_minmax"]))
            rows_t.append((f"{kind} {lags}", info["mse_minmax_temperatures"]))
            infos.append(info)
        title = f"Table 1: {ds.metadata.get('case')} 40-step rollout MSE (x1e-5)"
        text = format_table(rows, title + ", z-score units") + "\n\n" + format_table(rows_mm, title + ", min-max units")
        text += "\n\n" + format_table(rows_t, title + ", min-max units, temperature outputs only")
    else:
        grid = [tuple(int(v) for v in g.split(",")) for g in a.grid] if a.grid else GRID
        for lags in grid:
            _, info = _train(ds, "mlp", lags, a)  # type: ignore[arg-type]
            rows.append((str(lags), info["mse"]))
            rows_mm.append((str(lags), info["mse_minmax"]))
            rows_t.append((str(lags), info["mse_minmax_temperatures"]))
            infos.append(info)
        title = f"Table 2: {ds.metadata.get('case')} MLP lag study, 40-step rollout MSE (x1e-5)"
        text = (format_table(rows, title + ", z-score units", first="(M_x, M_u, M_d)") + "\n\n"
                + format_table(rows_mm, title + ", min-max units", first="(M_x, M_u, M_d)") + "\n\n"
                + format_table(rows_t, title + ", min-max units, temperature outputs only", first="(M_x, M_u, M_d)"))
    settings = (
        f"dataset {a.dataset}: {ds.n_trajectories} trajectories x {ds.n_steps} steps "
        f"({sum(s == 'train' for s in ds.split)}/{sum(s == 'val' for s in ds.split)}/"
        f"{sum(s == 'test' for s in ds.split)}), "
        f"step {ds.metadata.get('step_s')} s; epochs <= {a.epochs}, patience {a.patience}, batch {a.batch_size}, "
        f"windows/epoch {a.windows_per_epoch or 'all'}, "
        f"rollout-loss horizon mlp {a.horizon_mlp} / lstm {a.horizon_lstm}, "
        f"eval stride {a.stride}, increments for {a.delta}, seed {a.seed}, lr {a.lr} schedule {a.lr_schedule} "
        f"(min {a.lr_min}, step {a.lr_step}, gamma {a.lr_gamma}), grad clip {a.grad_clip}, "
        f"weight decay {a.weight_decay}, horizon warmup {a.horizon_warmup}, loss weights {a.weights}, "
        f"init {a.init}, "
        f"time-of-day disturbances {a.time_of_day}"
    )
    details = "\n".join(f"- {i['kind']} {tuple(i['lags'])}: {i['epochs_run']} epochs run (best {i['best_epoch'] + 1}), "
                        f"{i['s_per_epoch']:.1f} s/epoch, fit {i['fit_s']:.0f} s" for i in infos)
    block = f"{text}\n\nSettings: {settings}.\n\n{details}\n"
    print(block)
    if a.output:
        header = ["model", "z: Train", "z: Val", "z: Test", "min-max: Train", "min-max: Val", "min-max: Test",
                  "min-max test, temperatures", "epochs run (best)", "s/epoch"]
        _append_output(
            a.output,
            header,
            [
                [
                    f"{i['kind']} {tuple(i['lags'])}",
                    *(_f(i["mse"].get(k)) for k in ("train", "val", "test")),
                    *(_f(i["mse_minmax"].get(k)) for k in ("train", "val", "test")),
                    _f(i["mse_minmax_temperatures"].get("test")),
                    f"{i['epochs_run']} ({i['best_epoch'] + 1})",
                    f"{i['s_per_epoch']:.1f}",
                ]
                for i in infos
            ],
            block,
        )


if __name__ == "__main__":
    main()
