"""Receding-horizon QP benchmark (same as ``qpmpc bench``).

    .venv/bin/python benchmarks/bench_qp.py --output benchmarks/results_qp.md
    .venv/bin/python benchmarks/bench_qp.py --quick
"""

from qpmpc.bench import main

if __name__ == "__main__":
    raise SystemExit(main())
