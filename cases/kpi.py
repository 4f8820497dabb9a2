"""BOPTEST core KPIs, computed exactly as ``ibpsa/project1-boptest:kpis/kpi_calculator.py``.

Given stored 30-s trajectories (``time`` and signals from ``kpis.json``) from the test start on,
boundary data looked up by zero-order hold at the same sample times, floor area ``A``:

* ``tdis_tot = (1/N_T) sum_z [int max(0, LowerSetp_z - T_z) dt + int max(0, T_z - UpperSetp_z) dt] / 3600``
  (K h per zone),
* ``idis_tot = (1/N_C) sum_z int max(0, C_z - UpperCO2_z) dt / 3600`` (ppm h per zone),
* ``ener_tot = sum_i int P_i dt * 2.77778e-7 / A`` (kWh/m2, every ``...Power`` source),
* ``cost_tot = sum_i int p_i P_i dt * 2.77778e-7 / A`` with ``p = PriceElectricPower<Scenario>``
  for ``ElectricPower`` and ``Price<Source>`` otherwise ($/m2),
* ``emis_tot = sum_i int e_i P_i dt * 2.77778e-7 / A`` with ``e = Emissions<Source>`` (kgCO2/m2),
* ``pele/pgas/pdih_tot`` = max over 15-min bins (anchored at the first sample, left-closed) of the
  bin mean of ``sum_i P_i``, divided by ``A`` and 1000 (kW/m2); ``None`` without such signals,
* ``time_rat`` = mean of the recorded (control wall time / step) ratios, ``None`` if none.

Integrals are ``numpy.trapezoid`` over the samples; 2.77778e-7 kWh/J is BOPTEST's literal factor.
The per-element dicts (``tdis_dict`` keyed ``<signal stem>_dTlower_y``/``_dTupper_y``, ``idis_dict``
keyed ``<stem>_dIupper_y``, ``ener/cost/emis_dict`` keyed by power signal, absolute, not divided by
``A``; ``pele/pgas/pdih_dict`` the per-signal bin mean at the peak bin, already / A / 1000) are
returned too.

Example
-------
>>> import numpy as np
>>> from cases.kpi import compute_kpis
>>> class Flat:
...     def lookup_zoh(self, name, times):
...         v = {"LowerSetp[1]": 293.15, "UpperSetp[1]": 297.15, "UpperCO2[1]": 900.0,
...              "PriceElectricPowerConstant": 0.1, "EmissionsElectricPower": 0.5}[name]
...         return np.full(len(times), v)
>>> t = np.arange(0.0, 3601.0, 30.0)
>>> sig = {"T_y": np.full(t.size, 292.15), "C_y": np.full(t.size, 400.0),
...        "P_y": np.full(t.size, 1000.0)}
>>> kj = {"AirZoneTemperature[1]": ["T_y"], "CO2Concentration[1]": ["C_y"],
...       "ElectricPower": ["P_y"]}
>>> r = compute_kpis(t, sig, kj, Flat(), area_m2=10.0)
>>> round(r.totals["tdis_tot"], 6), round(r.totals["ener_tot"], 6), r.totals["pgas_tot"]
(1.0, 0.1, None)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

__all__ = [
    "CORE_KPIS",
    "ENERGY_FACTOR_KWH_PER_J",
    "PRICE_SCENARIOS",
    "BoundaryLookup",
    "KpiReport",
    "compute_kpis",
    "peak_bins",
]

#: BOPTEST's literal J -> kWh factor (not 1/3.6e6).
ENERGY_FACTOR_KWH_PER_J = 2.77778e-7
#: Scenario ``electricity_price`` value -> suffix of the price forecast point.
PRICE_SCENARIOS: Mapping[str, str] = {
    "constant": "Constant", "dynamic": "Dynamic", "highly_dynamic": "HighlyDynamic"}
#: Keys of ``GET /kpi`` in BOPTEST's order.
CORE_KPIS: tuple[str, ...] = ("tdis_tot", "idis_tot", "ener_tot", "cost_tot", "emis_tot",
                              "pele_tot", "pgas_tot", "pdih_tot", "time_rat")
# BOPTEST's source order (kpi_calculator.sources), which fixes the dict and summation order.
_SOURCES: tuple[str, ...] = (
    "AirZoneTemperature", "RadiativeZoneTemperature", "OperativeZoneTemperature",
    "RelativeHumidity", "CO2Concentration", "ElectricPower", "DistrictHeatingPower", "GasPower",
    "BiomassPower", "SolarThermalPower", "FreshWaterFlowRate")
_PEAKS = (("pele", "ElectricPower"), ("pgas", "GasPower"), ("pdih", "DistrictHeatingPower"))
_BIN_S = 900.0


class BoundaryLookup(Protocol):
    """Anything with BOPTEST's zero-order-hold boundary look-up (e.g. ``BoundaryData``)."""

    def lookup_zoh(self, name: str, times: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class KpiReport:
    """Core KPIs and their per-element breakdowns.

    Attributes
    ----------
    totals : dict[str, float | None]
        ``GET /kpi`` payload, keys :data:`CORE_KPIS`.
    tdis_dict, idis_dict, ener_dict, cost_dict, emis_dict : dict[str, float]
        Absolute contributions (K h, ppm h, kWh, $, kgCO2) per element.
    pele_dict, pgas_dict, pdih_dict : dict[str, float] or None
        Per-signal mean at the peak bin (kW/m2), ``None`` without such signals.
    """

    totals: dict[str, float | None]
    tdis_dict: dict[str, float]
    idis_dict: dict[str, float]
    ener_dict: dict[str, float]
    cost_dict: dict[str, float]
    emis_dict: dict[str, float]
    pele_dict: dict[str, float] | None
    pgas_dict: dict[str, float] | None
    pdih_dict: dict[str, float] | None

    def disaggregated(self) -> dict[str, dict[str, float] | None]:
        """Per-KPI element dicts keyed ``tdis, idis, ener, cost, emis, pele, pgas, pdih``."""
        return {"tdis": self.tdis_dict, "idis": self.idis_dict, "ener": self.ener_dict,
                "cost": self.cost_dict, "emis": self.emis_dict, "pele": self.pele_dict,
                "pgas": self.pgas_dict, "pdih": self.pdih_dict}


def peak_bins(time_s: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Means of ``values`` over 15-min bins anchored at ``time_s[0]`` (left-closed).

    Parameters
    ----------
    time_s : numpy.ndarray
        Sample times (s), ascending, shape ``(n,)``.
    values : numpy.ndarray
        Shape ``(n,)`` or ``(n, k)`` (time-major).

    Returns
    -------
    bins : numpy.ndarray
        Indices of the non-empty bins, ``floor((t - t0) / 900)``.
    means : numpy.ndarray
        Bin means, shape ``(len(bins),)`` or ``(len(bins), k)``.
    """
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(values, dtype=float)
    idx = np.floor((t - t[0]) / _BIN_S).astype(np.int64)
    bins, inv, counts = np.unique(idx, return_inverse=True, return_counts=True)
    if v.ndim == 1:
        sums = np.bincount(inv, weights=v, minlength=len(bins))
        return bins, sums / counts
    sums = np.stack([np.bincount(inv, weights=v[:, j], minlength=len(bins))
                     for j in range(v.shape[1])], axis=1)
    return bins, sums / counts[:, None]


def _as_float(x: float | np.floating) -> float:
    return float(x)


def compute_kpis(
    time_s: Sequence[float] | np.ndarray,
    signals: Mapping[str, Sequence[float] | np.ndarray],
    kpi_signals: Mapping[str, Sequence[str]],
    boundary: BoundaryLookup,
    area_m2: float,
    electricity_price: str = "constant",
    elapsed_ratios: Sequence[float] = (),
) -> KpiReport:
    """Compute BOPTEST's core KPIs over a stored trajectory.

    Parameters
    ----------
    time_s : array_like
        Sample times (s), ascending, from the test start on (warmup excluded by the caller).
    signals : mapping
        Measurement name -> samples (same length as ``time_s``); must hold every signal named in
        ``kpi_signals``.
    kpi_signals : mapping
        BOPTEST ``kpis.json``: source label (``"AirZoneTemperature[1]"``, ``"ElectricPower"``...)
        -> measurement names.
    boundary : BoundaryLookup
        Zero-order-hold look-up of set points, CO2 limits, prices and emission factors.
    area_m2 : float
        Floor area (m2), > 0.
    electricity_price : {"constant", "dynamic", "highly_dynamic"}
        Scenario price.
    elapsed_ratios : sequence of float
        Recorded (control wall time / control step) ratios for ``time_rat``.

    Returns
    -------
    KpiReport
    """
    if electricity_price not in PRICE_SCENARIOS:
        raise ValueError(f"electricity_price: expected one of {list(PRICE_SCENARIOS)}, "
                         f"received {electricity_price!r}")
    if not area_m2 > 0:
        raise ValueError(f"area_m2: expected > 0, received {area_m2!r}")
    t = np.asarray(time_s, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"time_s: expected a non-empty 1-d array, received shape {t.shape}")
    needed = [s for sigs in kpi_signals.values() for s in sigs]
    missing = [s for s in needed if s not in signals]
    if missing:
        raise ValueError(f"signals: expected every kpis.json signal, missing {missing}")
    data = {s: np.asarray(signals[s], dtype=float) for s in needed}
    for s, v in data.items():
        if v.shape != t.shape:
            raise ValueError(f"signals[{s!r}]: expected shape {t.shape}, received {v.shape}")
    scen = PRICE_SCENARIOS[electricity_price]
    fac = ENERGY_FACTOR_KWH_PER_J

    # --- discomfort (kpis.json key order)
    tdis_src = [k for k in kpi_signals
                if k.startswith("AirZoneTemperature") or k.startswith("OperativeZoneTemperature")]
    idis_src = [k for k in kpi_signals if k.startswith("CO2Concentration")]
    tdis_dict: dict[str, float] = {}
    tdis_tot = 0.0
    for src in tdis_src:
        zone = src.split("[")[1][:-1]
        lo = boundary.lookup_zoh(f"LowerSetp[{zone}]", t)
        hi = boundary.lookup_zoh(f"UpperSetp[{zone}]", t)
        for s in kpi_signals[src]:
            y = data[s]
            d_lo = lo - y
            d_lo[d_lo < 0] = 0
            d_hi = y - hi
            d_hi[d_hi < 0] = 0
            a = _as_float(np.trapezoid(d_lo, t) / 3600.0)
            b = _as_float(np.trapezoid(d_hi, t) / 3600.0)
            tdis_dict[s[:-1] + "dTlower_y"] = a
            tdis_dict[s[:-1] + "dTupper_y"] = b
            tdis_tot = tdis_tot + a / len(tdis_src) + b / len(tdis_src)
    idis_dict: dict[str, float] = {}
    idis_tot = 0.0
    for src in idis_src:
        zone = src.replace("CO2Concentration[", "")[:-1]
        hi = boundary.lookup_zoh(f"UpperCO2[{zone}]", t)
        for s in kpi_signals[src]:
            d_hi = data[s] - hi
            d_hi[d_hi < 0] = 0
            a = _as_float(np.trapezoid(d_hi, t) / 3600.0)
            idis_dict[s[:-1] + "dIupper_y"] = a
            idis_tot = idis_tot + a / len(idis_src)

    # --- energy, cost, emissions (BOPTEST source order)
    power_src = [s for s in _SOURCES if "Power" in s and s in kpi_signals]
    ener_dict: dict[str, float] = {}
    cost_dict: dict[str, float] = {}
    emis_dict: dict[str, float] = {}
    ener_tot = cost_tot = emis_tot = 0.0
    for src in power_src:
        price_name = "Price" + src + (scen if "ElectricPower" in src else "")
        price = boundary.lookup_zoh(price_name, t)
        emis = boundary.lookup_zoh("Emissions" + src, t)
        for s in kpi_signals[src]:
            p = data[s]
            e = _as_float(np.trapezoid(p, t) * fac)
            c = _as_float(np.trapezoid(np.multiply(price, p), t) * fac)
            m = _as_float(np.trapezoid(np.multiply(emis, p), t) * fac)
            ener_dict[s], cost_dict[s], emis_dict[s] = e, c, m
            ener_tot = ener_tot + e / area_m2
            cost_tot = cost_tot + c / area_m2
            emis_tot = emis_tot + m / area_m2
    if "FreshWaterFlowRate" in kpi_signals:
        price = boundary.lookup_zoh("PriceFreshWaterFlowRate", t)
        for s in kpi_signals["FreshWaterFlowRate"]:
            c = _as_float(np.trapezoid(np.multiply(price, data[s]), t))
            cost_dict[s] = c
            cost_tot = cost_tot + c / area_m2

    # --- peaks
    peaks: dict[str, float | None] = {}
    peak_dicts: dict[str, dict[str, float] | None] = {}
    for label, src in _PEAKS:
        if src not in kpi_signals:
            peaks[label], peak_dicts[label] = None, None
            continue
        sigs = list(kpi_signals[src])
        cols = np.stack([data[s] for s in sigs], axis=1)
        _, means = peak_bins(t, np.concatenate([cols, cols.sum(axis=1)[:, None]], axis=1))
        means = means / area_m2 / 1000.0
        i = int(np.argmax(means[:, -1]))
        peaks[label] = _as_float(means[i, -1])
        peak_dicts[label] = {s: _as_float(means[i, j]) for j, s in enumerate(sigs)}

    ratios = list(elapsed_ratios)
    time_rat = _as_float(np.mean(ratios)) if ratios else None
    totals: dict[str, float | None] = {
        "tdis_tot": tdis_tot, "idis_tot": idis_tot, "ener_tot": ener_tot, "cost_tot": cost_tot,
        "emis_tot": emis_tot, "pele_tot": peaks["pele"], "pgas_tot": peaks["pgas"],
        "pdih_tot": peaks["pdih"], "time_rat": time_rat}
    return KpiReport(totals, tdis_dict, idis_dict, ener_dict, cost_dict, emis_dict,
                     peak_dicts["pele"], peak_dicts["pgas"], peak_dicts["pdih"])
