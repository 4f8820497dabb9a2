r"""Delivered zone power as the planned input of a VAV-reheat building (``multizone_office_simple_air``).

Why
---
BOPTEST's multizone office has an AHU (fan, mixing box, heating and cooling coils, supply-air
loop) and five VAV boxes with reheat, driven by the baseline's local loops. Planning its raw
signals (dampers, reheat valves, AHU valves) with a learned model was exploited (bang-bang
dampers, heating and cooling at once, the fan left on all night). Each zone's air node is,
however, linear in the sensible power the supply air delivers to it,

.. math::

    Q_z = \rho\, c_p\, \dot V_z\, (T_{sup,z} - T_z),

measurable from BOPTEST's ``hvac_reaZon<Z>_V_flow_y``, ``_TSup_y`` and ``_TZon_y``
(:meth:`VAVMap.delivered_kw`), and the priced electric power is, to first order, linear in it.

Parametrisation (the supervisory MPC)
-------------------------------------
The planned inputs are, per zone, the delivered heating and cooling powers
``u = (q_hea,z…, q_coo,z…)`` in kW, all ``≥ 0`` with ``Q_z = 1000 (q_hea,z − q_coo,z)``
(:attr:`VAVMap.input_names`). The zone temperatures are a linear MIMO ARX in the five net powers
and the weather and gain forecasts (:func:`fit_zone_arx`, closed-form least squares). Each input
is priced per step (:meth:`VAVMap.input_cost`) by the electricity price over the plant's
efficiency at the forecast outdoor temperature:

.. math::

    c_{hea}[t] = \pi[t]\,\frac{\Delta t}{3600}\Big(\frac{1}{\mathrm{COP}_{hp}(T_{out}[t])} + f_{fan}[t]\Big),
    \quad \mathrm{COP}_{hp} = \eta_C \frac{T_{hw}}{T_{hw} - T_{out} + \Delta T_{eva}},

and the same with the chiller's ``1/COP_chi(T_out)`` (a line through the plant's rated points)
for cooling; ``f_fan`` is the fan's electric power per kW delivered when the fan runs only for
the plan (outside occupancy), 0 in occupancy where the baseline's schedule runs it anyway.
Both powers are priced, so an optimum never heats and cools a zone at once. Each step's input
bounds are the zone capacities of the mode the step falls in (:meth:`VAVMap.capacity_kw`:
occupied, or the pre-conditioning mode outside occupancy), fitted from the data's delivered powers.

Static inverse map (:meth:`VAVMap.payload`) through the baseline's own local loops
--------------------------------------------------------------------------------
The plan's zone temperature at the end of the first step, ``T̂_z``, becomes the set point of
the zone loop that the plan uses, inside the comfort band (margins ``m_h``, ``m_c``):

* occupied (06:00–19:00, the baseline's schedule): heating set point ``max(T̂_z, lo + m_h)``
  when the plan heats zone ``z`` (else ``lo + m_h``), cooling set point ``min(T̂_z, hi − m_c)``
  when it cools (else ``hi − m_c``), never closer than :attr:`VAVMap.dead_band_K`; the AHU fan,
  supply-air set point (12 °C, within the spec's 5–20 °C bound on ``hvac_reaAhu_TSup_y``) and
  the outdoor-air damper (its minimum, hence the baseline's CO2) stay the baseline's;
* outside occupancy, only when the plan pre-conditions (total planned heating or cooling above
  :attr:`VAVMap.threshold_kw`): the AHU fan at :attr:`VAVMap.fan_speed`, the supply-air set
  point at 35 °C for heating or 12 °C for cooling (the baseline's warm-up and set-up values),
  the set points of the zones the plan conditions at ``T̂_z`` and the others at the unoccupied
  12 / 30 °C; otherwise every override is released (the baseline's off / setback / warm-up modes).

Heating and cooling set points are ordered by the dead band and only one AHU mode runs at a
time, so the building never heats and cools a zone at once through this map.

Example
-------
>>> vav = VAVMap()
>>> len(vav.input_names), vav.input_names[0], vav.input_names[5]
(10, 'vav_qHeaCor_kW', 'vav_qCooCor_kW')
>>> round(float(vav.hp_cop(273.15)), 2)
2.05
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpmpc.arx import ARXModel
from qpmpc.errors import ProblemError

__all__ = ["ZONES", "VAVMap", "fit_zone_arx", "zone_disturbances"]

#: Zone stems of BOPTEST's point names, in the case's KPI order.
ZONES = ("Cor", "Eas", "Nor", "Sou", "Wes")
_RHO_CP_KJ_M3K = 1.2 * 1006.0 / 1000.0
_UNOCC_HEA = 285.15
_UNOCC_COO = 303.15


def zone_disturbances(zone: str) -> tuple[str, ...]:
    """Forecast points of zone ``zone`` (stem, e.g. ``"Cor"``) that its ARX row takes."""
    z = zone.lower()
    return ("TDryBul", "HDirNor", "HDifHor", f"InternalGainsRad[{z}]", f"InternalGainsCon[{z}]")


def _default_disturbances() -> tuple[str, ...]:
    out: list[str] = []
    for z in ZONES:
        out += [n for n in zone_disturbances(z) if n not in out]
    return tuple(out)


@dataclass(frozen=True)
class VAVMap:
    """The multizone actuator map: virtual delivered powers ↔ BOPTEST set points (module docstring).

    Parameters
    ----------
    heat_capacity_kw, cool_capacity_kw : tuple of float
        Occupied capacities per zone (kW), :data:`ZONES` order.
    preheat_capacity_kw, precool_capacity_kw : tuple of float
        Capacities outside occupancy with the fan at :attr:`fan_speed`.
    fan_speed : float
        AHU fan signal while pre-conditioning outside occupancy.
    fan_power_kw : float
        Fan electric power at :attr:`fan_speed` (priced per kW delivered at full pre-conditioning).
    heat_margin_K, cool_margin_K : float
        Set-point margins inside the comfort band.
    dead_band_K : float
        Least difference between a zone's cooling and heating set points.
    threshold_kw : float
        Total planned power (kW) below which no pre-conditioning runs outside occupancy.
    hp_carnot_fraction, hot_water_k, hp_approach_k : float
        Heat pump: ``COP = η_C T_hw / max(T_hw − T_out + ΔT_eva, 5)``.
    chiller_eir_ref, chiller_eir_slope : float
        Chiller: ``1/COP = eir_ref + slope (T_out − 24 °C)``.
    occupied_start_h, occupied_end_h : float
        The baseline's occupied schedule (hours of the day).
    start_margin_K, start_window_h : float
        The plan's comfort lower bound is raised by ``start_margin_K`` at the times within
        ``start_window_h`` after the occupied start (:meth:`lower_offset_K`): at 06:00 the
        baseline's occupied mode supplies 12 °C air before the zone heating loops have wound up,
        and the zones dip by up to 1 K over the first half hour, which the zone model does not see.
    co2_limit_ppm, co2_margin_ppm, co2_damper_min : float
        CO2 soft bound (BOPTEST's ``UpperCO2[z]``, 894 ppm in this case): in occupancy a zone whose
        measured CO2 is within ``co2_margin_ppm`` of the limit and that the plan does not cool gets
        its damper overridden at ``co2_damper_min`` rising linearly to 1 at the limit (more supply air at
        the AHU's outdoor-air fraction dilutes it), :meth:`payload`.
    occupied_cooling_plan : bool
        In occupancy, set a cooled zone's cooling set point at the plan's temperature (``True``) or
        always at ``hi − m_c`` (``False``: the plan then decides heating and pre-conditioning only).
    economizer_dt_K : float
        Pre-cooling outside occupancy runs on outdoor air (``yOA = 1``, ``yRet = 0``, ``yHea = 0``; the cooling coil
        only tops up to the 12 °C supply set point) when the measured outdoor temperature is this much
        below the zones' mean; the chiller's price of pre-cooling is then scaled by
        ``clip((T_out − T_sup,coo) / (24 °C − T_sup,coo), 0, 1)``, the share of the coil in the cooling.
    t_sup_heat, t_sup_cool : float
        AHU supply-air set points of pre-heating and pre-cooling (K).
    """

    heat_capacity_kw: tuple[float, ...] = (60.0, 12.0, 14.0, 14.0, 10.0)
    cool_capacity_kw: tuple[float, ...] = (60.0, 12.0, 14.0, 14.0, 10.0)
    preheat_capacity_kw: tuple[float, ...] = (30.0, 6.0, 7.0, 7.0, 5.0)
    precool_capacity_kw: tuple[float, ...] = (15.0, 3.0, 3.5, 3.5, 2.5)
    fan_speed: float = 0.5
    fan_power_kw: float = 1.0
    heat_margin_K: float = 0.2
    cool_margin_K: float = 0.2
    dead_band_K: float = 0.5
    threshold_kw: float = 1.0
    hp_carnot_fraction: float = 0.3
    hot_water_k: float = 318.15
    hp_approach_k: float = 1.5
    chiller_eir_ref: float = 0.24
    chiller_eir_slope: float = 0.0075
    occupied_start_h: float = 6.0
    occupied_end_h: float = 19.0
    t_sup_heat: float = 308.15
    t_sup_cool: float = 285.15
    start_margin_K: float = 0.8
    start_window_h: float = 1.0
    co2_limit_ppm: float = 894.0
    co2_margin_ppm: float = 150.0
    co2_damper_min: float = 0.3
    occupied_cooling_plan: bool = True
    economizer_dt_K: float = 2.0

    def __post_init__(self) -> None:
        for name in ("heat_capacity_kw", "cool_capacity_kw", "preheat_capacity_kw", "precool_capacity_kw"):
            v = getattr(self, name)
            ok = len(v) == len(ZONES) and all(isinstance(x, (int, float)) and math.isfinite(x) and x >= 0 for x in v)
            if not ok:
                raise ProblemError(f"{name}: expected {len(ZONES)} finite capacities >= 0 (kW), got {v!r}")
        for name in ("fan_power_kw", "economizer_dt_K", "start_margin_K", "start_window_h", "heat_margin_K",
                     "cool_margin_K", "dead_band_K", "threshold_kw",
                     "chiller_eir_slope"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ProblemError(f"{name}: expected a finite number >= 0, got {v!r}")
        for name in ("hp_carnot_fraction", "hot_water_k", "chiller_eir_ref"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ProblemError(f"{name}: expected a positive finite number, got {v!r}")
        if not (isinstance(self.fan_speed, (int, float)) and 0.0 < self.fan_speed <= 1.0):
            raise ProblemError(f"fan_speed: expected a fan signal in (0, 1], got {self.fan_speed!r}")
        if not 0.0 <= self.occupied_start_h < self.occupied_end_h <= 24.0:
            raise ProblemError(f"occupied_start_h, occupied_end_h: expected 0 <= start < end <= 24, got "
                               f"{self.occupied_start_h!r}, {self.occupied_end_h!r}")

    # ----------------------------------------------------------------------------- names
    @property
    def zone_outputs(self) -> tuple[str, ...]:
        """Zone air temperature measurements (K)."""
        return tuple(f"hvac_reaZon{z}_TZon_y" for z in ZONES)

    @property
    def input_names(self) -> tuple[str, ...]:
        """The 10 virtual inputs: heating kW of each zone, then cooling kW of each zone."""
        return tuple(f"vav_qHea{z}_kW" for z in ZONES) + tuple(f"vav_qCoo{z}_kW" for z in ZONES)

    @property
    def case_inputs(self) -> tuple[str, ...]:
        """The BOPTEST ``_u`` signals the map may override."""
        return (tuple(f"hvac_oveZonSup{z}_TZonHeaSet_u" for z in ZONES)
                + tuple(f"hvac_oveZonSup{z}_TZonCooSet_u" for z in ZONES)
                + tuple(f"hvac_oveZonAct{z}_yDam_u" for z in ZONES)
                + ("hvac_oveAhu_yFan_u", "hvac_oveAhu_TSupSet_u", "hvac_oveAhu_yOA_u", "hvac_oveAhu_yRet_u",
                   "hvac_oveAhu_yHea_u"))

    @property
    def disturbances(self) -> tuple[str, ...]:
        """Default model disturbances: outdoor temperature, direct and diffuse radiation, each zone's gains."""
        return _default_disturbances()

    def bound_points(self) -> tuple[str, ...]:
        """Comfort-band forecast points the map reads (lower then upper, :data:`ZONES` order)."""
        return (tuple(f"LowerSetp[{z.lower()}]" for z in ZONES) + tuple(f"UpperSetp[{z.lower()}]" for z in ZONES))

    # ----------------------------------------------------------------------------- physics
    def hp_cop(self, t_out_k: ArrayLike) -> NDArray[np.float64]:
        """Heat-pump COP at outdoor temperature ``t_out_k`` (K)."""
        t = np.asarray(t_out_k, dtype=np.float64)
        return self.hp_carnot_fraction * self.hot_water_k / np.maximum(self.hot_water_k - t + self.hp_approach_k, 5.0)

    def chiller_eir(self, t_out_k: ArrayLike) -> NDArray[np.float64]:
        """Chiller electric input per unit of cooling at outdoor temperature ``t_out_k`` (K), at least 0.1."""
        t = np.asarray(t_out_k, dtype=np.float64)
        return np.maximum(self.chiller_eir_ref + self.chiller_eir_slope * (t - 297.15), 0.1)

    def occupied(self, t_s: ArrayLike) -> NDArray[np.bool_]:
        """Whether steps starting at simulation times ``t_s`` (s) fall in the baseline's occupied schedule."""
        tod = np.mod(np.asarray(t_s, dtype=np.float64), 86400.0) / 3600.0
        return (tod >= self.occupied_start_h - 1e-9) & (tod < self.occupied_end_h - 1e-9)

    def lower_offset_K(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """Raise (K) of the comfort lower bound at times ``t_s`` (s): :attr:`start_margin_K` in the start window."""
        tod = np.mod(np.asarray(t_s, dtype=np.float64), 86400.0) / 3600.0
        inside = (tod >= self.occupied_start_h - 1e-9) & (tod <= self.occupied_start_h + self.start_window_h + 1e-9)
        return np.where(inside, self.start_margin_K, 0.0)

    def capacity_kw(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """``(n, 10)`` input upper bounds of steps starting at ``t_s`` (occupied or pre-conditioning capacities)."""
        occ = np.atleast_1d(self.occupied(t_s))[:, None]
        occ_cap = np.array(self.heat_capacity_kw + self.cool_capacity_kw)
        pre_cap = np.array(self.preheat_capacity_kw + self.precool_capacity_kw)
        return np.where(occ, occ_cap, pre_cap)

    @property
    def max_capacity_kw(self) -> NDArray[np.float64]:
        """``(10,)`` the larger of the two modes' capacities (the problem's default input box)."""
        return np.maximum(np.array(self.heat_capacity_kw + self.cool_capacity_kw),
                          np.array(self.preheat_capacity_kw + self.precool_capacity_kw))

    def input_cost(self, t_s: ArrayLike, t_out_k: ArrayLike, price: ArrayLike, step_s: float
                   ) -> NDArray[np.float64]:
        """``(n, 10)`` cost of 1 kW of each input held over one step (currency), module docstring.

        ``t_s``, ``t_out_k`` and ``price`` (currency/kWh, floored at 0) are per step.
        """
        t = np.atleast_1d(np.asarray(t_s, dtype=np.float64))
        pr = np.maximum(np.atleast_1d(np.asarray(price, dtype=np.float64)), 0.0) * float(step_s) / 3600.0
        occ = self.occupied(t)
        pre_h = max(sum(self.preheat_capacity_kw), 1e-6)
        pre_c = max(sum(self.precool_capacity_kw), 1e-6)
        fan_h = np.where(occ, 0.0, self.fan_power_kw / pre_h)
        fan_c = np.where(occ, 0.0, self.fan_power_kw / pre_c)
        hea = pr * (1.0 / self.hp_cop(t_out_k) + fan_h)
        to = np.asarray(t_out_k, dtype=np.float64)
        share = np.where(~occ & (to < 297.15 - self.economizer_dt_K),
                         np.clip((to - self.t_sup_cool) / (297.15 - self.t_sup_cool), 0.0, 1.0), 1.0)
        coo = pr * (self.chiller_eir(t_out_k) * share + fan_c)
        n = len(ZONES)
        return np.concatenate([np.tile(hea[:, None], (1, n)), np.tile(coo[:, None], (1, n))], axis=1)

    def delivered_kw(self, state: Mapping[str, Any]) -> NDArray[np.float64]:
        """``(10,)`` heating and cooling power (kW) the supply air delivers to each zone, from measurements.

        ``ρ c_p V_flow (T_sup,z − T_z)`` split by sign; NaN where a measurement is missing.
        """
        out = np.full(2 * len(ZONES), np.nan)
        for k, z in enumerate(ZONES):
            try:
                v = float(state[f"hvac_reaZon{z}_V_flow_y"])
                dt = float(state[f"hvac_reaZon{z}_TSup_y"]) - float(state[f"hvac_reaZon{z}_TZon_y"])
                q = _RHO_CP_KJ_M3K * v * dt
            except (KeyError, TypeError, ValueError):
                continue
            if math.isfinite(q):
                out[k], out[len(ZONES) + k] = max(q, 0.0), max(-q, 0.0)
        return out

    # ----------------------------------------------------------------------------- inverse map
    def payload(self, u: ArrayLike, t_s: float, t_next: ArrayLike, lower: ArrayLike, upper: ArrayLike,
                measurements: Mapping[str, Any] | None = None) -> dict[str, float]:
        """Return the ``/advance`` body realising the planned first input ``u`` (module docstring).

        Parameters
        ----------
        u : array_like
            ``(10,)`` planned powers (kW) of the step starting at ``t_s`` (s).
        t_next : array_like
            ``(5,)`` the plan's zone temperatures at the end of the step (K).
        lower, upper : array_like
            ``(5,)`` comfort band at the end of the step (K).
        measurements : mapping, optional
            The last measurements; their zone CO2 (``hvac_reaZon<Z>_CO2Zon_y``) drives the CO2 bound.
        """
        uu = np.asarray(u, dtype=np.float64).reshape(-1)
        n = len(ZONES)
        if uu.shape != (2 * n,) or not np.isfinite(uu).all():
            raise ProblemError(f"u: expected {2 * n} finite powers (kW), got {uu.tolist()}")
        tp, lo, hi = (np.asarray(a, dtype=np.float64).reshape(-1) for a in (t_next, lower, upper))
        for name, a in (("t_next", tp), ("lower", lo), ("upper", hi)):
            if a.shape != (n,) or not np.isfinite(a).all():
                raise ProblemError(f"{name}: expected {n} finite zone temperatures (K), got {a.tolist()}")
        qh, qc = uu[:n], uu[n:]
        eps = 1e-3
        # BOPTEST keeps an override active until released: every signal of the map is in every payload
        out = self.release_payload()
        if bool(self.occupied(float(t_s))):
            for k, z in enumerate(ZONES):
                h_lo, c_hi = lo[k] + self.heat_margin_K, hi[k] - self.cool_margin_K
                th, tc = h_lo, c_hi
                if qh[k] > eps:
                    th = min(max(tp[k], h_lo), c_hi - self.dead_band_K)
                if qc[k] > eps and self.occupied_cooling_plan:
                    tc = max(min(tp[k], c_hi), h_lo + self.dead_band_K)
                th = min(th, tc - self.dead_band_K)
                self.set_zone_setpoints(out, z, th, tc)
                co2 = (math.nan if measurements is None
                       else float(measurements.get(f"hvac_reaZon{z}_CO2Zon_y", math.nan)))
                excess = co2 - (self.co2_limit_ppm - self.co2_margin_ppm)
                if math.isfinite(co2) and excess > 0 and qc[k] <= eps:
                    y = min(self.co2_damper_min + (1.0 - self.co2_damper_min) * excess / max(self.co2_margin_ppm, 1.0),
                            1.0)
                    key = f"hvac_oveZonAct{z}_yDam_u"
                    out[key], out[key[:-2] + "_activate"] = y, 1.0
            return out
        heat, cool = float(qh.sum()), float(qc.sum())
        if max(heat, cool) <= self.threshold_kw:
            return out
        heating = heat >= cool
        for k, z in enumerate(ZONES):
            if heating:
                th = min(max(tp[k], lo[k]), hi[k] - self.dead_band_K) if qh[k] > eps else _UNOCC_HEA
                tc = _UNOCC_COO
            else:
                tc = max(min(tp[k], hi[k]), lo[k] + self.dead_band_K) if qc[k] > eps else _UNOCC_COO
                th = _UNOCC_HEA
            self.set_zone_setpoints(out, z, min(th, tc - self.dead_band_K), tc)
        sets: list[tuple[str, float]] = [("hvac_oveAhu_yFan_u", self.fan_speed),
                                          ("hvac_oveAhu_TSupSet_u", self.t_sup_heat if heating else self.t_sup_cool)]
        t_out = math.nan if measurements is None else float(measurements.get("weaSta_reaWeaTDryBul_y", math.nan))
        if not heating and math.isfinite(t_out) and t_out < float(tp.mean()) - self.economizer_dt_K:
            sets += [("hvac_oveAhu_yOA_u", 1.0), ("hvac_oveAhu_yRet_u", 0.0), ("hvac_oveAhu_yHea_u", 0.0)]
        for name, v in sets:
            out[name], out[name[:-2] + "_activate"] = float(v), 1.0
        return out

    @staticmethod
    def set_zone_setpoints(out: dict[str, float], zone: str, th: float, tc: float) -> None:
        """Write zone ``zone``'s heating and cooling set points ``th``, ``tc`` (K), activated, into ``out``."""
        for key, v in ((f"hvac_oveZonSup{zone}_TZonHeaSet_u", th), (f"hvac_oveZonSup{zone}_TZonCooSet_u", tc)):
            out[key], out[key[:-2] + "_activate"] = float(v), 1.0

    def release_payload(self) -> dict[str, float]:
        """``/advance`` body handing every signal of the map back to the baseline's loops."""
        return {name[:-2] + "_activate": 0.0 for name in self.case_inputs}


def fit_zone_arx(dataset: Any, *, lags: tuple[int, int, int] = (2, 2, 1), ridge: float = 1e-6,
                 split: str | None = "train", vav: VAVMap | None = None,
                 disturbances: Sequence[str] | None = None, monotone: bool = False) -> ARXModel:
    """Closed-form least-squares MIMO ARX of the zone temperatures in the delivered net powers.

    Row of zone ``z`` (target ``T_z[t+1]``): its own temperature at lags ``0..p-1``, the other
    zones' at lag 0 (the inter-zone coupling), its own net power ``q_hea,z − q_coo,z`` at lags
    ``0..q-1`` and its disturbances (:func:`zone_disturbances`) at lags ``0..r-1``, plus a constant.

    Parameters
    ----------
    dataset : TrajectoryDataset
        Outputs: the zone temperatures (``VAVMap.zone_outputs`` order); inputs
        ``VAVMap.input_names``; disturbances containing the model's.
    lags : (p, q, r)
    ridge : float
        Tikhonov weight relative to the regressors' mean square.
    split : str or None
        Trajectories to fit on (``None``: all).
    vav : VAVMap, optional
    disturbances : sequence of str, optional
        Disturbance order of the model (default ``VAVMap.disturbances``).
    monotone : bool
        Keep only non-negative lag coefficients of the net power (refit without the negative ones until
        none is left): heating then never lowers a zone's temperature at a later step. A free fit's
        alternating lags (e.g. ``+0.053, +0.005, −0.038`` K/kW on the core) let a plan cool now to be
        warmer three steps later, which outside occupancy, where pre-cooling on outdoor air is nearly
        free, a QP exploits.

    Returns
    -------
    ARXModel
        ``ny = 5``, ``nu = 10``, ``nd = len(disturbances)``.
    """
    m = VAVMap() if vav is None else vav
    p, q, r = lags
    for v in (p, q, r):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ProblemError(f"lags: expected three positive integers (p, q, r), got {lags!r}")
    if tuple(dataset.output_names) != m.zone_outputs:
        raise ProblemError(f"dataset: expected outputs {list(m.zone_outputs)}, got {list(dataset.output_names)}")
    if tuple(dataset.input_names) != m.input_names:
        raise ProblemError(f"dataset: expected inputs {list(m.input_names)}, got {list(dataset.input_names)}")
    dists = m.disturbances if disturbances is None else tuple(disturbances)
    bad = [n for n in dists if n not in dataset.disturbance_names]
    if bad:
        raise ProblemError(f"disturbances: expected names of the dataset's {list(dataset.disturbance_names)}, "
                           f"got {bad}")
    keep = [k for k, s in enumerate(dataset.split) if split is None or s == split]
    if not keep:
        raise ProblemError(f"split: no trajectory labelled {split!r} in the dataset")
    n = len(ZONES)
    A = np.zeros((p, n, n))
    B = np.zeros((q, n, 2 * n))
    C = np.zeros((r, n, len(dists)))
    e = np.zeros(n)
    lag = max(p, q, r)
    for z in range(n):
        own = [i for i, name in enumerate(dists) if name in zone_disturbances(ZONES[z])]
        idist = [dataset.disturbance_names.index(dists[i]) for i in own]
        others = [j for j in range(n) if j != z]
        rows, target = [], []
        for k in keep:
            Y = np.asarray(dataset.y[k])
            U = np.asarray(dataset.u[k])
            D = np.asarray(dataset.d[k])[:, idist]
            qn = U[:, z] - U[:, n + z]
            for t in range(lag - 1, U.shape[0]):
                reg = [Y[t - i, z] for i in range(p)] + [Y[t, j] for j in others]
                reg += [qn[t - i] for i in range(q)] + [v for i in range(r) for v in D[t - i]]
                rows.append(reg + [1.0])
                target.append(Y[t + 1, z])
        X, yv = np.asarray(rows), np.asarray(target)
        good = np.isfinite(X).all(axis=1) & np.isfinite(yv)
        X, yv = X[good], yv[good]
        if X.shape[0] <= X.shape[1]:
            raise ProblemError(f"dataset: expected more than {X.shape[1]} finite samples of zone {ZONES[z]}, "
                               f"got {X.shape[0]}")
        q_cols = list(range(p + n - 1, p + n - 1 + q))
        active = np.ones(X.shape[1], dtype=bool)
        while True:
            theta = np.zeros(X.shape[1])
            Xa = X[:, active]
            scale = np.sqrt(np.mean(Xa**2, axis=0)) + 1e-12
            Xs = Xa / scale
            theta[active] = np.linalg.solve(Xs.T @ Xs + ridge * X.shape[0] * np.eye(Xs.shape[1]), Xs.T @ yv) / scale
            neg = [c for c in q_cols if active[c] and theta[c] < 0]
            if not monotone or not neg or sum(active[c] for c in q_cols) <= 1:
                break
            active[min(neg, key=lambda c: theta[c])] = False
        A[:, z, z] = theta[:p]
        A[0, z, others] = theta[p:p + n - 1]
        o = p + n - 1
        B[:, z, z] = theta[o:o + q]
        B[:, z, n + z] = -theta[o:o + q]
        o += q
        C[:, z, own] = theta[o:o + r * len(own)].reshape(r, len(own))
        e[z] = theta[-1]
    return ARXModel(A, B, C, e)


def fit_capacities(dataset: Any, vav: VAVMap | None = None, *, quantile: float = 0.95) -> VAVMap:
    """Return ``vav`` with its four capacity tuples set to the ``quantile`` of the data's delivered powers.

    Occupied steps give the occupied capacities, the others (where a power was delivered) the
    pre-conditioning ones; a zone without such samples keeps its value.
    """
    from dataclasses import replace

    m = VAVMap() if vav is None else vav
    if not 0.5 <= quantile <= 1.0:
        raise ProblemError(f"quantile: expected a number in [0.5, 1], got {quantile!r}")
    n = len(ZONES)
    U = np.concatenate([np.asarray(u) for u in dataset.u])
    T = np.concatenate([np.asarray(t)[:-1] for t in dataset.time_s])
    occ = m.occupied(T)
    caps: dict[str, tuple[float, ...]] = {}
    for name, mask, cols in (("heat_capacity_kw", occ, slice(0, n)), ("cool_capacity_kw", occ, slice(n, 2 * n)),
                             ("preheat_capacity_kw", ~occ, slice(0, n)),
                             ("precool_capacity_kw", ~occ, slice(n, 2 * n))):
        sub = U[mask][:, cols]
        old = getattr(m, name)
        vals = []
        for k in range(n):
            col = sub[:, k]
            col = col[np.isfinite(col) & (col > 0.05)]
            vals.append(float(np.quantile(col, quantile)) if col.size >= 10 else old[k])
        caps[name] = tuple(vals)
    return replace(m, heat_capacity_kw=caps["heat_capacity_kw"], cool_capacity_kw=caps["cool_capacity_kw"],
                   preheat_capacity_kw=caps["preheat_capacity_kw"], precool_capacity_kw=caps["precool_capacity_kw"])
