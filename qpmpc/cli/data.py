"""``qpmpc collect``: random-excitation training data from an emulator (``surrogates.generate_dataset``)."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from qpmpc.cli._common import (
    add_case_arguments,
    add_command,
    nonnegative_float,
    positive_float,
    positive_int,
    resolve_case,
)

__all__ = ["register"]

_DEFAULT_URL_WORKERS = 4
_DEFAULT_TIMEOUT_S = 300.0

_EPILOG = """\
The folder holds generation.json (the resolved config), trajectories/traj_#####.npz (one per
finished trajectory, written atomically) and, at the end, dataset.npz. Rerun the same command
to resume an interrupted run; other flags with the same --out are refused.

examples:
  qpmpc collect --case bestest_air --trajectories 120 --steps 500 --hold 1 8 --out data/bestest_air
  qpmpc collect --case multizone_office_simple_air --time-of-day --out data/mz-tod   # + tod_sin, tod_cos
  qpmpc collect --case bestest_air --time-of-day --extra-disturbances TBlaSky solZen solDec --out data/b-sun
  qpmpc collect --case multizone_office_simple_air --fixed-input hvac_oveAhu_yFan_u=0.6 --out data/mz-fan # constant fan
  qpmpc collect --url http://127.0.0.1:8000 --workers 8 --out data/remote   # a BOPTEST service
"""


def _name_value(text: str) -> tuple[str, float]:
    """``NAME=VALUE`` of ``--fixed-input`` (argparse reports the ValueError with the flag's name)."""
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, e.g. hvac_oveAhu_yFan_u=0.6, received {text!r}")
    try:
        return name, float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number after '=', received {text!r}") from None


def _generation_defaults() -> dict[str, Any]:
    """Return ``surrogates.GenerationConfig``'s defaults, without importing surrogates (and so torch).

    They build the parser; tests/qpmpc/test_cli.py checks that they agree.
    """
    return {"n_trajectories": 120, "n_steps": 500, "warmup_s": 7 * 86400.0, "hold_steps": (1, 1),
            "fractions": (5 / 6, 1 / 12), "seed": 0}


def register(sub: Any) -> None:
    g = _generation_defaults()
    p = add_command(
        sub, "collect", handler=_collect,
        help="random-excitation training data from an emulator",
        description="Generate a surrogate training dataset: trajectories of random inputs (uniform in each "
                    "input's box, held for a random number of steps) on an embedded emulator or a BOPTEST "
                    "service, start days stratified over the case's start window (the year for BOPTEST), split into "
                    "train/val/test by trajectory.",
        epilog=_EPILOG,
    )
    add_case_arguments(p)
    p.add_argument("--trajectories", type=positive_int, default=g["n_trajectories"], metavar="K",
                   help="number of trajectories (paper: 120 for bestest_air, 600 for multizone_office_simple_air)")
    p.add_argument("--steps", type=positive_int, default=g["n_steps"], metavar="T",
                   help="control steps per trajectory (paper: 500, 1000)")
    p.add_argument("--step-s", type=positive_float, default=None, metavar="SECONDS",
                   help="control step (default: the case's, 3600 s for bestest_air)")
    p.add_argument("--hold", type=positive_int, nargs=2, default=list(g["hold_steps"]), metavar=("MIN", "MAX"),
                   help="each random input value is held for a random number of steps in [MIN, MAX]")
    p.add_argument("--warmup-days", type=nonnegative_float, default=g["warmup_s"] / 86400.0, metavar="DAYS",
                   help="warmup under the baseline controller before each trajectory")
    p.add_argument("--fractions", type=float, nargs=2, default=list(g["fractions"]), metavar=("TRAIN", "VAL"),
                   help="train and val fractions of the trajectories, the rest is test (default: 5/6 1/12)")
    p.add_argument("--seed", type=int, default=g["seed"], help="master seed (trajectory k draws from [seed, k])")
    p.add_argument("--time-of-day", action="store_true",
                   help="also record the clock as two disturbances, tod_sin and tod_cos = "
                        "sin/cos(2 pi (t mod 86400)/86400) "
                        "of each step's start time t (s), after the case's forecast-point disturbances")
    p.add_argument("--extra-disturbances", nargs="+", default=[], metavar="POINT",
                   help="more forecast points recorded as disturbances after the case's (and before the clock), "
                        "e.g. TBlaSky solZen solDec TDewPoi winSpe: weather the emulators' physics uses that the "
                        "case's default disturbances leave out")
    p.add_argument("--fixed-input", type=_name_value, nargs="+", default=[], metavar="NAME=VALUE",
                   help="a case input (not one of the random ones) held at VALUE on every step after the warmup, "
                        "e.g. hvac_oveAhu_yFan_u=0.6 for a constant AHU fan speed; recorded in the metadata")
    p.add_argument("--url", default=None,
                   help="base URL of a BOPTEST service (e.g. http://127.0.0.1:8000 from qpmpc serve, or "
                        "https://api.boptest.net), one test id per trajectory (default: the embedded emulator)")
    p.add_argument("--timeout-s", type=positive_float, default=None, metavar="SECONDS",
                   help=f"per-request timeout with --url (default: {_DEFAULT_TIMEOUT_S:g})")
    p.add_argument("--workers", type=positive_int, default=None, metavar="N",
                   help="trajectories in parallel: processes for the embedded emulator (default: the CPU count; "
                        f"1 runs in this process), concurrent test ids (threads) with --url (default: "
                        f"{_DEFAULT_URL_WORKERS})")
    p.add_argument("--out", default=None, metavar="DIR", help="dataset folder (default: data/<case>)")
    p.add_argument("--quiet", action="store_true", help="no progress line on stderr")


def _collect(args: argparse.Namespace) -> int:
    ap: argparse.ArgumentParser = args.parser
    lo, hi = args.hold
    if lo > hi:
        ap.error(f"--hold: expected MIN <= MAX, received {lo} {hi}")
    ftr, fva = args.fractions
    if not (0 < ftr and 0 <= fva and ftr + fva <= 1):
        ap.error(f"--fractions: expected TRAIN > 0, VAL >= 0 and TRAIN + VAL <= 1, received {ftr} {fva}")
    if args.url is not None and not args.url.startswith(("http://", "https://")):
        ap.error(f"--url: expected an http:// or https:// address, received {args.url!r}")
    if args.url is None and args.timeout_s is not None:
        ap.error(f"--timeout-s: only applies with --url, received {args.timeout_s:g} without --url")

    resolve_case(args, ap)

    from concurrent.futures import Executor, ThreadPoolExecutor

    from surrogates.data import (
        EmbeddedFactory,
        GenerationConfig,
        ServiceFactory,
        generate_dataset,
    )
    from surrogates.errors import SurrogateError

    disturbances = None
    if args.time_of_day or args.extra_disturbances:
        from cases.clock import TIME_OF_DAY
        from cases.specs import get_spec

        disturbances = (tuple(get_spec(args.case).disturbances) + tuple(args.extra_disturbances)
                        + (TIME_OF_DAY if args.time_of_day else ()))
    try:
        cfg = GenerationConfig(args.case, n_trajectories=args.trajectories, n_steps=args.steps, step_s=args.step_s,
                               warmup_s=args.warmup_days * 86400.0, hold_steps=(lo, hi), fractions=(ftr, fva),
                               seed=args.seed, disturbances=disturbances, fixed_inputs=tuple(args.fixed_input))
        cfg.resolved()  # signal names and the case are checked here
    except SurrogateError as exc:
        ap.error(str(exc))
    out = args.out if args.out is not None else os.path.join("data", args.case)
    factory: Any
    executor: Executor | None = None
    max_workers: int | None = None
    if args.url is not None:
        factory = ServiceFactory(args.url.rstrip("/"), args.case, timeout_s=args.timeout_s or _DEFAULT_TIMEOUT_S)
        executor = ThreadPoolExecutor(min(args.workers or _DEFAULT_URL_WORKERS, args.trajectories))
        where = f"BOPTEST service {args.url}"
    else:
        factory = EmbeddedFactory(args.case)
        max_workers = min(args.workers or os.cpu_count() or 1, args.trajectories)
        if max_workers == 1:
            executor = ThreadPoolExecutor(1)  # in this process: no worker start-up for small runs
        from cases.registry import registered_spec

        spec = registered_spec(args.case)
        where = "embedded emulator" if spec is None else f"emulator {spec.emulator or args.emulator or 'registered'}"
    try:
        ds = generate_dataset(cfg, out, executor=executor, max_workers=max_workers, factory=factory,
                              progress=not args.quiet)
    except SurrogateError as exc:  # e.g. --out holds a run with other settings
        msg = str(exc)
        ap.error(f"--out:{msg[len('out_dir:'):]}" if msg.startswith("out_dir:") else msg)
    except KeyboardInterrupt:
        print(f"\n{ap.prog}: interrupted; finished trajectories are kept in {out}, rerun to resume", file=sys.stderr)
        return 130
    except RuntimeError as exc:
        print(f"{ap.prog}: error: {exc}", file=sys.stderr)
        return 1
    finally:
        if executor is not None:
            executor.shutdown(wait=True, cancel_futures=True)
    counts = {s: ds.split.count(s) for s in ("train", "val", "test")}
    ny, nu, nd = ds.sizes
    step = ds.metadata.get("step_s", args.step_s)
    print(f"dataset: {os.path.join(out, 'dataset.npz')}")
    print(f"{args.case} ({where}): {ds.n_trajectories} trajectories x {ds.n_steps} steps of {step:g} s "
          f"(train {counts['train']}, val {counts['val']}, test {counts['test']})")
    print(f"outputs {ny}: {', '.join(ds.output_names)}")
    print(f"inputs {nu}: {', '.join(ds.input_names)}")
    print(f"disturbances {nd}: {', '.join(ds.disturbance_names)}")
    fixed = ds.metadata.get("generation", {}).get("fixed_inputs", {})
    if fixed:
        print(f"held constant {len(fixed)}: {', '.join(f'{n}={v:g}' for n, v in fixed.items())}")
    return 0

