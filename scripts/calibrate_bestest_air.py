"""Calibrate the reduced-order ``bestest_air`` emulator and write its calibration report.

Fits the physical parameters of :class:`cases.emulators.bestest_air.BestestAirParams` by
``scipy.optimize.least_squares`` to the outputs of BOPTEST's real emulator under baseline control
(vendored in ``cases/data/bestest_air/reference/``):

* zone-temperature series ``results_peak_heat_day``, ``results_typical_cool_day`` (7-day warmup
  + 2 test days, 500 points each), ``results_initialize_initial`` / ``_advance`` (day 0-1.5);
* the exact energy KPIs of the 2-day references ``kpis_<period>_constant.csv`` and of
  ``kpis_initialize_advance.csv``;
* the published 14-day baseline ``ener_tot`` and ``tdis_tot`` of all five scenarios
  (``baseline_kpis_14day.csv``).

The CO2 initial value and sensor time constant are fitted separately on the first 12 h of
``results_initialize_initial`` (CO2 does not interact with the thermal model).

Usage::

    nice .venv/bin/python scripts/calibrate_bestest_air.py            # fit (from params.json) + report
    nice .venv/bin/python scripts/calibrate_bestest_air.py --from-prior   # fit from the priors
    nice .venv/bin/python scripts/calibrate_bestest_air.py --report   # report from params.json
    nice .venv/bin/python scripts/calibrate_bestest_air.py --holdout --report  # + hold-out check

Outputs: ``cases/data/bestest_air/calibration/params.json``, ``docs/calibration/bestest_air.md``
and ``docs/calibration/bestest_air_*.png``.
"""

from __future__ import annotations

import argparse
import csv
import json
import platform
import sys
import time
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cases.boundary import BoundaryData  # noqa: E402 - needs ROOT on sys.path (above)
from cases.emulators.bestest_air import (  # noqa: E402 - needs ROOT on sys.path (above)
    PARAMS_PATH,
    PRIOR_PARAMS,
    BestestAirModel,
    BestestAirParams,
    BestestAirPhysics,
    load_calibrated_params,
)

REF = ROOT / "cases" / "data" / "bestest_air" / "reference"
DOCS = ROOT / "docs" / "calibration"
AREA_M2 = 48.0
KWH_PER_J = 2.77778e-7
DAY_S = 86400.0
SCENARIOS = ("peak_heat_day", "typical_heat_day", "peak_cool_day", "typical_cool_day", "mix_day")
TEST_START_S = {
    "peak_heat_day": 28_857_600.0,
    "typical_heat_day": 3_801_600.0,
    "peak_cool_day": 24_364_800.0,
    "typical_cool_day": 12_614_400.0,
    "mix_day": 1_209_600.0,
}
WARMUP_S = 7 * DAY_S
TEST_S = 14 * DAY_S
KPI_NAMES = ("tdis_tot", "idis_tot", "ener_tot", "cost_tot", "emis_tot", "pele_tot", "pgas_tot")

#: Fitted parameters with bounds.
FIT: dict[str, tuple[float, float]] = {
    "air_capacity_factor": (1.0, 12.0),
    "h_in_w_m2k": (0.5, 12.0),
    "u_window_w_m2k": (0.5, 6.0),
    "solar_transmittance_factor": (0.4, 1.6),
    "envelope_conductance_factor": (0.4, 2.5),
    "mass_factor": (0.2, 3.0),
    "floor_solar_fraction": (0.05, 0.95),
    "h_out_w_m2k": (3.0, 100.0),
}
W_ENERGY = 3.0  # weight of a relative energy error (10 % ~ 0.3 K of RMSE)
W_TDIS = 1.0


# ----------------------------------------------------------------------------------- data
def read_series(name: str) -> dict[str, np.ndarray]:
    """A vendored ``results_*.csv`` as columns."""
    with (REF / f"{name}.csv").open() as fh:
        rows = list(csv.reader(fh))
    head = rows[0]
    data = np.array([[float(v) if v != "" else np.nan for v in r] for r in rows[1:]])
    return {h: data[:, i] for i, h in enumerate(head)}


def read_kpis(name: str) -> dict[str, float]:
    """A vendored ``kpis_*.csv`` (``keys,value``)."""
    out: dict[str, float] = {}
    with (REF / f"{name}.csv").open() as fh:
        for row in list(csv.reader(fh))[1:]:
            out[row[0]] = float(row[1]) if row[1] != "" else float("nan")
    return out


def read_published() -> dict[str, dict[str, float]]:
    """Published 14-day baseline KPIs (constant price rows)."""
    out: dict[str, dict[str, float]] = {}
    with (REF / "baseline_kpis_14day.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    for r in rows[:15]:
        if r["Scenario"].startswith("constant+"):
            out[r["test_day"]] = {k: float(r[k]) for k in KPI_NAMES}
    return out


# ----------------------------------------------------------------------------------- simulation
def simulate(physics: BestestAirPhysics, bd: BoundaryData, t_start: float, t_end: float,
             chunk_s: float = 86400.0) -> dict[str, np.ndarray]:
    """Baseline run from a fresh state at ``t_start``; 30-s samples including ``t_start``."""
    first = physics.reset(t_start, bd)
    parts: list[dict[str, np.ndarray]] = []
    t = t_start
    while t < t_end - 1e-6:
        t1 = min(t + chunk_s, t_end)
        parts.append(physics.simulate(t, t1, {}, bd))
        t = t1
    return {k: np.concatenate([[first[k]]] + [p[k] for p in parts]) for k in parts[0]}


def _peak(t: np.ndarray, p: np.ndarray, t0: float) -> float:
    bins = np.floor((t - t0) / 900.0 + 1e-9).astype(np.int64)
    sums = np.bincount(bins, weights=p)
    cnt = np.bincount(bins)
    ok = cnt > 0
    return float(np.max(sums[ok] / cnt[ok]))


def kpis(res: dict[str, np.ndarray], bd: BoundaryData, t_from: float,
         t_to: float | None = None, price: str = "PriceElectricPowerConstant") -> dict[str, float]:
    """BOPTEST core KPIs (docs/boptest.md §3) of a result window ``[t_from, t_to]``."""
    t_all = res["time"]
    sel = (t_all >= t_from - 1e-6) & (t_all <= (np.inf if t_to is None else t_to + 1e-6))
    t = t_all[sel]
    temp = res["zon_reaTRooAir_y"][sel]
    co2 = res["zon_reaCO2RooAir_y"][sel]
    lo = bd.lookup_zoh("LowerSetp[1]", t)
    hi = bd.lookup_zoh("UpperSetp[1]", t)
    co2_hi = bd.lookup_zoh("UpperCO2[1]", t)
    p_el = res["fcu_reaPCoo_y"][sel] + res["fcu_reaPFan_y"][sel]
    p_gas = res["fcu_reaPHea_y"][sel]
    pr_el = bd.lookup_zoh(price, t)
    pr_gas = bd.lookup_zoh("PriceGasPower", t)
    em_el = bd.lookup_zoh("EmissionsElectricPower", t)
    em_gas = bd.lookup_zoh("EmissionsGasPower", t)
    tr = np.trapezoid
    return {
        "tdis_tot": float(tr(np.maximum(lo - temp, 0) + np.maximum(temp - hi, 0), t) / 3600.0),
        "idis_tot": float(tr(np.maximum(co2 - co2_hi, 0), t) / 3600.0),
        "ener_tot": float(tr(p_el + p_gas, t) * KWH_PER_J / AREA_M2),
        "cost_tot": float(tr(pr_el * p_el + pr_gas * p_gas, t) * KWH_PER_J / AREA_M2),
        "emis_tot": float(tr(em_el * p_el + em_gas * p_gas, t) * KWH_PER_J / AREA_M2),
        "pele_tot": _peak(t, p_el, t[0]) / AREA_M2 / 1000.0,
        "pgas_tot": _peak(t, p_gas, t[0]) / AREA_M2 / 1000.0,
    }


def emulator_kpis(time_period: str, price: str = "constant") -> dict[str, float]:
    """14-day baseline KPIs through the embedded emulator's BOPTEST API (``/scenario``, ``/kpi``)."""
    from cases.emulators import make_emulator

    emu = make_emulator("bestest_air")
    emu.set_step(86400.0)
    emu.set_scenario({"time_period": time_period, "electricity_price": price})
    for _ in range(14):
        emu.advance({})
    out = emu.get_kpis()
    emu.stop()
    return {k: float(out[k]) for k in KPI_NAMES if out.get(k) is not None}


#: centre days of the published rolling 14-day windows checked for the cooling season
COOLING_WINDOW_DAYS = (120, 153, 180, 200, 220, 240, 260, 289)
ROLLING_KPIS_PATH = Path("/work/shared/boptest/bestest_air/baseline_kpis_14day.csv")
COOLING_WINDOWS_PATH = ROOT / "cases" / "data" / "bestest_air" / "calibration" / "cooling_windows.json"


def cooling_windows() -> dict[str, object]:
    """14-day baseline KPIs of the cooling season against BOPTEST's published rolling windows.

    Each window ``DayN`` of the snapshot's ``baseline_kpis_14day.csv`` (constant price) is the 14-day test
    centred on day ``N`` after a 7-day warm-up; ours through the embedded emulator (900-s steps).
    """
    from cases.emulators import make_emulator

    pub: dict[int, dict[str, float]] = {}
    # the vendored copy holds only the five scenario rows; the rolling windows are in the snapshot
    with ROLLING_KPIS_PATH.open() as fh:
        for r in csv.DictReader(fh):
            price, day = r["Scenario"].split("+")
            if price == "constant" and day.startswith("Day"):
                pub[int(day[3:])] = {k: float(r[k]) for k in KPI_NAMES if r[k] != ""}
    rows = {}
    for d in COOLING_WINDOW_DAYS:
        emu = make_emulator("bestest_air")
        emu.set_step(900.0)
        emu.initialize((d - 7) * DAY_S, WARMUP_S)
        for _ in range(int(TEST_S / 900.0)):
            emu.advance({})
        ours = {k: float(v) for k, v in emu.get_kpis().items() if k in KPI_NAMES and v is not None}
        emu.stop()
        rows[str(d)] = {"published": pub[d], "ours": ours}
    out = {"command": "nice .venv/bin/python scripts/calibrate_bestest_air.py --cooling-windows",
           "windows": rows}
    COOLING_WINDOWS_PATH.write_text(json.dumps(out, indent=1) + "\n")
    return out


def cooling_windows_table(data: dict[str, object]) -> list[str]:
    """Markdown rows of :func:`cooling_windows` (errors of ``cost_tot``, ``pele_tot``, ...)."""
    names = ("cost_tot", "pele_tot", "ener_tot", "tdis_tot")
    lines = ["| window centre (day) | " + " | ".join(f"`{n}` error" for n in names) + " |",
             "|---|" + "---|" * len(names)]
    for d, r in data["windows"].items():  # type: ignore[union-attr]
        cells = [f"{100.0 * (r['ours'][n] - r['published'][n]) / r['published'][n]:+.1f} %"
                 for n in names]
        lines.append(f"| {d} | " + " | ".join(cells) + " |")
    return lines


def resample(res: dict[str, np.ndarray], name: str, times: np.ndarray) -> np.ndarray:
    """Our 30-s signal linearly interpolated at the reference's (500-point) times."""
    return np.interp(times, res["time"], res[name])


@dataclass(frozen=True)
class Evaluation:
    """All simulated results needed by the fit and the report."""

    scen: dict[str, dict[str, np.ndarray]]
    init: dict[str, np.ndarray]


class Calibrator:
    """Runs the reference experiments for a parameter set."""

    def __init__(self) -> None:
        self.bd = BoundaryData.for_case("bestest_air")
        self.physics = BestestAirPhysics(BestestAirParams())
        self.series = {n: read_series(n) for n in (
            "results_peak_heat_day", "results_typical_cool_day",
            "results_initialize_initial", "results_initialize_advance")}
        self.kpi2 = {p: read_kpis(f"kpis_{p}_constant") for p in ("peak_heat_day", "typical_cool_day")}
        self.kpi_adv = read_kpis("kpis_initialize_advance")
        self.published = read_published()

    def run(self, params: BestestAirParams, scenarios: tuple[str, ...] = SCENARIOS) -> Evaluation:
        self.physics.model = BestestAirModel(params)
        scen = {}
        for s in scenarios:
            t0 = TEST_START_S[s] - WARMUP_S
            scen[s] = simulate(self.physics, self.bd, t0, TEST_START_S[s] + TEST_S, chunk_s=3 * DAY_S)
        init = simulate(self.physics, self.bd, 0.0, 129600.0, chunk_s=129600.0)
        return Evaluation(scen, init)

    def series_result(self, ev: Evaluation, name: str) -> dict[str, np.ndarray]:
        return {
            "results_peak_heat_day": ev.scen["peak_heat_day"],
            "results_typical_cool_day": ev.scen["typical_cool_day"],
            "results_initialize_initial": ev.init,
            "results_initialize_advance": ev.init,
        }[name]

    def residuals(self, ev: Evaluation, with_14day: bool = True) -> np.ndarray:
        parts: list[np.ndarray] = []
        for name, ref in self.series.items():
            res = self.series_result(ev, name)
            d = resample(res, "zon_reaTRooAir_y", ref["time"]) - ref["zon_reaTRooAir_y"]
            parts.append(d / np.sqrt(d.size))
        e = []
        for p, ref in self.kpi2.items():
            t0 = TEST_START_S[p]
            k = kpis(ev.scen[p], self.bd, t0, t0 + 2 * DAY_S)
            e.append(W_ENERGY * (k["ener_tot"] / ref["ener_tot"] - 1.0))
        k = kpis(ev.init, self.bd, 43200.0, 129600.0)
        e.append(W_ENERGY * (k["ener_tot"] / self.kpi_adv["ener_tot"] - 1.0))
        for s in (ev.scen if with_14day else ()):
            k = kpis(ev.scen[s], self.bd, TEST_START_S[s])
            pub = self.published[s]
            e.append(W_ENERGY * (k["ener_tot"] / pub["ener_tot"] - 1.0))
            e.append(W_TDIS * (k["tdis_tot"] / pub["tdis_tot"] - 1.0))
        parts.append(np.array(e) / np.sqrt(len(e)))
        return np.concatenate(parts)


def fit_co2(cal: Calibrator, params: BestestAirParams) -> BestestAirParams:
    """Fit the initial zone CO2 and the sensor time constant on the first 12 h of day 0."""
    ref = cal.series["results_initialize_initial"]
    sel = ref["time"] <= 43200.0

    def res(x: np.ndarray) -> np.ndarray:
        p = replace(params, co2_initial_ppm=float(x[0]), co2_sensor_tau_s=float(x[1]))
        cal.physics.model = BestestAirModel(p)
        r = simulate(cal.physics, cal.bd, 0.0, 43200.0, chunk_s=43200.0)
        return resample(r, "zon_reaCO2RooAir_y", ref["time"][sel]) - ref["zon_reaCO2RooAir_y"][sel]

    sol = least_squares(res, np.array([params.co2_initial_ppm, params.co2_sensor_tau_s]),
                        bounds=([0.0, 1.0], [600.0, 600.0]), x_scale=[50.0, 20.0])
    return replace(params, co2_initial_ppm=float(sol.x[0]), co2_sensor_tau_s=float(sol.x[1]))


def fit(cal: Calibrator, start: BestestAirParams, max_nfev: int,
        with_14day: bool = True) -> tuple[BestestAirParams, dict[str, float]]:
    """Least-squares fit of the thermal parameters in :data:`FIT` (optionally without the 14-day KPIs)."""
    scen = SCENARIOS if with_14day else ("peak_heat_day", "typical_cool_day")
    names = list(FIT)
    lo = np.array([FIT[n][0] for n in names])
    hi = np.array([FIT[n][1] for n in names])
    x0 = np.clip(np.array([getattr(start, n) for n in names]), lo * 1.001, hi * 0.999)
    count = [0]
    t_start = time.time()

    def fun(x: np.ndarray) -> np.ndarray:
        p = replace(start, **{n: float(v) for n, v in zip(names, x)})
        r = cal.residuals(cal.run(p, scen), with_14day)
        count[0] += 1
        if count[0] % 10 == 1:
            print(f"  eval {count[0]:4d}  cost {0.5 * float(r @ r):.5f}  {time.time() - t_start:.0f} s  "
                  f"x = {np.round(x, 4).tolist()}", flush=True)
        return r

    sol = least_squares(fun, x0, bounds=(lo, hi), x_scale=np.maximum(np.abs(x0), 0.1) * 0.3,
                        diff_step=1e-3, max_nfev=max_nfev, xtol=1e-4, ftol=1e-5)
    p = replace(start, **{n: float(v) for n, v in zip(names, sol.x)})
    info = {"cost": float(sol.cost), "evaluations": float(count[0]),
            "seconds": round(time.time() - t_start, 1), "status": float(sol.status)}
    return p, info


# ----------------------------------------------------------------------------------- report
def _fmt(v: float, digits: int = 4) -> str:
    if v != v:
        return "–"
    if v == 0.0:
        return "0"
    return f"{v:.{digits}g}"


def report(cal: Calibrator, params: BestestAirParams, info: dict[str, object]) -> str:
    """Write the plots and return the Markdown report."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    DOCS.mkdir(parents=True, exist_ok=True)
    t_run = time.time()
    ev = cal.run(params)
    run_s = time.time() - t_run
    lines: list[str] = []
    add = lines.append
    add("# `bestest_air` embedded emulator: calibration report")
    add("")
    add("Generated by `nice .venv/bin/python scripts/calibrate_bestest_air.py` "
        f"(report only: `--report`). Machine: {platform.machine()}, Python {platform.python_version()}.")
    add("")
    add("The embedded emulator (`cases/emulators/bestest_air.py`) is a **reduced-order** model: "
        "5 thermal capacities (zone air with a fitted capacity factor, exterior-wall block as two nodes, roof inner "
        "layer, floor slab), beam/diffuse solar on the 12 m² south glazing (Fresnel double glazing) "
        "and on every opaque surface (sol-air temperature with sky long-wave loss), 0.5 ACH "
        "infiltration, the BOPTEST internal-gain schedule, the ideal fan-coil unit and the baseline "
        "thermostat of docs/boptest.md §2.1, and a two-state CO2 balance (zone and sensor lag). It is not "
        "the Modelica model; the numbers below say how close it is.")
    add("")
    add("## Fitted parameters")
    add("")
    add("Fitted by `scipy.optimize.least_squares` (bounded trust-region) on the four zone-temperature "
        "reference series (500 points each), the exact energy KPIs of the 2-day references and of the "
        "24-h `initialize_advance` reference, and the published 14-day `ener_tot`/`tdis_tot` of all "
        "five scenarios (constant price). **The 14-day KPI comparison below is therefore in-sample**: "
        "it shows how well the reduced model *can* match, not an independent validation. The "
        "temperature series of `peak_heat_day`/`typical_cool_day` are also fit data.")
    add("")
    add("| parameter | prior | calibrated | fit bounds |")
    add("|---|---|---|---|")
    prior = BestestAirParams.from_dict(PRIOR_PARAMS)
    for f in fields(BestestAirParams):
        b = FIT.get(f.name)
        bounds = f"[{b[0]}, {b[1]}]" if b else ("fit (CO2, separate)" if f.name.startswith("co2") else "fixed")
        add(f"| `{f.name}` | {_fmt(getattr(prior, f.name))} | {_fmt(getattr(params, f.name))} | {bounds} |")
    add("")
    if info:
        add("Fit statistics: " + ", ".join(
            f"{k} = {v if isinstance(v, str) else _fmt(float(v))}" for k, v in info.items()) + ".")
        add("")

    # --- per-series table
    add("## Reference series (BOPTEST baseline control, 500-point references)")
    add("")
    add("Our 30-s samples are linearly interpolated at the reference times (what BOPTEST's test "
        "harness did to its own 30-s results). Energies are trapezoidal integrals of the 500-point "
        "series, so they smear the short heating spikes; the exact energies are the KPI rows of the "
        "next table. Target: zone-temperature RMSE ≤ 0.5 K.")
    add("")
    add("| series | T RMSE (K) | T max abs err (K) | gas kWh ref / ours (error) | cooling el. kWh ref / ours (error) "
        "| fan kWh ref / ours (error) | gas / cooling power RMSE (W) | CO2 RMSE (ppm) | T target |")
    add("|---|---|---|---|---|---|---|---|---|")
    rmse_all: dict[str, float] = {}
    for name, ref in cal.series.items():
        res = cal.series_result(ev, name)
        tr = ref["time"]
        if name == "results_initialize_advance":
            tr = tr  # whole day 0.5 - 1.5
        d = resample(res, "zon_reaTRooAir_y", tr) - ref["zon_reaTRooAir_y"]
        rmse = float(np.sqrt(np.mean(d**2)))
        rmse_all[name] = rmse
        e = []
        for k in ("fcu_reaPHea_y", "fcu_reaPCoo_y", "fcu_reaPFan_y"):
            er = np.trapezoid(ref[k], tr) / 3.6e6
            eo = np.trapezoid(resample(res, k, tr), tr) / 3.6e6
            rel = f"{(eo / er - 1) * 100:+.0f} %" if er > 0.05 else "n/a"
            e.append(f"{er:.2f} / {eo:.2f} ({rel})")
        p_rmse = [float(np.sqrt(np.mean((resample(res, k, tr) - ref[k]) ** 2)))
                  for k in ("fcu_reaPHea_y", "fcu_reaPCoo_y")]
        dc = resample(res, "zon_reaCO2RooAir_y", tr) - ref["zon_reaCO2RooAir_y"]
        add(f"| `{name}` | {rmse:.3f} | {np.max(np.abs(d)):.2f} | {e[0]} | {e[1]} | {e[2]} | "
            f"{p_rmse[0]:.0f} / {p_rmse[1]:.0f} | "
            f"{np.sqrt(np.mean(dc**2)):.1f} | {'met' if rmse <= 0.5 else f'missed by {rmse - 0.5:.2f} K'} |")
    add("")

    # --- validation-only series and initial states
    add("Not used by the fit: `results_set_scenario` (the 7-day warmup of `peak_heat_day`, "
        "500 points, all non-weather points), and BOPTEST's initial-state payloads.")
    add("")
    ref = read_series("results_set_scenario")
    res = ev.scen["peak_heat_day"]
    add("| `results_set_scenario` point | RMSE | mean ref / ours |")
    add("|---|---|---|")
    for k in ("zon_reaTRooAir_y", "fcu_reaPHea_y", "fcu_reaPCoo_y", "fcu_reaPFan_y", "fcu_oveFan_u",
              "fcu_oveTSup_u", "zon_reaCO2RooAir_y"):
        d = resample(res, k, ref["time"]) - ref[k]
        add(f"| `{k}` | {np.sqrt(np.mean(d**2)):.3g} | {np.mean(ref[k]):.4g} / "
            f"{np.mean(resample(res, k, ref['time'])):.4g} |")
    add("")
    from cases.emulators import make_emulator

    emu = make_emulator("bestest_air")
    iv = emu.initialize(43200.0, 43200.0)
    emu2 = make_emulator("bestest_air")
    emu2.initialize(0.0, 0.0)
    emu2.set_step(3600.0)
    nd = emu2.advance({})
    add("| initial-state reference | point | BOPTEST | ours |")
    add("|---|---|---|---|")
    for label, fname, got in (("`initialize(43200, 43200)`", "initial_values", iv),
                              ("`initialize(0, 0)` + 3600 s", "advance_no_data", nd)):
        refv = read_kpis(fname)
        for k in ("zon_reaTRooAir_y", "zon_reaCO2RooAir_y", "fcu_oveTSup_u", "fcu_reaPHea_y"):
            add(f"| {label} | `{k}` | {refv[k]:.5g} | {got[k]:.5g} |")
    add("")

    # --- exact short-window KPIs
    add("## Short-window KPIs against BOPTEST's exact references")
    add("")
    add("| window | KPI | BOPTEST | ours | error |")
    add("|---|---|---|---|---|")
    windows = [("peak_heat_day, first 2 test days", cal.kpi2["peak_heat_day"],
                kpis(ev.scen["peak_heat_day"], cal.bd, TEST_START_S["peak_heat_day"],
                     TEST_START_S["peak_heat_day"] + 2 * DAY_S)),
               ("typical_cool_day, first 2 test days", cal.kpi2["typical_cool_day"],
                kpis(ev.scen["typical_cool_day"], cal.bd, TEST_START_S["typical_cool_day"],
                     TEST_START_S["typical_cool_day"] + 2 * DAY_S)),
               ("initialize(43200, 43200) + 24 h", cal.kpi_adv, kpis(ev.init, cal.bd, 43200.0, 129600.0))]
    for label, ref_k, ours in windows:
        for k in ("tdis_tot", "idis_tot", "ener_tot", "pele_tot", "pgas_tot"):
            r = ref_k[k]
            o = ours[k]
            err = f"{(o / r - 1) * 100:+.1f} %" if r else "–"
            add(f"| {label} | `{k}` | {_fmt(r)} | {_fmt(o)} | {err} |")
    add("")

    # --- 14-day KPIs
    add("## 14-day baseline KPIs (7-day warmup, constant electricity price)")
    add("")
    add("Published values: `baseline_kpis_14day.csv` (BOPTEST v0.6.0 baselines, docs/boptest.md §4.3). "
        "Ours: the embedded emulator through its BOPTEST API, `make_emulator('bestest_air')`, "
        "`set_scenario({'time_period': <period>, 'electricity_price': 'constant'})`, 14 daily "
        "`advance({})` under baseline control, `get_kpis()`. "
        "Targets: `ener_tot` within ±10 %, `tdis_tot` within ±25 %.")
    add("")
    add("| scenario | KPI | published | ours | error | target |")
    add("|---|---|---|---|---|---|")
    missed: list[str] = []
    kpi_rows: dict[str, dict[str, float]] = {}
    max_dev = 0.0
    for s in SCENARIOS:
        ours = emulator_kpis(s)
        fast = kpis(ev.scen[s], cal.bd, TEST_START_S[s])
        max_dev = max(max_dev, max(abs(fast[k] / ours[k] - 1) for k in KPI_NAMES if ours[k]))
        kpi_rows[s] = ours
        pub = cal.published[s]
        for k in KPI_NAMES:
            r, o = pub[k], ours[k]
            rel = (o / r - 1) * 100 if r else float("nan")
            tgt = ""
            if k == "ener_tot":
                ok = abs(rel) <= 10
                tgt = "met (±10 %)" if ok else f"**missed** by {abs(rel) - 10:.1f} pt"
                if not ok:
                    missed.append(f"`{s}` ener_tot {rel:+.1f} %")
            elif k == "tdis_tot":
                ok = abs(rel) <= 25
                tgt = "met (±25 %)" if ok else f"**missed** by {abs(rel) - 25:.1f} pt"
                if not ok:
                    missed.append(f"`{s}` tdis_tot {rel:+.1f} %")
            add(f"| {s} | `{k}` | {_fmt(r)} | {_fmt(o)} | {rel:+.1f} % | {tgt} |")
    add("")
    add(f"(The fit evaluates these KPIs with the script's own vectorised formulas; largest relative "
        f"difference to the emulator's `get_kpis()`: {max_dev:.1e}. Wall time of the five 21-day "
        f"runs plus the 1.5-day run used for the fit residuals: {run_s:.1f} s.)")
    add("")

    # --- plots
    fig, axes = plt.subplots(3, 2, figsize=(15, 10), sharex="col")
    for j, name in enumerate(("results_peak_heat_day", "results_typical_cool_day")):
        ref = cal.series[name]
        res = cal.series_result(ev, name)
        t0 = ref["time"][0]
        d_ref = (ref["time"] - t0) / DAY_S
        sel = res["time"] <= ref["time"][-1]
        d_our = (res["time"][sel] - t0) / DAY_S
        ax = axes[0, j]
        ax.plot(d_ref, ref["zon_reaTRooAir_y"] - 273.15, label="BOPTEST", lw=1.5)
        ax.plot(d_our, res["zon_reaTRooAir_y"][sel] - 273.15, label="embedded (30 s)", lw=0.6)
        ax.set_ylabel("zone air (°C)")
        ax.set_title(f"{name} (RMSE {rmse_all[name]:.2f} K)")
        ax.legend(loc="upper right", fontsize=8)
        ax = axes[1, j]
        ax.plot(d_ref, ref["fcu_reaPHea_y"] / 1000, label="gas, BOPTEST (500 pts)", lw=1.5)
        ax.plot(d_ref, resample(res, "fcu_reaPHea_y", ref["time"]) / 1000, label="gas, embedded (same pts)", lw=0.8)
        ax.plot(d_ref, ref["fcu_reaPCoo_y"] / 1000, label="cooling el., BOPTEST", lw=1.5)
        ax.plot(d_ref, resample(res, "fcu_reaPCoo_y", ref["time"]) / 1000, label="cooling el., embedded", lw=0.8)
        ax.set_ylabel("power (kW)")
        ax.legend(loc="upper right", fontsize=7)
        ax = axes[2, j]
        ax.plot(d_ref, ref["zon_reaCO2RooAir_y"], label="BOPTEST", lw=1.5)
        ax.plot(d_ref, resample(res, "zon_reaCO2RooAir_y", ref["time"]), label="embedded", lw=0.8)
        ax.set_ylabel("CO2 (ppm)")
        ax.set_xlabel("days since warmup start")
        ax.axvline(7.0, color="k", lw=0.5, ls="--")
    fig.tight_layout()
    fig.savefig(DOCS / "bestest_air_series.png", dpi=80)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(14, 4))
    for j, name in enumerate(("results_initialize_initial", "results_initialize_advance")):
        ref = cal.series[name]
        ax = axes[j]
        h = ref["time"] / 3600.0
        ax.plot(h, ref["zon_reaTRooAir_y"] - 273.15, label="BOPTEST", lw=1.5)
        ax.plot(h, resample(ev.init, "zon_reaTRooAir_y", ref["time"]) - 273.15, label="embedded", lw=0.8)
        ax.set_title(f"{name} (RMSE {rmse_all[name]:.2f} K)")
        ax.set_xlabel("hour of year")
        ax.set_ylabel("zone air (°C)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(DOCS / "bestest_air_initialize.png", dpi=80)
    plt.close(fig)

    fig, axes = plt.subplots(1, 4, figsize=(16, 3.8))
    x = np.arange(len(SCENARIOS))
    for ax, k in zip(axes, ("ener_tot", "tdis_tot", "pgas_tot", "pele_tot")):
        ax.bar(x - 0.2, [cal.published[s][k] for s in SCENARIOS], 0.4, label="published")
        ax.bar(x + 0.2, [kpi_rows[s][k] for s in SCENARIOS], 0.4, label="embedded")
        ax.set_xticks(x, [s.replace("_day", "") for s in SCENARIOS], rotation=30, fontsize=8)
        ax.set_title(k)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(DOCS / "bestest_air_kpis.png", dpi=80)
    plt.close(fig)

    add("![reference series](bestest_air_series.png)")
    add("")
    add("![day 0 - 1.5](bestest_air_initialize.png)")
    add("")
    add("![14-day KPIs](bestest_air_kpis.png)")
    add("")

    # --- honesty section
    add("## Targets and where they are missed")
    add("")
    worst = max(rmse_all.values())
    add(f"* Zone-temperature RMSE: worst series {worst:.3f} K "
        f"({'target ≤ 0.5 K met on every series' if worst <= 0.5 else 'target ≤ 0.5 K missed'}).")
    if missed:
        add("* Missed KPI targets: " + "; ".join(missed) + ".")
    else:
        add("* `ener_tot` (±10 %) and `tdis_tot` (±25 %) targets are met for all five scenarios.")
    worst_pele = max(abs(kpi_rows[s]["pele_tot"] / cal.published[s]["pele_tot"] - 1) for s in SCENARIOS)
    add(f"* Not targeted, and worse: the 15-min peak electric power `pele_tot` deviates by up to "
        f"{worst_pele * 100:.0f} %; `pgas_tot` of the cooling scenarios (a few minutes of heating "
        "in 14 days, 1e-6…1e-2 kW/m²) is not reproduced in relative terms; `idis_tot` is ~1 % high "
        "(CO2 balance with the BOPTEST generation rate and 0.5 ACH).")
    k2 = kpis(ev.scen["typical_cool_day"], cal.bd, TEST_START_S["typical_cool_day"],
              TEST_START_S["typical_cool_day"] + 2 * DAY_S)
    r2 = cal.kpi2["typical_cool_day"]
    add(f"* Short windows are less accurate than the 14-day totals: over the first 2 days of "
        f"`typical_cool_day`, `tdis_tot` is {(k2['tdis_tot'] / r2['tdis_tot'] - 1) * 100:+.0f} % and "
        f"`ener_tot` {(k2['ener_tot'] / r2['ener_tot'] - 1) * 100:+.0f} % off: errors of single "
        "days partly cancel over 14 days.")
    add("")
    add("## Hold-out check")
    add("")
    lines.extend(holdout_section())
    add("## Why the fitted values are effective, not physical")
    add("")
    add(f"* `u_window_w_m2k` = {params.u_window_w_m2k:.2f} W/m²K is far below the ≈ 2.8–3 W/m²K of "
        f"double clear glazing while `envelope_conductance_factor` = {params.envelope_conductance_factor:.2f} "
        "raises the opaque conductances: the data constrain the total loss conductance much "
        "better than its split between glazing (no mass, acts on the air node) and opaque "
        "envelope (acts through the masses). The window has no thermal node and the interior "
        "long-wave exchange between surfaces is lumped into one film coefficient "
        f"(`h_in_w_m2k` = {params.h_in_w_m2k:.2f} W/m²K, convective-like).")
    add(f"* `h_out_w_m2k` = {params.h_out_w_m2k:.0f} W/m²K is fitted while the BESTEST solar "
        f"absorptance {params.solar_absorptance:.1f} is kept: the value is far above a physical "
        "exterior convection coefficient (≈ 10–30 W/m²K in Denver's wind). It makes the opaque "
        "exterior surfaces track the outdoor air more closely than our sol-air model would, damping "
        "both absorbed solar and sky long-wave loss, and stands in for what is not modelled: the "
        "exterior siding node, wind-dependent convection, Perez diffuse radiation and the nonlinear "
        "sky exchange of Modelica Buildings. (An earlier variant fitted the absorptance with "
        "`h_out` = 10 W/m²K fixed: it converged to an absorptance of 0.23 at a 29 % higher cost.) "
        f"`solar_transmittance_factor` = {params.solar_transmittance_factor:.2f} scales our Fresnel "
        "glazing model (which omits the inward-flowing share of the glass-absorbed solar).")
    add(f"* `air_capacity_factor` = {params.air_capacity_factor:.2f} sits at its lower bound "
        "(the air alone): the morning heating spikes (fan 1, 40 °C supply, 13 kW) want a fast "
        "air node; BOPTEST's air volume has no furniture mass either.")
    add("* Not modelled: humidity/latent load (the ideal coil imposes only temperature, so sensible "
        "powers are unaffected), fan heat (off in BOPTEST's compiled model), wind-driven "
        "infiltration (constant 0.5 ACH as in BOPTEST). Controllers are sampled every 30 s "
        "(BOPTEST: continuous), which is fine for `k = 0.1`, `Ti = 120 s`.")
    add("* The 14-day targets of the main calibration are in-sample (they are in the fit). "
        "Out-of-sample evidence: the hold-out check above, and the quantities that were never "
        "fitted (CO2 after day 0.5, peak powers, per-series powers, `results_set_scenario`, "
        "initial states, the other KPIs).")
    add("")
    return "\n".join(lines) + "\n", rmse_all, kpi_rows  # type: ignore[return-value]


HOLDOUT_PATH = PARAMS_PATH.parent / "holdout.json"


def holdout(cal: Calibrator, max_nfev: int) -> dict[str, object]:
    """Refit from the prior without any 14-day KPI and score the 14-day KPIs out of sample."""
    start = fit_co2(cal, BestestAirParams.from_dict(PRIOR_PARAMS))
    params, info = fit(cal, start, max_nfev, with_14day=False)
    ev = cal.run(params)
    rows = {}
    for s in SCENARIOS:
        k = kpis(ev.scen[s], cal.bd, TEST_START_S[s])
        pub = cal.published[s]
        rows[s] = {n: {"published": pub[n], "ours": k[n]} for n in ("ener_tot", "tdis_tot")}
    rmse = {}
    for name, ref in cal.series.items():
        d = resample(cal.series_result(ev, name), "zon_reaTRooAir_y", ref["time"]) - ref["zon_reaTRooAir_y"]
        rmse[name] = float(np.sqrt(np.mean(d**2)))
    out = {"command": "nice .venv/bin/python scripts/calibrate_bestest_air.py --holdout",
           "fit": info, "params": params.to_dict(), "kpis_14day": rows, "rmse_k": rmse}
    HOLDOUT_PATH.write_text(json.dumps(out, indent=2) + "\n")
    return out


def holdout_section() -> list[str]:
    """Report lines of the hold-out check (from ``holdout.json``)."""
    if not HOLDOUT_PATH.exists():
        return ["Hold-out check not run (`--holdout`)."]
    h = json.loads(HOLDOUT_PATH.read_text())
    lines = [
        "Parameters refitted **from the prior without any 14-day KPI** (only the four temperature "
        "series and the 2-day / 24-h energy references), then scored on the 14-day KPIs of all five "
        "scenarios (`typical_heat_day`, `peak_cool_day`, `mix_day` are not in that fit at all; "
        f"`{h['command']}`, stored in `cases/data/bestest_air/calibration/holdout.json`). The "
        "emulator itself uses the full calibration above.",
        "",
        "| scenario | ener_tot published / hold-out (error) | tdis_tot published / hold-out (error) |",
        "|---|---|---|",
    ]
    for s, r in h["kpis_14day"].items():
        cells = []
        for n in ("ener_tot", "tdis_tot"):
            pub, our = r[n]["published"], r[n]["ours"]
            cells.append(f"{pub:.4g} / {our:.4g} ({(our / pub - 1) * 100:+.1f} %)")
        lines.append(f"| {s} | {cells[0]} | {cells[1]} |")
    lines.append("")
    lines.append("Hold-out zone-temperature RMSE (K): " + ", ".join(
        f"`{k}` {v:.3f}" for k, v in h["rmse_k"].items()) + ".")
    lines.append("")
    return lines


def write_params(params: BestestAirParams, info: dict[str, object]) -> None:
    PARAMS_PATH.parent.mkdir(parents=True, exist_ok=True)
    with PARAMS_PATH.open("w") as fh:
        json.dump({"command": "nice .venv/bin/python scripts/calibrate_bestest_air.py",
                   "fit": info, "params": params.to_dict()}, fh, indent=2)
        fh.write("\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--report", action="store_true", help="only regenerate the report from params.json")
    ap.add_argument("--max-nfev", type=int, default=120, help="function evaluations of the fit")
    ap.add_argument("--from-prior", action="store_true",
                    help="start the fit from the dataclass priors instead of params.json")
    ap.add_argument("--holdout", action="store_true",
                    help="also refit without the 14-day KPIs and score them out of sample")
    ap.add_argument("--cooling-windows", action="store_true",
                    help="only score the cooling-season rolling 14-day windows (writes "
                         "cooling_windows.json and prints the table)")
    args = ap.parse_args(argv)
    if args.cooling_windows:
        print("\n".join(cooling_windows_table(cooling_windows())))
        return 0
    cal = Calibrator()
    if args.holdout:
        print("hold-out fit ...", flush=True)
        holdout(cal, args.max_nfev)
    info: dict[str, object] = {}
    if args.report:
        params = load_calibrated_params()
        if PARAMS_PATH.exists():
            info = json.loads(PARAMS_PATH.read_text()).get("fit", {})
    else:
        start = BestestAirParams.from_dict(PRIOR_PARAMS) if args.from_prior else load_calibrated_params()
        print("fitting CO2 ...", flush=True)
        start = fit_co2(cal, start)
        print("fitting thermal parameters ...", flush=True)
        params, info = fit(cal, start, args.max_nfev)
        info["start"] = "prior" if args.from_prior or not PARAMS_PATH.exists() else "params.json"
        write_params(params, info)
        print(json.dumps(params.to_dict(), indent=1))
    text, rmse, _ = report(cal, params, info)  # type: ignore[misc]
    (DOCS / "bestest_air.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
