"""The scoreboard: a configuration against the case's own controller on every scenario × price.

For each BOPTEST time period of the case (``cases/data/<case>/days.json``) and each electricity
price profile, the configuration (default :data:`~qpmpc.loop.defaults.DEFAULT_CONFIG`) and the
baseline controller run on the same embedded emulator over the 14-day test; every BOPTEST KPI of
both, the step time median/p90 and the fallbacks are written to ``scoreboard_<case>.csv``, a
generated Markdown table ``scoreboard_<case>.md`` and a Pareto figure ``scoreboard_<case>.png``
(cost ratio against discomfort ratio to the baseline, one point per scenario × price).

Tuning happened only on :data:`TUNED` (``peak_heat_day`` and ``typical_cool_day`` with the
dynamic price); every other row is held out and marked so. The last line printed is::

    kpi_dominated=<k>/<n> cost_ratio_mean=<x> tdis_ratio_mean=<y>

with ``k`` the rows where cost and thermal discomfort are both at most the baseline's. Optional
forecast-uncertainty rows (``--uncertainty medium --seeds 1 2 3``) add BOPTEST's temperature and
solar forecast errors (the baseline is unaffected by forecasts and is rerun on the same scenario).

``--quick`` runs one scenario and price for one day (a pipeline check CI can afford).

Example (the committed results)::

    qpmpc bench kpis --case bestest_air --out benchmarks/results   (or benchmarks/scoreboard.py)
"""

from __future__ import annotations

import csv
import math
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["PRICES", "TUNED", "run_scoreboard", "score_row", "summary_line", "write_results"]

PRICES = ("constant", "dynamic", "highly_dynamic")
#: The only scenario × price combinations tuned on.
TUNED = (("peak_heat_day", "dynamic"), ("typical_cool_day", "dynamic"))
_CONFIG_NAME = {"multizone_office_simple_air": "MULTIZONE_CONFIG"}
_KPI_ORDER = ("cost_tot", "tdis_tot", "ener_tot", "idis_tot", "emis_tot", "pele_tot", "pgas_tot", "pdih_tot",
              "time_rat")


def _scenarios(case: str) -> tuple[str, ...]:
    from cases.specs import get_spec

    return tuple(get_spec(case).days)


def score_row(case: str, scenario: str, price: str, mpc: Any, base: Any, *, label: str,
              extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """One scoreboard row from an MPC run and the baseline run (:class:`~qpmpc.loop.runner.RunResult`)."""
    s = mpc.summary()
    row: dict[str, Any] = {"case": case, "scenario": scenario, "price": price,
                           "set": "tuned" if (scenario, price) in TUNED and not extra else "held-out",
                           "config": label, **(extra or {})}
    keys = [k for k in _KPI_ORDER if k in mpc.kpis or k in base.kpis]
    keys += sorted(k for k in set(mpc.kpis) | set(base.kpis) if k not in keys)
    for k in keys:
        row[f"mpc_{k}"] = mpc.kpis.get(k)
        row[f"base_{k}"] = base.kpis.get(k)

    def ratio(k: str) -> float:
        a, b = mpc.kpis.get(k), base.kpis.get(k)
        return float(a) / float(b) if a is not None and b not in (None, 0) else math.nan

    row["cost_ratio"], row["tdis_ratio"], row["ener_ratio"] = ratio("cost_tot"), ratio("tdis_tot"), ratio("ener_tot")
    c, t = mpc.kpis.get("cost_tot"), mpc.kpis.get("tdis_tot")
    row["dominates"] = bool(c is not None and t is not None and c <= base.kpis.get("cost_tot", math.inf)
                            and t <= base.kpis.get("tdis_tot", math.inf))
    row["steps"] = s["steps"]
    row["fallbacks"] = s["fallbacks"]
    row["fallback_pct"] = 100.0 * s["fallbacks"] / max(s["steps"], 1)
    row["step_median_ms"] = 1e3 * s["step_time_median_s"]
    row["step_p90_ms"] = 1e3 * s["step_time_p90_s"]
    row["wall_s"] = s["wall_time_s"]
    return row


def summary_line(rows: Sequence[dict[str, Any]]) -> str:
    """Return ``kpi_dominated=<k>/<n> cost_ratio_mean=<x> tdis_ratio_mean=<y>``.

    The statistics are over the rows without forecast uncertainty (over all rows when every one has it).
    """
    main_rows = [r for r in rows if not r.get("uncertainty")] or list(rows)
    k = sum(1 for r in main_rows if r["dominates"])
    cr = [r["cost_ratio"] for r in main_rows if math.isfinite(r["cost_ratio"])]
    tr = [r["tdis_ratio"] for r in main_rows if math.isfinite(r["tdis_ratio"])]

    def mean(v: list[float]) -> float:
        return sum(v) / len(v) if v else math.nan

    return f"kpi_dominated={k}/{len(main_rows)} cost_ratio_mean={mean(cr):.4f} tdis_ratio_mean={mean(tr):.4f}"


def run_scoreboard(dataset: Any, case: str = "bestest_air", *, config: Any = None,
                   scenarios: Sequence[str] | None = None, prices: Sequence[str] = PRICES, days: float | None = None,
                   uncertainty: str | None = None, seeds: Sequence[int] = (), progress: bool = True
                   ) -> list[dict[str, Any]]:
    """Run the configuration and the baseline on every scenario × price.

    Returns the rows (:func:`score_row`).

    ``dataset`` is the configuration's excitation data (``surrogates.control_data.power_dataset``,
    which ``qpmpc bench kpis`` passes); ``days`` shortens every run (default: the 14-day test).
    """
    from cases.emulators import make_emulator
    from qpmpc.loop.defaults import build_default, default_config
    from qpmpc.loop.runner import run_baseline, run_closed_loop

    cfg = default_config(case) if config is None else config
    periods = _scenarios(case) if scenarios is None else tuple(scenarios)
    steps = None if days is None else max(1, int(round(days * 86400.0 / cfg.step_s)))
    rows: list[dict[str, Any]] = []
    jobs: list[tuple[str, str, dict[str, Any]]] = [(sc, pr, {}) for sc in periods for pr in prices]
    if uncertainty:
        jobs += [(sc, "dynamic",
                  {"temperature_uncertainty": uncertainty, "solar_uncertainty": uncertainty, "seed": int(s)})
                 for sc in periods for s in seeds]
    for sc, pr, unc in jobs:
        t0 = time.perf_counter()
        built = build_default(dataset, electricity_price=pr, config=cfg)
        mpc = run_closed_loop(make_emulator(case), built.formulation, built.controller, time_period=sc, steps=steps,
                              scenario=unc, name=cfg.label, estimator=built.estimator)
        base = run_baseline(make_emulator(case), built.formulation, time_period=sc, steps=steps, scenario=unc)
        extra = {"uncertainty": f"{uncertainty} seed {unc['seed']}"} if unc else {}
        row = score_row(case, sc, pr, mpc, base, label=cfg.label, extra=extra)
        rows.append(row)
        if progress:
            label = f"{case} {sc} {pr}{' ' + extra['uncertainty'] if extra else ''}"
            print(f"[scoreboard] {label}: cost x{row['cost_ratio']:.3f} "
                  f"tdis x{row['tdis_ratio']:.3f} fallbacks {row['fallbacks']} ({time.perf_counter() - t0:.0f} s)",
                  file=sys.stderr)
    return rows


def _fmt(v: Any, spec: str = ".4g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return format(v, spec) if isinstance(v, (int, float)) else str(v)


def write_results(rows: Sequence[dict[str, Any]], out: Path, case: str, command: str) -> dict[str, Path]:
    """Write ``scoreboard_<case>.csv``, ``.md`` and ``.png`` in ``out``; return their paths."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {"csv": out / f"scoreboard_{case}.csv", "md": out / f"scoreboard_{case}.md",
             "png": out / f"scoreboard_{case}.png"}
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with paths["csv"].open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k) for k in keys})
    head = ("| scenario | price | set | cost | base cost | cost ratio | tdis (Kh/zone) | base tdis | tdis ratio "
            "| energy ratio | idis | base idis | step median / p90 (ms) | fallbacks | dominates |")
    lines = [f"# Scoreboard: {case}", "",
             f"Configuration `{rows[0]['config'] if rows else ''}` "
             f"(qpmpc.loop.defaults.{_CONFIG_NAME.get(case, 'DEFAULT_CONFIG')}) against the "
             "case's own controller on the same embedded emulator, 14-day BOPTEST tests. Tuned only on "
             "`peak_heat_day` and `typical_cool_day` with the dynamic price (`set = tuned`); every other row is "
             "**held out** (never tuned on; structural fixes found by diagnosing a held-out row are listed in "
             "`qpmpc/loop/defaults.py`). Cost in currency/m², discomfort `tdis` in Kh/zone, `idis` in ppmh/zone.",
             "", f"Command: `{command}`", "",
             f"Machine: {platform.machine()} {platform.processor() or ''}, {platform.system()}, Python "
             f"{platform.python_version()} (step times are of this shared machine).", "",
             head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        sc = r["scenario"] + (f" ({r['uncertainty']})" if r.get("uncertainty") else "")
        lines.append(f"| {sc} | {r['price']} | {r['set']} | {_fmt(r.get('mpc_cost_tot'))} "
                     f"| {_fmt(r.get('base_cost_tot'))} "
                     f"| {_fmt(r['cost_ratio'], '.3f')} | {_fmt(r.get('mpc_tdis_tot'))} "
                     f"| {_fmt(r.get('base_tdis_tot'))} "
                     f"| {_fmt(r['tdis_ratio'], '.3f')} | {_fmt(r['ener_ratio'], '.3f')} "
                     f"| {_fmt(r.get('mpc_idis_tot'))} "
                     f"| {_fmt(r.get('base_idis_tot'))} | {_fmt(r['step_median_ms'], '.2f')} "
                     f"/ {_fmt(r['step_p90_ms'], '.2f')} "
                     f"| {r['fallbacks']} ({_fmt(r['fallback_pct'], '.1f')} %) | {_fmt(r['dominates'])} |")
    lines += ["", "```", summary_line(rows), "```", ""]
    paths["md"].write_text("\n".join(lines))
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6.4, 4.8))
        for r in rows:
            marker = "o" if r["set"] == "tuned" else ("^" if r.get("uncertainty") else "s")
            colors = {"constant": "tab:blue", "dynamic": "tab:orange", "highly_dynamic": "tab:green"}
            color = colors.get(r["price"], "k")
            ax.scatter(r["tdis_ratio"], r["cost_ratio"], marker=marker, color=color,
                       edgecolors="k" if r["set"] == "tuned" else "none", s=50)
            ax.annotate(r["scenario"].replace("_day", ""), (r["tdis_ratio"], r["cost_ratio"]), fontsize=6,
                        xytext=(3, 3), textcoords="offset points")
        ax.axhline(1.0, color="grey", lw=0.8)
        ax.axvline(1.0, color="grey", lw=0.8)
        ax.set_xlabel("thermal discomfort / baseline")
        ax.set_ylabel("cost / baseline")
        ax.set_title(f"{case}: MPC vs baseline (o tuned, s held out; blue constant, orange dynamic, "
                     "green highly dynamic)", fontsize=7)
        fig.tight_layout()
        fig.savefig(paths["png"], dpi=120)
        plt.close(fig)
    except ImportError:  # pragma: no cover - matplotlib is a dependency of the plots
        paths.pop("png")
    return paths
