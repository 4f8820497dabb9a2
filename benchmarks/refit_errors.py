"""Model errors of the closed-loop refits (surrogates.refit): open-loop RMSE of the zone temperature.

The default configuration's model fitted on the excitation data alone and with two closed-loop
rounds, scored at 1, 4 and 16 steps ahead on fresh closed-loop data (8 runs from other training
periods, seed 11) and on the excitation data's validation trajectories. The numbers in the
tuning record of ``qpmpc/loop/defaults.py`` came from::

    PYTHONPATH=$PWD OMP_NUM_THREADS=1 python benchmarks/refit_errors.py

(data cached under ``runs/models``; a few minutes on one core the first time).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path


def main(cache_dir: str = "runs/models") -> int:
    from qpmpc.fancoil import FanCoil, fit_power_arx
    from qpmpc.loop.defaults import DEFAULT_CONFIG
    from surrogates.control_data import power_dataset
    from surrogates.dataset import TrajectoryDataset
    from surrogates.refit import closed_loop_dataset, prediction_errors, training_starts

    cfg = dataclasses.replace(DEFAULT_CONFIG, refit_iterations=0)
    ex = power_dataset(cache_dir, cfg, progress=True)
    rf = power_dataset(cache_dir, dataclasses.replace(cfg, refit_iterations=2), progress=True)
    path = Path(cache_dir) / f"{cfg.case}-closed-loop-check-8x{cfg.n_steps}-s11.npz"
    if path.exists():
        val = TrajectoryDataset.load(path)
    else:
        starts = training_starts(cfg.case, 8, cfg.n_steps * cfg.step_s, seed=11, step_s=cfg.step_s)
        val = closed_loop_dataset(ex, cfg, starts, cfg.n_steps)
        val.save(path)
    fc = FanCoil()
    dists = tuple(cfg.disturbances or ex.disturbance_names)
    print("| data | closed-loop check RMSE (K) at 1 / 4 / 16 steps | excitation val RMSE (K) at 1 / 4 / 16 steps |")
    print("|---|---|---|")
    for name, ds in (("excitation", ex), ("excitation + 2 closed-loop rounds", rf)):
        m = fit_power_arx(ds, ds.output_names, dists, fan_coil=fc, lags=cfg.lags)
        a = prediction_errors(m, val, dists, fc.zone_output)
        b = prediction_errors(m, ex.select("val"), dists, fc.zone_output)
        ra, rb = (" / ".join(f"{v:.3f}" for v in e.values()) for e in (a, b))
        print(f"| {name} | {ra} | {rb} |")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    raise SystemExit(main())
