"""Scoreboard of the default closed-loop configuration against the baseline controller.

Every BOPTEST scenario x price of the case, KPIs, step times, fallbacks, a Markdown table and a
Pareto figure (qpmpc.loop.scoreboard). The committed results came from::

    PYTHONPATH=$PWD OMP_NUM_THREADS=1 python benchmarks/scoreboard.py --case bestest_air --out benchmarks/results
"""

from __future__ import annotations

import sys

from qpmpc.cli.kpis import main

if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:], prog="benchmarks/scoreboard.py"))
