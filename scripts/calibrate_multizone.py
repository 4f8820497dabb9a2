"""Calibrate the reduced-order ``multizone_office_simple_air`` physics and write its report.

Fits a few envelope/HVAC parameters of :class:`cases.emulators.multizone_office_simple_air.MultizoneParams`
by least squares to BOPTEST's baseline-control reference series (zone temperatures, heat-pump,
chiller and fan powers), then evaluates (out of the fit):

* per-zone temperature RMSE and power/energy errors on every reference series;
* annual heat-pump / chiller loads against ``resources/sim_heat_cool.csv`` (magnitude, monthly
  seasonality);
* 14-day baseline KPIs of all five scenarios against the published baselines.

Usage::

    nice -n 19 taskset -c 1 .venv/bin/python scripts/calibrate_multizone.py [--fit] [--report]

``--fit`` refits and writes ``cases/data/multizone_office_simple_air/calibration/params.json``;
``--report`` (default when neither is given: both) writes
``cases/data/multizone_office_simple_air/calibration/metrics.json`` and
``docs/calibration/multizone_office_simple_air.md`` with its PNG plots. Reads the shared BOPTEST
snapshot (``/work/shared/boptest/multizone_office_simple_air``) for ``sim_heat_cool.csv``.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# the repo's packages import after ROOT is on sys.path, so that the script runs from any directory
from cases.boundary import BoundaryData  # noqa: E402 - needs ROOT on sys.path (above)
from cases.emulators.base import EmbeddedEmulator  # noqa: E402 - needs ROOT on sys.path (above)
from cases.emulators.multizone_office_simple_air import (  # noqa: E402 - needs ROOT on sys.path (above)
    PARAMS_PATH,
    PRIOR_PARAMS,
    ZONES,
    MultizoneParams,
    MultizonePhysics,
    chiller_cop,
)
from cases.specs import DATA_DIR  # noqa: E402 - needs ROOT on sys.path (above)

CASE = "multizone_office_simple_air"
REF = DATA_DIR / CASE / "reference"
SHARED_REF = Path("/work/shared/boptest") / CASE / "reference"
SHARED = Path("/work/shared/boptest") / CASE
DOCS = ROOT / "docs" / "calibration"
CAL_DIR = PARAMS_PATH.parent
CAP = {"cor": "Cor", "eas": "Eas", "nor": "Nor", "sou": "Sou", "wes": "Wes"}
PERIODS = ("peak_heat_day", "typical_heat_day", "peak_cool_day", "typical_cool_day", "mix_day")
#: reference series of the snapshot (only two of the five ``results_<period>`` files exist)
SERIES = ("results_initialize_initial", "results_initialize_advance", "results_set_scenario",
          "results_peak_heat_day", "results_typical_cool_day")
FIT_SERIES = ("results_initialize_advance", "results_peak_heat_day", "results_typical_cool_day")
#: parameters fitted, with (lower, upper) bounds
#: (``air_capacity_factor`` is not fitted: the 500-point series cannot resolve the fast air
#: node, so it is fixed at 1.7 from the 86-s resolved 06:00 transient of
#: ``results_initialize_initial``: the core cools 1.4 K in ~8 min under ~16 kW of cold supply
#: air, i.e. ~5.5 MJ/K = 1.7 x the air heat capacity.)
AIR_CAPACITY_FACTOR = 1.7
FIT_BOUNDS: dict[str, tuple[float, float]] = {
    "mass_capacity_j_m2k": (2e4, 6e5),
    "h_mass_w_m2k": (0.5, 20.0),
    "u_wall_w_m2k": (0.1, 3.0),
    "u_window_w_m2k": (0.5, 6.0),
    "shgc_factor": (0.3, 2.0),
    "infiltration_ach_per_h": (1e-3, 2.0),
    "interzone_w_k": (10.0, 5000.0),
}
TZON = {z: f"hvac_reaZon{CAP[z]}_TZon_y" for z in ZONES}
POWERS = ("heaPum_reaPHeaPum_y", "chi_reaPChi_y", "hvac_reaAhu_PFanSup_y")


def read_series(name: str) -> dict[str, np.ndarray]:
    """A reference CSV as ``{column: array}`` (vendored copy, else the shared snapshot)."""
    path = REF / f"{name}.csv"
    if not path.exists():
        path = SHARED_REF / f"{name}.csv"
    with path.open() as fh:
        rows = list(csv.reader(fh))
    data = np.array([[float(v) if v != "" else np.nan for v in r] for r in rows[1:]])
    return {h: data[:, i] for i, h in enumerate(rows[0])}


def simulate(params: MultizoneParams, t0: float, t1: float, bd: BoundaryData,
             chunk_s: float = 86400.0) -> dict[str, np.ndarray]:
    """Baseline simulation from a cold start at ``t0`` to ``t1``: 30-s samples incl. ``t0``."""
    ph = MultizonePhysics(params)
    first = ph.reset(t0, bd)
    parts = []
    t = t0
    while t < t1 - 1e-6:
        t_next = min(t + chunk_s, t1)
        parts.append(ph.simulate(t, t_next, {}, bd))
        t = t_next
    return {k: np.concatenate([[first[k]]] + [p[k] for p in parts]) for k in parts[0]}


def compare(ref: dict[str, np.ndarray], sim: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Simulated series linearly interpolated at the reference times (as BOPTEST resamples)."""
    t = ref["time"]
    return {k: np.interp(t, sim["time"], sim[k]) for k in ref if k != "time" and k in sim}


def _span(ref: dict[str, np.ndarray]) -> tuple[float, float]:
    return float(ref["time"][0]), float(ref["time"][-1])


def residuals(params: MultizoneParams, refs: dict[str, dict[str, np.ndarray]],
              bd: BoundaryData) -> np.ndarray:
    """Fit residuals: zone temperatures (K) and plant powers (per 5 kW, 0.5 weight)."""
    out = []
    for ref in refs.values():
        t0, t1 = _span(ref)
        sim = compare(ref, simulate(params, t0, t1, bd))
        for z in ZONES:
            if TZON[z] in ref:
                out.append(sim[TZON[z]] - ref[TZON[z]])
        for p in ("heaPum_reaPHeaPum_y", "chi_reaPChi_y"):
            if p in ref:
                out.append(0.5 * (sim[p] - ref[p]) / 5000.0)
    r = np.concatenate(out)
    return np.where(np.isfinite(r), r, 10.0)


class _Budget(Exception):
    """Raised inside the objective when the evaluation budget is spent."""


def fit(bd: BoundaryData, max_evals: int) -> tuple[MultizoneParams, dict[str, float]]:
    """Bounded least squares (scipy ``trf``) in log-parameter space from the current defaults.

    The start is ``MultizoneParams()`` (the stored calibration, or the priors without one).

    Stops after ``max_evals`` objective evaluations (Jacobian columns included) and keeps the
    best point seen.
    """
    from scipy.optimize import least_squares

    refs = {n: read_series(n) for n in FIT_SERIES}
    names = list(FIT_BOUNDS)
    base = MultizoneParams.from_dict({**MultizoneParams().to_dict(),
                                      "air_capacity_factor": AIR_CAPACITY_FACTOR})
    x0 = np.log([getattr(base, n) for n in names])
    lo = np.log([FIT_BOUNDS[n][0] for n in names])
    hi = np.log([FIT_BOUNDS[n][1] for n in names])
    x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
    best: dict[str, object] = {"cost": np.inf, "x": x0}
    count = [0]

    def fun(x: np.ndarray) -> np.ndarray:
        if count[0] >= max_evals:
            raise _Budget
        count[0] += 1
        p = MultizoneParams.from_dict({**base.to_dict(), **dict(zip(names, np.exp(x)))})
        r = residuals(p, refs, bd)
        cost = 0.5 * float(r @ r)
        if cost < float(best["cost"]):  # type: ignore[arg-type]
            best["cost"], best["x"] = cost, x.copy()
            print(f"  eval {count[0]:3d} cost {cost:.2f} (best) "
                  + json.dumps({n: round(float(v), 4) for n, v in zip(names, np.exp(x))}),
                  flush=True)
        return r

    tic = time.time()
    status = 0.0
    try:
        sol = least_squares(fun, x0, bounds=(lo, hi), x_scale=1.0, diff_step=0.05,
                            max_nfev=max_evals, method="trf")
        status = float(sol.status)
    except _Budget:
        status = -2.0  # evaluation budget spent
    x_best = np.asarray(best["x"])
    vals = {**base.to_dict(), **dict(zip(names, np.exp(x_best).tolist()))}
    info = {"cost": float(best["cost"]), "evaluations": float(count[0]),  # type: ignore[arg-type]
            "seconds": round(time.time() - tic, 1), "status": status}
    return MultizoneParams.from_dict(vals), info


# ---------------------------------------------------------------------------------- evaluation
def series_metrics(params: MultizoneParams, bd: BoundaryData
                   ) -> tuple[dict[str, dict[str, float]], dict[str, dict[str, np.ndarray]]]:
    """Per-series zone RMSE (K), power RMSE (kW) and energy errors (%) on every reference."""
    out: dict[str, dict[str, float]] = {}
    curves = {}
    for name in SERIES:
        ref = read_series(name)
        t0, t1 = _span(ref)
        raw = simulate(params, t0, t1, bd)
        sim = compare(ref, raw)
        m: dict[str, float] = {}
        for z in ZONES:
            if TZON[z] in ref:
                m[f"rmse_{z}_K"] = float(np.sqrt(np.mean((sim[TZON[z]] - ref[TZON[z]]) ** 2)))
        for z in ZONES:
            c = f"hvac_reaZon{CAP[z]}_CO2Zon_y"
            ok = np.isfinite(ref[c]) if c in ref else None
            if ok is not None and ok.any():
                e = sim[c][ok] - ref[c][ok]
                m[f"co2_rmse_{z}_ppm"] = float(np.sqrt(np.mean(e ** 2)))
                m[f"co2_bias_{z}_ppm"] = float(np.mean(e))
                m[f"co2_max_{z}_ppm_ref"] = float(np.max(ref[c][ok]))
                m[f"co2_max_{z}_ppm_sim"] = float(np.max(sim[c][ok]))
        for p in POWERS:
            if p in ref:
                m[f"rmse_{p}_kW"] = float(np.sqrt(np.mean((sim[p] - ref[p]) ** 2))) / 1e3
                e_ref = float(np.trapezoid(ref[p], ref["time"])) / 3.6e6
                e_sim = float(np.trapezoid(sim[p], ref["time"])) / 3.6e6
                m[f"energy_{p}_kWh_ref"] = e_ref
                m[f"energy_{p}_kWh_sim"] = e_sim
        out[name] = m
        curves[name] = {"time": ref["time"], "ref": ref, "sim": sim}
        if name == RING_SERIES:
            curves[name]["raw"] = raw
            m.update(ringing_metrics(ref, raw))
    return out, curves


#: zone temperature RMSE target (K) on every reference series (issue 20)
RMSE_TARGET_K = 0.5
#: the reference series of the ringing check (January, heating all day)
RING_SERIES = "results_peak_heat_day"


def _occupied_diff_std(t: np.ndarray, y: np.ndarray, first_h: float) -> float:
    """Std (K) of the 15-min differences of ``y(t)`` (linear interpolation on a 900-s grid) whose
    end lies in the occupied period, from ``first_h`` (h) to 19:00."""
    g = np.arange(t[0], t[-1], 900.0)
    d = np.diff(np.interp(g, t, y))
    tod = g[1:] % 86400.0
    sel = (tod >= first_h * 3600.0) & (tod < 19.0 * 3600.0)
    return float(np.std(d[sel]))


def ringing_metrics(ref: dict[str, np.ndarray], raw: dict[str, np.ndarray]) -> dict[str, float]:
    """Short-period zone-temperature variation, model / BOPTEST (issue 20's ringing target).

    Std of the 15-min differences during occupied hours (06:00-19:00, and 07:00-19:00 without
    the morning start), per zone of the reference. ``ratio``: the model sampled at the
    reference's own times (~26 min) and resampled exactly as BOPTEST's series (so both pass the
    same interpolation); ``ratio_raw``: the model's 30-s series on the 15-min grid.
    """
    m: dict[str, float] = {}
    t = ref["time"]
    for z in ZONES:
        k = TZON[z]
        if k not in ref:
            continue
        at_ref = np.interp(t, raw["time"], raw[k])
        for tag, first in (("06", 6.0), ("07", 7.0)):
            b = _occupied_diff_std(t, ref[k], first)
            m[f"ring_{z}_{tag}_std_ref_K"] = b
            m[f"ring_{z}_{tag}_ratio"] = _occupied_diff_std(t, at_ref, first) / b
            m[f"ring_{z}_{tag}_ratio_raw"] = _occupied_diff_std(raw["time"], raw[k], first) / b
    return m


def read_sim_heat_cool() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``sim_heat_cool.csv``: time (s), heat-pump heat (W), chiller cooling (W)."""
    data = np.genfromtxt(SHARED / "resources" / "sim_heat_cool.csv", delimiter=",",
                         skip_header=1)
    return data[:, 0], data[:, 1], np.abs(data[:, 2])


def annual_loads(params: MultizoneParams, bd: BoundaryData) -> dict[str, object]:
    """Annual and monthly heat-pump heat and chiller cooling (kWh): model vs ``sim_heat_cool``.

    The model year starts cold on 1 January (as BOPTEST's annual run); heat = AHU heating coil
    + reheat coils, cooling = AHU coil sensible + latent (the heat pump condenser and chiller
    evaporator heat flows of the real model, without distribution losses).
    """
    ph = MultizonePhysics(params)
    ph.reset(0.0, bd)
    year = 365 * 86400.0
    q_h, q_c, times = [], [], []
    t = 0.0
    cop_h = []
    while t < year - 1e-6:
        t1 = min(t + 86400.0, year)
        r = ph.simulate(t, t1, {}, bd)
        times.append(r["time"])
        # heat = P_hp * COP; cooling = P_chi * COP (recover from the measurement maps)
        t_out = r["weaSta_reaWeaTDryBul_y"]
        cop = 0.3 * 318.15 / np.maximum(318.15 - (t_out - params.hp_evaporator_approach_k), 5.0)
        q_h.append(r["heaPum_reaPHeaPum_y"] * cop)
        q_c.append(r["chi_reaPChi_y"] * chiller_cop(t_out))
        cop_h.append(cop)
        t = t1
    tm = np.concatenate(times)
    qh = np.concatenate(q_h)
    qc = np.concatenate(q_c)
    t_ref, h_ref, c_ref = read_sim_heat_cool()
    month_edges = np.cumsum([0, 31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31]) * 86400.0

    def monthly(t: np.ndarray, q: np.ndarray) -> list[float]:
        out = []
        for a, b in zip(month_edges[:-1], month_edges[1:]):
            m = (t >= a) & (t <= b)
            out.append(float(np.trapezoid(q[m], t[m])) / 3.6e6)
        return out

    return {
        "heating_kWh_model": float(np.trapezoid(qh, tm)) / 3.6e6,
        "cooling_kWh_model": float(np.trapezoid(qc, tm)) / 3.6e6,
        "heating_kWh_ref": float(np.trapezoid(h_ref, t_ref)) / 3.6e6,
        "cooling_kWh_ref": float(np.trapezoid(c_ref, t_ref)) / 3.6e6,
        "heating_peak_kW_model": float(qh.max()) / 1e3,
        "cooling_peak_kW_model": float(qc.max()) / 1e3,
        "heating_peak_kW_ref": float(h_ref.max()) / 1e3,
        "cooling_peak_kW_ref": float(c_ref.max()) / 1e3,
        "monthly_heating_kWh_model": monthly(tm, qh),
        "monthly_heating_kWh_ref": monthly(t_ref, h_ref),
        "monthly_cooling_kWh_model": monthly(tm, qc),
        "monthly_cooling_kWh_ref": monthly(t_ref, c_ref),
    }


def published_kpis() -> dict[str, dict[str, float]]:
    """Published 14-day baseline KPIs (vendored ``baseline_kpis_14day.csv``), by scenario label."""
    out: dict[str, dict[str, float]] = {}
    with (REF / "baseline_kpis_14day.csv").open() as fh:
        for row in csv.DictReader(fh):
            price = row["Scenario"].split("+")[0]
            out[f"{row['test_day']}|{price}"] = {
                k: float(row[k]) for k in ("tdis_tot", "idis_tot", "ener_tot", "emis_tot",
                                           "pele_tot", "cost_tot")}
    return out


def scenario_kpis(params: MultizoneParams) -> dict[str, dict[str, float]]:
    """Our 14-day baseline KPIs (7-day warmup, 900-s steps) for the 5 periods x 3 prices."""
    out: dict[str, dict[str, float]] = {}
    for period in PERIODS:
        emu = EmbeddedEmulator(MultizonePhysics(params))
        emu.set_step(900.0)
        emu.set_scenario({"time_period": period, "electricity_price": "constant"})
        while emu.advance({}):
            pass
        for price in ("constant", "dynamic", "highly_dynamic"):
            emu.scenario["electricity_price"] = price
            k = emu.get_kpis()
            out[f"{period}|{price}"] = {key: float(v) for key, v in k.items()
                                        if v is not None and key != "time_rat"}
    return out


# ---------------------------------------------------------------------------------- report
def _plots(curves: dict[str, dict[str, np.ndarray]], annual: dict[str, object]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    DOCS.mkdir(parents=True, exist_ok=True)
    names = []
    for name in ("results_set_scenario", "results_peak_heat_day", "results_typical_cool_day"):
        c = curves[name]
        ref, sim = c["ref"], c["sim"]
        d = c["time"] / 86400.0
        zones = [z for z in ZONES if TZON[z] in ref]
        fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
        for i, z in enumerate(zones):
            axes[0].plot(d, ref[TZON[z]] - 273.15, color=f"C{i}", lw=1.0, label=f"{z} BOPTEST")
            axes[0].plot(d, sim[TZON[z]] - 273.15, color=f"C{i}", lw=1.0, ls="--",
                         label=f"{z} model")
        axes[0].set_ylabel("zone T (degC)")
        axes[0].legend(ncol=5, fontsize=7)
        for i, p in enumerate(("heaPum_reaPHeaPum_y", "chi_reaPChi_y")):
            axes[1].plot(d, ref[p] / 1e3, color=f"C{i}", lw=1.0, label=f"{p} BOPTEST")
            axes[1].plot(d, sim[p] / 1e3, color=f"C{i}", lw=1.0, ls="--", label=f"{p} model")
        axes[1].set_ylabel("power (kW)")
        axes[1].legend(fontsize=7)
        p = "hvac_reaAhu_PFanSup_y"
        axes[2].plot(d, ref[p] / 1e3, lw=1.0, label="fan BOPTEST")
        axes[2].plot(d, sim[p] / 1e3, lw=1.0, ls="--", label="fan model")
        axes[2].set_ylabel("fan power (kW)")
        axes[2].set_xlabel("day of year")
        axes[2].legend(fontsize=7)
        fig.suptitle(f"{CASE}: {name} (baseline control)")
        fig.tight_layout()
        fname = f"multizone_office_simple_air_{name.replace('results_', '')}.png"
        fig.savefig(DOCS / fname, dpi=80)
        plt.close(fig)
        names.append(fname)
    names.append(_morning_plot(plt, curves[RING_SERIES]))
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.5))
    months = np.arange(1, 13)
    for ax, kind in zip(axes, ("heating", "cooling")):
        ax.bar(months - 0.2, np.array(annual[f"monthly_{kind}_kWh_ref"]) / 1e3, 0.4,
               label="sim_heat_cool.csv")
        ax.bar(months + 0.2, np.array(annual[f"monthly_{kind}_kWh_model"]) / 1e3, 0.4,
               label="model")
        ax.set_title(f"monthly {kind} load (MWh)")
        ax.set_xticks(months)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fname = "multizone_office_simple_air_annual.png"
    fig.savefig(DOCS / fname, dpi=80)
    plt.close(fig)
    names.append(fname)
    return names


def _morning_plot(plt, c: dict[str, dict[str, np.ndarray]]) -> str:
    """Zone temperatures after the morning start, BOPTEST vs model (30-s), on three mornings of
    the ringing series; returns the file name."""
    ref, raw = c["ref"], c["raw"]
    day0 = np.floor(ref["time"][0] / 86400.0)
    zones = [z for z in ZONES if TZON[z] in ref]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8), sharey=True)
    for ax, day in zip(axes, (day0 + 2, day0 + 3, day0 + 4)):
        t0, t1 = (day * 86400.0 + 4.0 * 3600.0), (day * 86400.0 + 13.0 * 3600.0)
        for i, z in enumerate(zones):
            sel = (ref["time"] >= t0) & (ref["time"] <= t1)
            ax.plot((ref["time"][sel] - day * 86400.0) / 3600.0, ref[TZON[z]][sel] - 273.15,
                    color=f"C{i}", marker=".", lw=1.0, label=f"{z} BOPTEST")
            sel = (raw["time"] >= t0) & (raw["time"] <= t1)
            ax.plot((raw["time"][sel] - day * 86400.0) / 3600.0, raw[TZON[z]][sel] - 273.15,
                    color=f"C{i}", ls="--", lw=1.0, label=f"{z} model")
        ax.axhline(20.0, color="k", lw=0.5)
        ax.set_title(f"day {int(day) + 1}")
        ax.set_xlabel("hour")
    axes[0].set_ylabel("zone T (degC)")
    axes[0].legend(fontsize=7, ncol=2)
    fig.suptitle(f"{CASE}: {RING_SERIES.replace('results_', '')}, morning start (baseline control)")
    fig.tight_layout()
    fname = "multizone_office_simple_air_morning_start.png"
    fig.savefig(DOCS / fname, dpi=80)
    plt.close(fig)
    return fname


def report(params: MultizoneParams, bd: BoundaryData, fit_info: dict[str, float] | None) -> None:
    """Compute every metric, write ``metrics.json`` and the markdown report with plots."""
    tic = time.time()
    series, curves = series_metrics(params, bd)
    print(f"series metrics {time.time() - tic:.1f} s", flush=True)
    annual = annual_loads(params, bd)
    print(f"annual loads {time.time() - tic:.1f} s", flush=True)
    kpis = scenario_kpis(params)
    print(f"scenario KPIs {time.time() - tic:.1f} s", flush=True)
    pub = published_kpis()
    metrics = {"series": series, "annual": annual, "kpis_model": kpis, "kpis_published": pub}
    CAL_DIR.mkdir(parents=True, exist_ok=True)
    (CAL_DIR / "metrics.json").write_text(json.dumps(metrics, indent=1) + "\n")
    pngs = _plots(curves, annual)
    _write_markdown(params, series, annual, kpis, pub, pngs, fit_info)


def _pct(a: float, b: float) -> str:
    return f"{100.0 * (a - b) / b:+.1f} %" if b != 0 else ("0" if a == 0 else "n/a")


def _write_markdown(params: MultizoneParams, series: dict[str, dict[str, float]],
                    annual: dict[str, object], kpis: dict[str, dict[str, float]],
                    pub: dict[str, dict[str, float]], pngs: list[str],
                    fit_info: dict[str, float] | None) -> None:
    lines = [
        "# Calibration of the reduced-order `multizone_office_simple_air` emulator",
        "",
        "Generated by `nice -n 19 taskset -c 1 .venv/bin/python scripts/calibrate_multizone.py` "
        "(model: `cases/emulators/multizone_office_simple_air.py`; parameters: "
        "`cases/data/multizone_office_simple_air/calibration/params.json`; all numbers: "
        "`metrics.json` beside it).",
        "",
        "The model is a reduced-order RC + static-HVAC model (two first-order lags: AHU coil "
        "section, terminal reheat; a duct-pressure start-up ramp) written for this project, not "
        "BOPTEST's Modelica model; the numbers below say how close it is under BOPTEST's "
        "baseline control. Targets (issue 20, tightening issue 4's): zone RMSE <= 0.5 K per "
        "zone on each reference series; baseline `ener_tot` within +-10 % and `tdis_tot` within "
        "+-15 % of the published 14-day baselines; `idis_tot` within +-30 % where BOPTEST's is "
        "non-zero; no ringing (std of the 15-min zone-temperature differences during occupied "
        "heating within 1.5 x BOPTEST's on `results_peak_heat_day`); annual heating/cooling "
        "within +-15 % of `sim_heat_cool.csv` (issue 4).",
        "",
        "## Parameters",
        "",
        "| parameter | prior | calibrated |",
        "|---|---|---|",
    ]
    for k, v in params.to_dict().items():
        mark = " (fitted)" if k in FIT_BOUNDS else ""
        lines.append(f"| `{k}`{mark} | {PRIOR_PARAMS[k]:.4g} | {v:.4g} |")
    if fit_info:
        lines += ["", f"Fit: {fit_info}", ""]
    lines += ["", "## Zone temperature RMSE (K) on the reference series", "",
              "Fit series: " + ", ".join(f"`{s}`" for s in FIT_SERIES) + "; the others "
              "(`results_initialize_initial`, `results_set_scenario`) are out of the fit "
              "(`results_set_scenario` overlaps the first 7 days of `results_peak_heat_day`). "
              "`results_<period>` hold only the core, north and west zone temperatures.", "",
              "| series | " + " | ".join(ZONES) + " | target met |",
              "|---|" + "---|" * (len(ZONES) + 1)]
    for name, m in series.items():
        vals = [m.get(f"rmse_{z}_K") for z in ZONES]
        ok = all(v <= RMSE_TARGET_K for v in vals if v is not None)
        lines.append(f"| `{name}` | " + " | ".join("–" if v is None else f"{v:.2f}"
                                                   for v in vals) + f" | {'yes' if ok else 'NO'} |")
    lines += ["", "## Zone CO2 on the reference series", "",
              "`results_<period>` hold the CO2 of the south and east zones only, the other "
              "series every zone's. RMSE and mean error (model - BOPTEST) over every sample, "
              "maxima, ppm; limit `UpperCO2` 894 ppm.", "",
              "| series | zone | RMSE | mean error | max BOPTEST | max model |",
              "|---|---|---|---|---|---|"]
    for name, m in series.items():
        for z in ZONES:
            if f"co2_rmse_{z}_ppm" in m:
                lines.append(f"| `{name}` | {z} | {m[f'co2_rmse_{z}_ppm']:.0f} | "
                             f"{m[f'co2_bias_{z}_ppm']:+.0f} | {m[f'co2_max_{z}_ppm_ref']:.0f} | "
                             f"{m[f'co2_max_{z}_ppm_sim']:.0f} |")
    ring = series[RING_SERIES]
    lines += ["", "## Ringing after the morning start", "",
              f"`{RING_SERIES}`: std of the 15-min zone-temperature differences during occupied "
              "hours, BOPTEST (K) and model / BOPTEST; `resampled`: the model taken at "
              "BOPTEST's ~26-min sample times and interpolated to the 15-min grid as BOPTEST's "
              "series is (the like-for-like ratio, the target's), `30-s`: the model's own "
              "series. 06-19 h includes the morning start, 07-19 h is the rest of the day.", "",
              "| zone | hours | BOPTEST std (K) | ratio resampled | ratio 30-s | target <= 1.5 |",
              "|---|---|---|---|---|---|"]
    for z in ZONES:
        for tag, hours in (("06", "06-19"), ("07", "07-19")):
            if f"ring_{z}_{tag}_ratio" in ring:
                r = ring[f"ring_{z}_{tag}_ratio"]
                lines.append(f"| {z} | {hours} | {ring[f'ring_{z}_{tag}_std_ref_K']:.3f} | "
                             f"{r:.2f} | {ring[f'ring_{z}_{tag}_ratio_raw']:.2f} | "
                             f"{'met' if r <= 1.5 else 'MISSED'} |")
    lines += ["", "## Power and energy on the reference series", "",
              "| series | signal | RMSE (kW) | energy BOPTEST (kWh) | energy model (kWh) | error |",
              "|---|---|---|---|---|---|"]
    for name, m in series.items():
        for p in POWERS:
            if f"rmse_{p}_kW" in m:
                er, es = m[f"energy_{p}_kWh_ref"], m[f"energy_{p}_kWh_sim"]
                lines.append(f"| `{name}` | `{p}` | {m[f'rmse_{p}_kW']:.2f} | {er:.1f} | "
                             f"{es:.1f} | {_pct(es, er)} |")
    a = annual
    lines += ["", "## Annual plant loads vs `sim_heat_cool.csv`", "",
              "| load | BOPTEST (kWh) | model (kWh) | error | peak BOPTEST (kW) | peak model (kW) |",
              "|---|---|---|---|---|---|"]
    for kind in ("heating", "cooling"):
        lines.append(f"| {kind} | {a[f'{kind}_kWh_ref']:.0f} | {a[f'{kind}_kWh_model']:.0f} | "
                     f"{_pct(a[f'{kind}_kWh_model'], a[f'{kind}_kWh_ref'])} | "
                     f"{a[f'{kind}_peak_kW_ref']:.1f} | {a[f'{kind}_peak_kW_model']:.1f} |")
    lines += ["", "Monthly (kWh, BOPTEST / model):", "",
              "| month | heating BOPTEST | heating model | cooling BOPTEST | cooling model |",
              "|---|---|---|---|---|"]
    for i in range(12):
        lines.append(f"| {i + 1} | {a['monthly_heating_kWh_ref'][i]:.0f} | "
                     f"{a['monthly_heating_kWh_model'][i]:.0f} | "
                     f"{a['monthly_cooling_kWh_ref'][i]:.0f} | "
                     f"{a['monthly_cooling_kWh_model'][i]:.0f} |")
    lines += ["", "## 14-day baseline KPIs vs the published baselines", "",
              "7-day warmup + 14-day test, 900-s steps, baseline control (`advance({})`); "
              "published values: BOPTEST `baselines/csv` (vendored `baseline_kpis_14day.csv`). "
              "Only `cost_tot` depends on the price scenario.", "",
              "| period | KPI | published | model | error | target |", "|---|---|---|---|---|---|"]
    for period in PERIODS:
        km, kp = kpis[f"{period}|constant"], pub[f"{period}|constant"]
        for key, tol in (("ener_tot", 10.0), ("tdis_tot", 15.0), ("idis_tot", 30.0),
                         ("emis_tot", None), ("pele_tot", None)):
            err = 100.0 * (km[key] - kp[key]) / kp[key] if kp[key] else None
            tgt = "–" if tol is None or (key == "idis_tot" and not kp[key]) else (
                "met" if err is not None and abs(err) <= tol else "MISSED")
            lines.append(f"| {period} | `{key}` | {kp[key]:.4g} | {km[key]:.4g} | "
                         f"{'n/a' if err is None else f'{err:+.1f} %'} | {tgt} |")
        for price in ("constant", "dynamic", "highly_dynamic"):
            a_, b_ = kpis[f"{period}|{price}"]["cost_tot"], pub[f"{period}|{price}"]["cost_tot"]
            lines.append(f"| {period} | `cost_tot` ({price}) | {b_:.4g} | {a_:.4g} | "
                         f"{_pct(a_, b_)} | – |")
    lines += ["", "## Plots", ""]
    lines += [f"![{p}]({p})" for p in pngs]
    lines += ["", "## Misses and why", "", "MISSES_PLACEHOLDER", ""]
    path = DOCS / "multizone_office_simple_air.md"
    old = path.read_text() if path.exists() else ""
    misses = ""
    if "## Misses and why" in old:
        misses = old.split("## Misses and why", 1)[1].strip()
    text = "\n".join(lines)
    text = text.replace("MISSES_PLACEHOLDER", misses or "(to be written)")
    path.write_text(text + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fit", action="store_true")
    ap.add_argument("--report", action="store_true")
    ap.add_argument("--max-evals", type=int, default=60)
    args = ap.parse_args(argv)
    do_fit = args.fit or not (args.fit or args.report)
    do_report = args.report or not (args.fit or args.report)
    bd = BoundaryData(CASE)
    fit_info = None
    if do_fit:
        params, fit_info = fit(bd, args.max_evals)
        CAL_DIR.mkdir(parents=True, exist_ok=True)
        payload = {"command": "nice -n 19 taskset -c 1 .venv/bin/python "
                              "scripts/calibrate_multizone.py --fit",
                   "fit": fit_info, "fitted": list(FIT_BOUNDS), "params": params.to_dict()}
        PARAMS_PATH.write_text(json.dumps(payload, indent=2) + "\n")
        print(json.dumps(payload, indent=2))
    else:
        params = MultizoneParams.from_dict(json.loads(PARAMS_PATH.read_text())["params"]) \
            if PARAMS_PATH.exists() else MultizoneParams.from_dict(PRIOR_PARAMS)
        if PARAMS_PATH.exists():
            fit_info = json.loads(PARAMS_PATH.read_text()).get("fit")
    if do_report:
        report(params, bd, fit_info)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
