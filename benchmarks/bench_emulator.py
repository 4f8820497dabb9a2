"""Benchmark: embedded emulators (``bestest_air``, ``multizone_office_simple_air``), 7-day warmup + 14 days.

The scenario runs at 900-s steps.

Times ``initialize`` (warmup included) plus 1344 ``advance`` calls of 900 s under baseline
control, i.e. 21 simulated days, through the emulator API when ``cases.emulators.base`` provides
it (else through the physics plug-in directly), and reports the median of several runs.

Usage::

    taskset -c 0 .venv/bin/python benchmarks/bench_emulator.py --repeat 3 --output benchmarks/results/emulator.csv
    .venv/bin/python benchmarks/bench_emulator.py [--repeat 5] [--case NAME] [--output FILE]

``--output FILE`` writes the table: CSV if FILE ends in ``.csv`` (``benchmarks/render.py`` turns
it into the table of ``benchmarks/RESULTS_emulator.md``), else Markdown.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from render import write_table  # noqa: E402  (benchmarks/render.py, beside this script)

TEST_START_S = 28_857_600.0  # peak_heat_day
MZ_CASE = "multizone_office_simple_air"
MZ_TEST_START_S = 1_641_600.0  # multizone peak_heat_day (day 19)
MZ_TARGET_S = 15.0
WARMUP_S = 7 * 86400.0
TEST_S = 14 * 86400.0
STEP_S = 900.0


def _now() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def _since(t: tuple[float, float]) -> tuple[float, float]:
    """(wall s, CPU s of this process) since ``t`` (CPU < wall: the core was shared)."""
    return time.perf_counter() - t[0], time.process_time() - t[1]


def _cpu_model() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
    except OSError:
        return platform.processor() or "unknown"
    for line in out.splitlines():
        if line.startswith("Model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or "unknown"


def _emulator_runner() -> tuple[str, Callable[[], tuple[float, float]]] | None:
    """A runner through ``EmbeddedEmulator`` if the base module offers one."""
    try:
        from cases.emulators import make_emulator
    except ImportError:
        return None

    def run() -> tuple[float, float]:
        emu = make_emulator("bestest_air")
        t = _now()
        emu.set_step(STEP_S)
        emu.initialize(TEST_START_S, WARMUP_S)
        for _ in range(int(TEST_S / STEP_S)):
            emu.advance({})
        return _since(t)

    return "make_emulator('bestest_air'): initialize(start, 7 d) + 1344 x advance({})", run


def _override_runner() -> tuple[str, Callable[[], tuple[float, float]]] | None:
    """Same, with MPC-like overrides of supply temperature and fan at every step."""
    try:
        from cases.emulators import make_emulator
    except ImportError:
        return None

    def run() -> tuple[float, float]:
        emu = make_emulator("bestest_air")
        t = _now()
        emu.set_step(STEP_S)
        emu.initialize(TEST_START_S, WARMUP_S)
        for k in range(int(TEST_S / STEP_S)):
            emu.advance({"fcu_oveTSup_activate": 1, "fcu_oveTSup_u": 295.15 + 10.0 * ((k * 7) % 10) / 10,
                         "fcu_oveFan_activate": 1, "fcu_oveFan_u": ((k * 3) % 10) / 10})
        return _since(t)

    return "make_emulator('bestest_air'): initialize(start, 7 d) + 1344 x advance(TSup, fan overrides)", run


def _physics_runner() -> tuple[str, Callable[[], tuple[float, float]]]:
    from cases.boundary import BoundaryData
    from cases.emulators.bestest_air import BestestAirPhysics

    def run() -> tuple[float, float]:
        bd = BoundaryData("bestest_air")  # fresh: weather splines and caches built inside the timing
        ph = BestestAirPhysics()
        t = _now()
        t0 = TEST_START_S - WARMUP_S
        ph.reset(t0, bd)
        n = int((WARMUP_S + TEST_S) / STEP_S)
        for k in range(n):
            ph.simulate(t0 + k * STEP_S, t0 + (k + 1) * STEP_S, {}, bd)
        return _since(t)

    return "BestestAirPhysics: reset + 2016 x simulate(900 s)", run


def _multizone_runners() -> list[tuple[str, Callable[[], tuple[float, float]]]]:
    """Multizone: baseline through the emulator, MPC-like overrides, and the physics alone."""
    from cases.boundary import BoundaryData
    from cases.emulators import make_emulator
    from cases.emulators.multizone_office_simple_air import MultizonePhysics

    def run_emu(overrides: bool) -> tuple[float, float]:
        emu = make_emulator(MZ_CASE)
        t = _now()
        emu.set_step(STEP_S)
        emu.initialize(MZ_TEST_START_S, WARMUP_S)
        zones = ("Cor", "Eas", "Nor", "Sou", "Wes")
        for k in range(int(TEST_S / STEP_S)):
            u: dict[str, float] = {}
            if overrides:
                for i, z in enumerate(zones):
                    u[f"hvac_oveZonAct{z}_yDam_u"] = 0.2 + 0.1 * ((k + i) % 8)
                    u[f"hvac_oveZonAct{z}_yDam_activate"] = 1
                    u[f"hvac_oveZonAct{z}_yReaHea_u"] = ((k * 3 + i) % 10) / 10
                    u[f"hvac_oveZonAct{z}_yReaHea_activate"] = 1
                u.update({"hvac_oveAhu_yHea_u": ((k * 7) % 10) / 10, "hvac_oveAhu_yHea_activate": 1,
                          "hvac_oveAhu_yCoo_u": 0.0, "hvac_oveAhu_yCoo_activate": 1})
            emu.advance(u)
        return _since(t)

    def run_physics() -> tuple[float, float]:
        bd = BoundaryData(MZ_CASE)
        ph = MultizonePhysics()
        t = _now()
        t0 = MZ_TEST_START_S - WARMUP_S
        ph.reset(t0, bd)
        for k in range(int((WARMUP_S + TEST_S) / STEP_S)):
            ph.simulate(t0 + k * STEP_S, t0 + (k + 1) * STEP_S, {}, bd)
        return _since(t)

    return [
        (f"make_emulator('{MZ_CASE}'): initialize(start, 7 d) + 1344 x advance({{}})",
         lambda: run_emu(False)),
        (f"make_emulator('{MZ_CASE}'): initialize(start, 7 d) + 1344 x advance(damper, reheat, "
         "AHU coil overrides)", lambda: run_emu(True)),
        ("MultizonePhysics: reset + 2016 x simulate(900 s)", run_physics),
    ]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--output", default=None, metavar="FILE",
                    help="write the table: CSV if FILE ends in .csv, else Markdown")
    ap.add_argument("--case", choices=("all", "bestest_air", MZ_CASE), default="all")
    args = ap.parse_args(argv)
    runners: list[tuple[str, str, float, Callable[[], tuple[float, float]]]] = []
    if args.case in ("all", "bestest_air"):
        runners += [("bestest_air", label, 3.0, fn) for label, fn in (
            r for r in (_emulator_runner(), _override_runner(), _physics_runner()) if r is not None)]
    if args.case in ("all", MZ_CASE):
        runners += [(MZ_CASE, label, MZ_TARGET_S, fn) for label, fn in _multizone_runners()]
    rows = []
    for case, label, target, fn in runners:
        runs = [fn() for _ in range(args.repeat)]
        times = [w for w, _ in runs]
        med = statistics.median(times)
        cpu = statistics.median(c for _, c in runs)
        rows.append((case, label, med, min(times), max(times), cpu, target))
        print(f"{case} 21 d @ 900 s | {label} | median {med:.3f} s, CPU {cpu:.3f} s "
              f"(min {min(times):.3f}, max {max(times):.3f}, n={args.repeat}) | target <= "
              f"{target:g} s: {'met' if med <= target else 'MISSED'}")
    print(f"Machine: {_cpu_model()}, Python {platform.python_version()}")
    if args.output:
        header = ["case", "path", "median (s)", "min (s)", "max (s)", "median CPU (s)", "target"]
        write_table(args.output, header, [
            [case, label, f"{med:.3f}", f"{lo:.3f}", f"{hi:.3f}", f"{cpu_s:.3f}",
             f"<= {target:g} s: {'met' if med <= target else 'missed'}"]
            for case, label, med, lo, hi, cpu_s, target in rows])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
