"""Run artefacts in one standard layout, and the paper-style control figure.

A run folder holds

* ``run.json`` — case, planner, scenario, signal names, KPIs (BOPTEST ``/kpi``), the
  :meth:`~qpmpc.loop.runner.RunResult.summary` (median/p90 step time, fallbacks, faults) and
  the fault messages;
* ``steps.csv`` — one row per control step: time (s), source, status, objective, iterations,
  step / linearise / solve wall times (s), applied inputs, price;
* ``trajectories.csv`` — one row per time: time (s), measured outputs, comfort band (K),
  outdoor temperature (K) and global horizontal radiation (W/m²);
* ``control.png`` — zone temperatures with the comfort band, inputs, weather (:func:`plot_run`).

:func:`load_run` reads a folder back into a :class:`~qpmpc.loop.runner.RunResult`.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections import Counter
from pathlib import Path

import numpy as np

from qpmpc._json import jsonable
from qpmpc.loop.runner import RunResult

__all__ = ["load_run", "plot_run", "save_run"]

_STEP_COLS = ("source", "status", "objective", "iterations", "step_time_s", "linearize_time_s", "solve_time_s")


def save_run(result: RunResult, folder: str | os.PathLike[str]) -> Path:
    """Write ``run.json``, ``steps.csv`` and ``trajectories.csv``; returns the folder."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    meta = {"case": result.case, "planner": result.planner, "scenario": result.scenario,
            "outputs": list(result.outputs), "inputs": list(result.inputs),
            "comfort_outputs": list(result.comfort_outputs), "kpis": result.kpis,
            "summary": result.summary(), "messages": result.messages, "completed": result.completed}
    (out / "run.json").write_text(json.dumps(jsonable(meta), indent=1) + "\n")
    T = result.steps
    with open(out / "steps.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s", *_STEP_COLS, *result.inputs, *(f"price_{k}" for k in range(result.price.shape[1]))])
        for t in range(T):
            w.writerow([result.time_s[t], result.source[t], result.status[t], result.objective[t], result.iterations[t],
                        result.step_time_s[t], result.linearize_time_s[t], result.solve_time_s[t],
                        *result.u[t], *result.price[t]])
    with open(out / "trajectories.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s", *result.outputs, *(f"lower[{z}]" for z in result.comfort_outputs),
                    *(f"upper[{z}]" for z in result.comfort_outputs), "TDryBul", "HGloHor"])
        for t in range(T + 1):
            wx = result.weather[t] if t < T else np.full(2, np.nan)
            w.writerow([result.time_s[t], *result.y[t], *result.lower[t], *result.upper[t], *wx])
    return out


def _read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


def load_run(folder: str | os.PathLike[str]) -> RunResult:
    """Read a folder written by :func:`save_run`."""
    d = Path(folder)
    meta = json.loads((d / "run.json").read_text())
    _, steps = _read_csv(d / "steps.csv")
    _, traj = _read_csv(d / "trajectories.csv")
    nu, ny, nz = len(meta["inputs"]), len(meta["outputs"]), len(meta["comfort_outputs"])

    def f(s: str) -> float:
        return float(s) if s != "" else math.nan

    S = np.array([[f(x) for x in r[3:]] for r in steps]).reshape(len(steps), -1) if steps else np.zeros((0, 7 + nu))
    Tr = np.array([[f(x) for x in r] for r in traj])
    summ = meta.get("summary", {})
    return RunResult(
        case=meta["case"], planner=meta["planner"], scenario=meta["scenario"], outputs=tuple(meta["outputs"]),
        inputs=tuple(meta["inputs"]), comfort_outputs=tuple(meta["comfort_outputs"]), time_s=Tr[:, 0],
        y=Tr[:, 1:1 + ny], u=S[:, 5:5 + nu], source=[r[1] for r in steps], status=[r[2] for r in steps],
        objective=S[:, 0], iterations=S[:, 1].astype(np.int64), step_time_s=S[:, 2], linearize_time_s=S[:, 3],
        solve_time_s=S[:, 4], lower=Tr[:, 1 + ny:1 + ny + nz], upper=Tr[:, 1 + ny + nz:1 + ny + 2 * nz],
        weather=Tr[:-1, 1 + ny + 2 * nz:3 + ny + 2 * nz], price=S[:, 5 + nu:],
        kpis=meta["kpis"], faults=Counter(summ.get("faults", {})), messages=list(meta.get("messages", [])),
        wall_time_s=float(summ.get("wall_time_s") or 0.0), completed=bool(meta.get("completed", True)))


_KELVIN = 273.15


def _kelvin_inputs(runs: list[RunResult]) -> list[bool]:
    """Return which inputs are temperatures in K (plotted in °C).

    They are read from the case spec's unit, or for a case that is not registered here, from values that all lie
    in [200, 400].
    """
    ref = runs[0]
    try:
        from cases.specs import get_spec

        spec = get_spec(ref.case)
        return [spec.inputs[n].unit == "K" if n in spec.inputs else False for n in ref.inputs]
    except (ImportError, ValueError):
        out = []
        for j in range(len(ref.inputs)):
            v = np.concatenate([r.u[:, j] for r in runs])
            v = v[np.isfinite(v)]
            out.append(bool(v.size) and bool(((v > 200.0) & (v < 400.0)).all()))
        return out


def plot_run(results: RunResult | list[RunResult], path: str | os.PathLike[str], *, zone: int = 0) -> Path:
    """Plot the control figure: zone temperature and comfort band, inputs, weather (PNG).

    Temperatures are drawn in °C: the zone temperature, its comfort band, the outdoor temperature
    and every input whose unit is K (set-points such as ``fcu_oveTSup_u``).

    Several runs of the same case overlay (e.g. the baseline and each planner), one colour per
    run in every panel. Drawn on a bare :class:`matplotlib.figure.Figure`, so no pyplot backend
    is switched (a notebook keeps its inline backend).
    """
    from matplotlib.figure import Figure

    runs = [results] if isinstance(results, RunResult) else list(results)
    if not runs:
        raise ValueError("results: expected at least one run, got none")
    ref = runs[0]
    nu = len(ref.inputs)
    fig = Figure(figsize=(11, 2.2 * (2 + nu)))
    axes = fig.subplots(2 + nu, 1, sharex=True)
    colours = [f"C{k % 10}" for k in range(len(runs))]
    t0 = ref.time_s[0]
    days = (ref.time_s - t0) / 86400.0
    kelvin = _kelvin_inputs(runs)
    if ref.comfort_outputs:
        axes[0].fill_between(days, ref.lower[:, zone] - 273.15, ref.upper[:, zone] - 273.15, step="post",
                             color="0.88", label="comfort band")
        axes[0].set_ylabel(f"{ref.comfort_outputs[zone]}\n(°C)")
    for res, c in zip(runs, colours):
        d = (res.time_s - t0) / 86400.0
        k = res.outputs.index(res.comfort_outputs[zone]) if res.comfort_outputs else 0
        axes[0].plot(d, res.y[:, k] - 273.15, lw=1, color=c, label=res.planner)
        for j in range(nu):
            if np.isfinite(res.u[:, j]).any():
                shift = _KELVIN if kelvin[j] else 0.0
                axes[1 + j].step(d[:-1], res.u[:, j] - shift, where="post", lw=1, color=c, label=res.planner)
    axes[0].legend(loc="upper right", fontsize=7, ncol=min(len(runs) + 1, 4))
    for j, name in enumerate(ref.inputs):
        axes[1 + j].set_ylabel(f"{name}\n(°C)" if kelvin[j] else name, fontsize=8)
        if axes[1 + j].lines:
            axes[1 + j].legend(loc="upper right", fontsize=7)
    ax = axes[-1]
    ax.plot(days[:-1], ref.weather[:, 0] - 273.15, color="tab:red", lw=1)
    ax.set_ylabel("TDryBul (°C)", color="tab:red")
    ax2 = ax.twinx()
    ax2.plot(days[:-1], ref.weather[:, 1], color="tab:orange", lw=0.8)
    ax2.set_ylabel("HGloHor (W/m²)", color="tab:orange")
    ax.set_xlabel(f"days from the {ref.scenario.get('time_period') or 'run'} start")
    fig.suptitle(f"{ref.case}: {', '.join(r.planner for r in runs)}")
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    return out
