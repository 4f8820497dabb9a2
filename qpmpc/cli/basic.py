"""``qpmpc demo`` and ``qpmpc backends``."""

from __future__ import annotations

import argparse
from typing import Any

from qpmpc.cli._common import add_command, positive_int

__all__ = ["register"]


def register(sub: Any) -> None:
    d = add_command(
        sub, "demo", handler=_demo,
        help="closed-loop receding-horizon demo on a built-in building ARX model",
        description="Closed-loop receding-horizon MPC on a synthetic building ARX model: prints comfort, "
                    "cost, solve times and fallbacks.",
        epilog="example:\n  qpmpc demo --zones 3 --inputs 2 --backend clarabel",
    )
    d.add_argument("--zones", type=positive_int, default=1, help="zones (outputs)")
    d.add_argument("--inputs", type=positive_int, default=2, help="inputs per building")
    d.add_argument("--horizon", type=positive_int, default=24, help="MPC horizon in 15-min steps")
    d.add_argument("--steps", type=positive_int, default=96, help="closed-loop steps (96 = one day)")
    d.add_argument("--backend", default="osqp", help="osqp, clarabel, piqp, daqp or qpsolvers:<name>")
    add_command(
        sub, "backends", handler=_backends,
        help="list installed backends",
        description="List the QP backends installed in this environment (names for --backend).",
        epilog="example:\n  qpmpc backends",
    )


def _demo(args: argparse.Namespace) -> int:
    from qpmpc.backends import make_backend
    from qpmpc.demo import run_demo
    from qpmpc.errors import BackendNotFound, ProblemError

    try:  # check the name before the demo starts, so that a typo is a usage error
        make_backend(args.backend)
    except (BackendNotFound, ProblemError) as exc:
        args.parser.error(f"--backend: {exc}")
    run_demo(zones=args.zones, inputs=args.inputs, horizon=args.horizon, steps=args.steps, backend=args.backend)
    return 0


def _backends(args: argparse.Namespace) -> int:
    from qpmpc.backends import available_backends

    print("\n".join(available_backends()))
    return 0
