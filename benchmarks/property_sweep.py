"""Property sweep: random feasible MPC problems (six families) × every installed backend × both forms,
judged against the independent cvxpy formulation (tests/qpmpc/problems.py: ``judge``).

Counts per backend and form: right, wrong "solved" (relative objective gap > 10·eps or a hard
bound violated by more than 10·eps·(1+|bound|)), false "infeasible", other honest statuses
(inaccurate, max_iterations, error), refused. Written (also while running, every 10 problems):
``benchmarks/results/property_sweep.csv`` and ``.md``; the wrong answers, one line each, in
``benchmarks/results/property_sweep_wrong.txt``.

Command::

    PYTHONPATH=$PWD OMP_NUM_THREADS=1 nice -n 5 python benchmarks/property_sweep.py --problems 1000
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
import warnings
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from qpmpc.bench import machine  # noqa: E402
from tests.qpmpc.problems import FAMILIES, judge, property_configs, property_problem, property_reference  # noqa: E402

OUT = ROOT / "benchmarks" / "results"
VERDICTS = ("right", "wrong", "false_infeasible", "other", "refused")


def write(counts: dict[tuple[str, str], Counter], wrong: list[str], meta: dict[str, object]) -> None:
    OUT.mkdir(exist_ok=True)
    with open(OUT / "property_sweep.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["backend", "form", "problems", *VERDICTS])
        for (b, f), c in sorted(counts.items()):
            w.writerow([b, f, sum(c.values()), *(c[v] for v in VERDICTS)])
    lines = ["# Property sweep: wrong \"solved\" per backend and form", "",
             f"Command: `{meta['command']}`", "", f"Machine: {machine()}.", "",
             f"Problems judged: {meta['judged']} (families {', '.join(FAMILIES)}, in turn; seeds 0..{meta['seed']}); "
             f"without a reference (cvxpy Clarabel and PIQP both failed): {meta['no_ref']}; "
             f"eps_abs = eps_rel = {meta['eps']}; wall time {meta['wall']:.0f} s"
             + (" (stopped at the time budget)" if meta["stopped"] else "") + ".", "",
             "| backend | form | problems | right | wrong \"solved\" | false \"infeasible\" | other status | refused |",
             "|---|---|---|---|---|---|---|---|"]
    for (b, f), c in sorted(counts.items()):
        lines.append(f"| {b} | {f} | {sum(c.values())} | " + " | ".join(str(c[v]) for v in VERDICTS) + " |")
    lines += ["", "\"other status\": an honest non-solved status (inaccurate: the certificate or the solver "
              "rejected the answer; max_iterations; error). Wrong answers are listed in property_sweep_wrong.txt."]
    (OUT / "property_sweep.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    (OUT / "property_sweep_wrong.txt").write_text("\n".join(wrong) + ("\n" if wrong else ""), encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", type=int, default=1000, help="problems judged per backend and form")
    ap.add_argument("--max-horizon", type=int, default=16)
    ap.add_argument("--eps", type=float, default=1e-6)
    ap.add_argument("--max-seconds", type=float, default=float("inf"), help="stop (and write) after this wall time")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    configs = property_configs()
    counts: dict[tuple[str, str], Counter] = {c: Counter() for c in configs}
    wrong: list[str] = []
    command = ("PYTHONPATH=$PWD OMP_NUM_THREADS=1 nice -n 5 python benchmarks/property_sweep.py "
               f"--problems {args.problems} --max-horizon {args.max_horizon} --eps {args.eps}"
               + (f" --max-seconds {args.max_seconds:.0f}" if args.max_seconds != float("inf") else ""))
    t0 = time.perf_counter()
    judged = no_ref = seed = 0
    stopped = False
    while judged < args.problems:
        if time.perf_counter() - t0 > args.max_seconds:
            stopped = True
            break
        family = FAMILIES[seed % len(FAMILIES)]
        pb, data = property_problem(seed // len(FAMILIES), family, max_horizon=args.max_horizon)
        ref = property_reference(pb, data)
        seed += 1
        if ref is None:
            no_ref += 1
            continue
        for backend, form in configs:
            verdict, detail = judge(pb, data, backend, form, ref, args.eps)
            counts[(backend, form)][verdict] += 1
            if verdict in ("wrong", "false_infeasible"):
                wrong.append(f"{family} seed {(seed - 1) // len(FAMILIES)} "
                             f"N={pb.horizon} nu={pb.nu} ny={pb.ny} {backend}/{form}: {verdict} {detail}")
        judged += 1
        if judged % 10 == 0:
            meta = dict(command=command, judged=judged, no_ref=no_ref, seed=seed - 1, eps=args.eps,
                        wall=time.perf_counter() - t0, stopped=True)
            write(counts, wrong, meta)
            print(f"{judged} problems, {len(wrong)} wrong/false-infeasible, {time.perf_counter() - t0:.0f} s",
                  file=sys.stderr, flush=True)
    meta = dict(command=command, judged=judged, no_ref=no_ref, seed=seed - 1, eps=args.eps,
                wall=time.perf_counter() - t0, stopped=stopped)
    write(counts, wrong, meta)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
