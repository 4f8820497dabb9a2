"""Command line: ``qpmpc demo | bench | backends``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``qpmpc`` command."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(prog="qpmpc", description="Fast convex-QP MPC for buildings.")
    sub = ap.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="closed-loop receding-horizon demo on a built-in building ARX model")
    d.add_argument("--zones", type=int, default=1)
    d.add_argument("--inputs", type=int, default=2)
    d.add_argument("--horizon", type=int, default=24, help="MPC horizon in 15-min steps")
    d.add_argument("--steps", type=int, default=96, help="closed-loop steps (96 = one day)")
    d.add_argument("--backend", default="osqp", help="osqp, clarabel, piqp or qpsolvers:<name>")
    sub.add_parser("bench", help="QP backend benchmark (see qpmpc bench --help)", add_help=False)
    sub.add_parser("backends", help="list installed backends")
    if argv and argv[0] == "bench":
        from qpmpc.bench import main as bench_main

        return bench_main(argv[1:])
    args = ap.parse_args(argv)
    if args.command == "backends":
        from qpmpc.backends import available_backends

        print("\n".join(available_backends()))
        return 0
    from qpmpc.demo import run_demo

    for name in ("zones", "inputs", "horizon", "steps"):
        if getattr(args, name) < 1:
            ap.error(f"--{name}: expected a positive integer, got {getattr(args, name)}")
    run_demo(zones=args.zones, inputs=args.inputs, horizon=args.horizon, steps=args.steps, backend=args.backend)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
