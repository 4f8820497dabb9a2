"""Closed-loop benchmark with the paper's Tables 3 and 4 beside ours: ``qpmpc bench closed-loop``
(:mod:`qpmpc.cli.closed_loop`) plus the paper's reference numbers, which only these committed
tables (``benchmarks/RESULTS_closed_loop.md``) need.

Run::

    .venv/bin/python benchmarks/bench_closed_loop.py --quick          # a few minutes
    nice -n 19 .venv/bin/python benchmarks/bench_closed_loop.py       # full 14-day tables
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from qpmpc.cli.closed_loop import main as _main

#: The paper's Tables 3 and 4: case -> (model, planner) -> (power kWh/m², discomfort Kh/zone, time s).
PAPER_TABLES = {
    "bestest_air": {("linear", "gdm"): (0.0189, 1556, 1.607), ("linear", "slsqp"): (0.2551, 1528, 0.933),
                    ("mlp", "gdm"): (4.804, 2.935, 1.694), ("mlp", "slsqp"): (5.059, 5.207, 1.684),
                    ("lstm", "gdm"): (4.818, 2.081, 0.620), ("lstm", "slsqp"): (4.943, 4.415, 0.661)},
    "multizone_office_simple_air": {("linear", "gdm"): (2.807, 10.44, 1.504),
                                    ("linear", "slsqp"): (2.487, 11.40, 1.600),
                                    ("mlp", "gdm"): (3.458, 4.054, 1.782), ("mlp", "slsqp"): (2.778, 3.154, 2.144),
                                    ("lstm", "gdm"): (2.222, 124.7, 0.570), ("lstm", "slsqp"): (2.880, 35.48, 0.818)},
}


def main(argv: Sequence[str] | None = None) -> int:
    """``qpmpc bench closed-loop`` with the paper's numbers in the report."""
    return _main(list(sys.argv[1:] if argv is None else argv), prog="benchmarks/bench_closed_loop.py",
                 reference=PAPER_TABLES)


if __name__ == "__main__":
    raise SystemExit(main())
