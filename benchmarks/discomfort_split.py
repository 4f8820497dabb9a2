"""Where the default controller's discomfort falls: by quarter hour, and within steps or at their ends.

Runs the default configuration (``qpmpc.loop.defaults.DEFAULT_CONFIG``, optionally without the band
envelope) on one scenario and splits the zone's lower- and upper-band violation, integrated at
BOPTEST's 30-s samples as ``tdis_tot`` is, by the quarter hour of the day, and compares it with
the violation at the control steps' boundaries (what a 15-min model sees). The diagnosis in the
tuning record of ``qpmpc/loop/defaults.py`` came from::

    PYTHONPATH=$PWD OMP_NUM_THREADS=1 python benchmarks/discomfort_split.py --scenario peak_heat_day
    PYTHONPATH=$PWD OMP_NUM_THREADS=1 python benchmarks/discomfort_split.py --scenario peak_heat_day \
        --no-envelope --margin 0.06
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--scenario", default="peak_heat_day")
    ap.add_argument("--price", default="dynamic")
    ap.add_argument("--no-envelope", action="store_true", help="without Weights.band_envelope")
    ap.add_argument("--margin", type=float, default=None, help="comfort margin (K; default the configuration's)")
    ap.add_argument("--models-dir", default="runs/models")
    args = ap.parse_args(argv)
    from cases.emulators import make_emulator
    from qpmpc.loop.defaults import DEFAULT_CONFIG, build_default
    from qpmpc.loop.runner import run_closed_loop
    from surrogates.control_data import power_dataset

    w = DEFAULT_CONFIG.weights
    w = dataclasses.replace(w, band_envelope=not args.no_envelope,
                            comfort_margin_K=w.comfort_margin_K if args.margin is None else args.margin)
    cfg = dataclasses.replace(DEFAULT_CONFIG, weights=w)
    ds = power_dataset(args.models_dir, cfg, progress=True)
    built = build_default(ds, electricity_price=args.price, config=cfg)
    emu = make_emulator(cfg.case)
    res = run_closed_loop(emu, built.formulation, built.controller, time_period=args.scenario,
                          estimator=built.estimator, name=cfg.label)
    zone = built.formulation.fan_coil.zone_output
    r = emu.get_results([zone], float(res.time_s[0]), float(res.time_s[-1]))
    t, T = np.asarray(r["time"], dtype=float), np.asarray(r[zone], dtype=float)
    lo = emu.boundary.lookup_zoh("LowerSetp[1]", t)
    hi = emu.boundary.lookup_zoh("UpperSetp[1]", t)
    below, above = np.maximum(lo - T, 0.0), np.maximum(T - hi, 0.0)
    print(f"{args.scenario} {args.price} envelope={not args.no_envelope} margin={w.comfort_margin_K} K: "
          f"tdis_tot {res.kpis['tdis_tot']:.3f} Kh; integrated below {np.trapezoid(below, t) / 3600:.3f}, "
          f"above {np.trapezoid(above, t) / 3600:.3f} Kh")
    y = res.y[:, res.outputs.index(zone)]
    print(f"at the step boundaries (15-min rectangles): below "
          f"{float(np.maximum(res.lower[:, 0] - y, 0.0).sum()) * 0.25:.3f} Kh")
    quarter = np.floor((t % 86400.0) / 900.0).astype(int)
    print("| quarter hour | below (Kh) | above (Kh) |")
    print("|---|---|---|")
    for k in range(96):
        m = quarter == k
        b, a = below[m].sum() * 30.0 / 3600.0, above[m].sum() * 30.0 / 3600.0
        if b + a >= 0.02:
            print(f"| {k // 4:02d}:{15 * (k % 4):02d} | {b:.2f} | {a:.2f} |")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    raise SystemExit(main())
