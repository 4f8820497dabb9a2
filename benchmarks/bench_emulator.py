"""Benchmark: embedded ``bestest_air`` emulator, 7-day warmup + 14-day scenario at 900-s steps.

Times ``initialize`` (warmup included) plus 1344 ``advance`` calls of 900 s under baseline
control, i.e. 21 simulated days, through the emulator API when ``cases.emulators.base`` provides
it (else through the physics plug-in directly), and reports the median of several runs.

Usage::

    .venv/bin/python benchmarks/bench_emulator.py [--repeat 5] [--write]

``--write`` stores the result table in ``benchmarks/RESULTS_emulator.md``.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

TEST_START_S = 28_857_600.0  # peak_heat_day
WARMUP_S = 7 * 86400.0
TEST_S = 14 * 86400.0
STEP_S = 900.0


def _cpu_model() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
    except OSError:
        return platform.processor() or "unknown"
    for line in out.splitlines():
        if line.startswith("Model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or "unknown"


def _emulator_runner() -> tuple[str, Callable[[], float]] | None:
    """A runner through ``EmbeddedEmulator`` if the base module offers one."""
    try:
        from cases.emulators import make_emulator
    except ImportError:
        return None

    def run() -> float:
        emu = make_emulator("bestest_air")
        t = time.perf_counter()
        emu.set_step(STEP_S)
        emu.initialize(TEST_START_S, WARMUP_S)
        for _ in range(int(TEST_S / STEP_S)):
            emu.advance({})
        return time.perf_counter() - t

    return "make_emulator('bestest_air'): initialize(start, 7 d) + 1344 x advance({})", run


def _override_runner() -> tuple[str, Callable[[], float]] | None:
    """Same, with MPC-like overrides of supply temperature and fan at every step."""
    try:
        from cases.emulators import make_emulator
    except ImportError:
        return None

    def run() -> float:
        emu = make_emulator("bestest_air")
        t = time.perf_counter()
        emu.set_step(STEP_S)
        emu.initialize(TEST_START_S, WARMUP_S)
        for k in range(int(TEST_S / STEP_S)):
            emu.advance({"fcu_oveTSup_activate": 1, "fcu_oveTSup_u": 295.15 + 10.0 * ((k * 7) % 10) / 10,
                         "fcu_oveFan_activate": 1, "fcu_oveFan_u": ((k * 3) % 10) / 10})
        return time.perf_counter() - t

    return "make_emulator('bestest_air'): initialize(start, 7 d) + 1344 x advance(TSup, fan overrides)", run


def _physics_runner() -> tuple[str, Callable[[], float]]:
    from cases.boundary import BoundaryData
    from cases.emulators.bestest_air import BestestAirPhysics

    def run() -> float:
        bd = BoundaryData("bestest_air")  # fresh: weather splines and caches built inside the timing
        ph = BestestAirPhysics()
        t = time.perf_counter()
        t0 = TEST_START_S - WARMUP_S
        ph.reset(t0, bd)
        n = int((WARMUP_S + TEST_S) / STEP_S)
        for k in range(n):
            ph.simulate(t0 + k * STEP_S, t0 + (k + 1) * STEP_S, {}, bd)
        return time.perf_counter() - t

    return "BestestAirPhysics: reset + 2016 x simulate(900 s)", run


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--write", action="store_true", help="write benchmarks/RESULTS_emulator.md")
    args = ap.parse_args(argv)
    runners = [r for r in (_emulator_runner(), _override_runner(), _physics_runner()) if r is not None]
    rows = []
    for label, fn in runners:
        times = [fn() for _ in range(args.repeat)]
        med = statistics.median(times)
        rows.append((label, med, min(times), max(times)))
        print(f"bestest_air 21 d @ 900 s | {label} | median {med:.3f} s "
              f"(min {min(times):.3f}, max {max(times):.3f}, n={args.repeat}) | target <= 3 s: "
              f"{'met' if med <= 3.0 else 'MISSED'}")
    if args.write:
        cpu = _cpu_model()
        lines = [
            "# Embedded emulator speed",
            "",
            "Command: `.venv/bin/python benchmarks/bench_emulator.py --repeat "
            f"{args.repeat} --write`",
            "",
            f"Machine: {cpu}, 2 cores (shared), Python {platform.python_version()}.",
            "",
            "Case `bestest_air`, scenario `peak_heat_day`: 7-day warmup + 14-day test = 21 simulated "
            "days at 900-s control steps, baseline control, 30-s result samples. Target: <= 3 s wall.",
            "",
            "Each run builds a fresh emulator (fresh physics and weather cache); the emulator paths "
            "share `BoundaryData.for_case` (weather splines built once per process), the physics "
            "path builds its own `BoundaryData` inside the timing. The override path sends "
            "`fcu_oveTSup_u`/`fcu_oveFan_u` (+ activates) at every step, as an MPC does.",
            "",
            "| path | median (s) | min (s) | max (s) | target |",
            "|---|---|---|---|---|",
        ]
        for label, med, lo, hi in rows:
            lines.append(f"| {label} | {med:.3f} | {lo:.3f} | {hi:.3f} | {'met' if med <= 3 else 'missed'} |")
        (ROOT / "benchmarks" / "RESULTS_emulator.md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
