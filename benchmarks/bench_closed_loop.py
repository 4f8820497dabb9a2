"""Closed-loop benchmark (the paper's Tables 3 and 4): see :mod:`qpmpc.loop.benchmark`.

Run::

    .venv/bin/python benchmarks/bench_closed_loop.py --quick          # a few minutes
    nice -n 19 .venv/bin/python benchmarks/bench_closed_loop.py       # full 14-day tables
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from qpmpc.loop.benchmark import main as _main


def main(argv: Sequence[str] | None = None) -> int:
    return _main(list(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    raise SystemExit(main())
