"""Reduced-order physics of BOPTEST's ``multizone_office_simple_air`` (5-zone VAV with reheat, Chicago).

A lumped-parameter model written for this project, calibrated against BOPTEST's reference
results (``docs/calibration/multizone_office_simple_air.md``). It is *not* the Modelica model:
the envelope is an RC network, the HVAC components are static maps with a few states (first-order
lags of the AHU coil section and the terminal reheat, the dynamic duct-pressure reset, an optional
heating-airflow hysteresis flag per zone) and the baseline loops
C1-C3 are simplified (ideal sequencing where BOPTEST has PI loops on fast variables).

Model
-----
Zones ``z`` in {cor, eas, nor, sou, wes} (floor areas, design flows, minimum outdoor air and
reheat loads of docs/boptest.md §2.2; height 2.74 m; perimeter depth 4.57 m, facades 49.91 m N/S and
33.27 m E/W, window-to-wall ratio 0.33). Thermal states (K): zone air ``T_a,z`` (air plus
furnishings, ``C_a = f_air rho c_p V``), internal mass ``T_m,z`` (floor slab / ceiling /
partitions, ``C_m = c_m A``) and, for the four perimeter zones, the exterior wall ``T_w,z``::

    C_a dT_a/dt = H_am (T_m - T_a) + H_aw (T_w - T_a) + U_g A_g (T_out - T_a)
                  + sum_j G_iz (T_a,j - T_a) + Q_con + f_sa Q_sol + Q_hvac + Q_inf
    C_m dT_m/dt = H_am (T_a - T_m) + Q_rad + (1 - f_sa) Q_sol
    C_w dT_w/dt = H_aw (T_a - T_w) + H_wo (T_sa - T_w)

with ``H_am = h_m A``, ``H_aw = h_in A_opaque``, ``H_wo = U_w A_opaque``, the inter-zone
coupling ``G_iz`` through the open doorways between each perimeter zone and the core, the
sol-air temperature ``T_sa = T_out + (alpha I - eps F_sky h_r (T_out - T_sky)) / h_o`` and the
transmitted solar ``Q_sol = f_shgc SHGC A_g (I_b K(theta) + I_d 0.9)`` (ASHRAE incidence
modifier ``K = 1 - 0.1 (1/cos(theta) - 1)``); ``I`` = beam + isotropic sky diffuse + ground
reflected (albedo 0.2) irradiance on the facade. Wind-driven infiltration of the perimeter zones
``Q_inf = rho c_p V (ach / 3600) (v_wind / 4 m/s) (T_out - T_a)``. Terminal units deliver
``Q_hvac = rho c_p V_z (T_dis,z - T_a,z)``.

CO2 (ppm), explicit per sample, with ``g`` = 8.64e-6 kg/s per person as ppm m3/s::

    V dC/dt = V_z (C_sup - C) + V_inf (400 - C) + sum_j V_iz (C_j - C) + n_occ g
    C_sup = f_oa 400 + (1 - f_oa) C_ret

Humidity (latent coil load only): ``w_ret = w_sup + sum Q_lat / (m h_fg)``,
``w_mix = f_oa w_out + (1 - f_oa) w_ret``, the cooling coil dries the air to saturation at
``T_sup - 1 K``.

HVAC (static maps, except the two lags, the duct-pressure reset and the hysteresis flags):

* VAV boxes: ``V_z = V_des,z y_dam,z sqrt(dp / dp_n)`` up to ``dp_c`` (``box_control_dp_pa``,
  50 Pa), above it pressure-independent with an excess flow growing with the pressure,
  ``V_z = V_des,z (y_dam,z sqrt(dp_c / dp_n) + c min(y_dam,z / r_min,z, 1) (dp - dp_c))``
  (``c = box_overflow_per_pa``; BOPTEST's boxes pass 1.58 x their 0.3 set point at 360 Pa);
  reheat ``Q_rh = y_rh,act k_rh Q_rh,des`` (discharge at most 45 degC), where the effective
  signal follows the valve/coil characteristic of the valve signal,
  ``tau_rh dy_rh,act/dt = f(y_rh) - y_rh,act`` (valve, coil and discharge duct;
  ``reheat_time_constant_s``), ``f(y) = (1 - b) y + b (1 - exp(-y / y_q))``
  (``reheat_valve_quick_fraction``, ``reheat_valve_quick_signal``; ``b = 0``: linear);
  ``T_dis = T_sup + Q_rh / (rho c_p V_z)``.
* Fan/duct: ``dp_fan = dp + k_s V^2 = y_fan^2 dp_0``; so a commanded fan speed gives
  ``dp = y_fan^2 dp_0 / (1 + k_s S^2)`` with ``S = sum V_des y_dam / sqrt(dp_n)`` (above
  ``dp_c`` the root of ``dp + k_s (a + l dp)^2 = y_fan^2 dp_0``, the total flow being
  ``a + l dp`` there), and a
  baseline fan tracking ``dp_set`` runs at ``y_fan = sqrt((dp_set + k_s V^2) / dp_0)`` in
  [0.1, 1]. Power ``P_fan = V (dp + k_ahu V^2) / (0.7 * 0.7)``.
* AHU mixing: outdoor-air fraction ``f_oa = g y_oa / (g y_oa + y_ret)``; minimum damper
  0.47 at fan 0.44 to 0.32 at fan 1 (linear); coils ``Q_hea = y_hea Q_hea,max``,
  ``Q_coo = y_coo Q_coo,max`` limited by the water temperatures (45 degC, 6 degC);
  the supply air sees the coil rise through a first-order lag of the coil section (coil metal,
  water and duct storage; ``coil_time_constant_s``): ``T_sup = T_mix + dT_coil`` with
  ``tau_coil ddT_coil/dt = dT_static - dT_coil`` (``dT_static`` the static coil rise); the
  coil heat flows on the water side (plant loads) are the static ones.
* Plant: heat pump ``P = Q_hp / (0.3 T_con / (T_con - T_eva))`` with ``T_con`` = 318.15 K,
  ``T_eva = T_out - dT_eva``; chiller ``P = Q_chi / COP``, ``COP = 3.1 / EIR(T_chw, T_out)``
  (:func:`chiller_cop`: the ElectricEIR temperature curve of BOPTEST's York YCAL0033EE, a
  biquadratic fitted to that chiller's full-load table, 6 degC leaving water, condenser air at
  the outdoor temperature; the table's power is proportional to the load, so the part-load
  ratio does not enter), chiller load (coil sensible + latent) at most ``chiller_capacity_w`` (the sensible
  coil load is cut, the supply air warms); distribution pumps ``P = V_w 45 kPa / 0.49`` with ``V_w = Q / (rho_w c_w dT_w)``;
  AHU coil pumps ``P = P_nom y_pum``.

Baseline control (acting on every input that is not overridden; docs/boptest.md §2.2):

* Modes: occupied 06:00-19:00 (20/24 degC, fan on, supply 12 degC, economiser, minimum OA);
  otherwise off (12/30 degC) unless: setback (min zone T < 12 degC, until > 13 degC and at
  least 30 min; supply 35 degC), set-up (max > 30 degC, until < 29 degC, 30 min), warm-up
  (05:30-06:00, starts when the mean T < 20 degC: 20/30 degC, 35 degC; once the coldest zone
  is above 19.5 degC, ``delTRooOnOff`` / 2 = 0.5 K below the occupied heating set point, it
  goes straight to the occupied mode, which then holds until 19:00, as BOPTEST's mode
  selector, transition ``t3``), pre-cool (05:30-06:00, outdoor
  < 13 degC, mean > 24 degC: 12/24 degC, 12 degC, economiser); zero minimum OA when unoccupied.
* C1 per zone (Buildings ``VAVReheat`` ``RoomVAV``, "dual maximum with constant volume
  heating"): PI (``k = 0.1, Ti = 120 s``, anti-windup) for cooling ``y_c`` and heating
  ``y_h``; ``r_min = max(1.5 V_oa / V_des, 0.15)``, ``r_hea = 0.3``. Default
  (``heating_flow_hysteresis_k`` = 0): airflow ratio ``r = max(r_min + (1 - r_min) y_c,
  r_hea)`` while ``y_h > 0``, else ``r_min + (1 - r_min) y_c``. With
  ``heating_flow_hysteresis_k`` = ``dT`` > 0 (BOPTEST's logic, ``dT`` = 0.5 K):
  ``r = r_b + (1 - r_b) y_c`` with ``r_b = r_hea`` while a heating-airflow flag is on, else
  ``r_min``; the flag is a hysteresis on ``T_set,hea - T_a``, on above 0, off below ``-dT``
  (BOPTEST's ``results_set_scenario``: the south box drops 0.30 -> 0.174 when the zone passes
  20.5 degC and returns to 0.30 below 20.0 degC; the other boxes stay at 0.30 all occupied
  day at 20.0 degC with the valve near 0). Reheat valve ``y_rh = max((y_h - s) / (1 - s),
  0)`` (``s = reheat_valve_start``, calibrated 0.15; 0: ``y_rh = y_h``), held at 0 in the warm-up,
  setback and set-up modes (the 35 degC AHU supply heats alone, as in BOPTEST's
  ``results_initialize_initial``).
* C2: duct pressure reset ``dp_set = max(clip(dp_n (max_z r / 0.9)^2, 50, 410), p_r)``: the
  static form of the PI that keeps the most open damper at 0.9, and the start-up ramp
  ``p_r``: 410 Pa when the fan starts after at least 30 min off, then ``dp_r/dt = -g (0.9 -
  max_z y_dam)`` within [50, 410] Pa (``g = duct_pressure_reset_gain_pa_s``; BOPTEST's
  ``results_initialize_initial``: 410 -> 50 Pa in ~25 min with the dampers at 0.3; 0: no
  ramp); the baseline damper signal is the flow ratio, ``y_dam = r`` (BOPTEST: ``y_dam`` 0.3
  passes 0.3125 ``V_des`` at 50 Pa).
* C3: supply-temperature PI (``k = 0.01, Ti = 120 s``) with output ``u`` in [-1, 1]
  sequenced as BOPTEST's ``SupplyAirTemperature`` block (in this model's sign, ``u > 0``
  heating): heating valve 0 -> 1 over ``0.5 <= u <= 1``, a dead band over ``0 < u < 0.5``,
  the economiser (outdoor-air fraction from the minimum up to 1 over ``-0.5 <= u <= 0``, only
  when ``T_out < T_ret``), the cooling valve 0 -> 1 over ``-1 <= u < -0.5``; the loop restarts
  at ``u = 0.5`` (the heating end of the dead band) while the fan is off; coil pumps on with
  their coil (heating pump also whenever the fan runs below 10 degC outdoor).

Numerics: the linear thermal network is discretised exactly for each 30-s sample (ZOH of the
averaged disturbances); HVAC heat, infiltration and CO2 enter explicitly from the state at
the start of each sample; controllers and the two lags (exact over the sample: ``1 - exp(-dt /
tau)``) update at the samples.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np
from scipy.linalg import expm

from cases.boundary import BoundaryData
from cases.emulators._common import WeatherCache, calibrated_values
from cases.emulators.base import SAMPLE_S, sample_times
from cases.specs import get_spec

__all__ = [
    "INPUTS",
    "MEASUREMENTS",
    "PARAMS_PATH",
    "PRIOR_PARAMS",
    "WEATHER_MEASUREMENTS",
    "ZONES",
    "ROW",
    "MultizoneBatch",
    "MultizoneModel",
    "MultizoneParams",
    "MultizonePhysics",
    "MultizoneState",
    "chiller_cop",
    "chiller_eir",
    "load_calibrated_params",
]

CASE = "multizone_office_simple_air"
PARAMS_PATH = (Path(__file__).resolve().parents[1] / "data" / CASE / "calibration"
               / "params.json")

#: Zones in BOPTEST's KPI order and their capitalised point-name stems.
ZONES: tuple[str, ...] = ("cor", "eas", "nor", "sou", "wes")
_CAP = ("Cor", "Eas", "Nor", "Sou", "Wes")

_WEATHER_POINTS = ("ceiHei", "cloTim", "HDifHor", "HDirNor", "HGloHor", "HHorIR", "lat", "lon",
                   "nOpa", "nTot", "pAtm", "relHum", "solAlt", "solDec", "solHouAng", "solTim",
                   "solZen", "TBlaSky", "TDewPoi", "TDryBul", "TWetBul", "winDir", "winSpe")
#: The 23 weather-station measurements (name -> weather point).
WEATHER_MEASUREMENTS: dict[str, str] = {
    f"weaSta_reaWea{p[0].upper() + p[1:]}_y": p for p in _WEATHER_POINTS}

#: Non-weather measurements, in the order of a model output row.
_PHYS: tuple[str, ...] = (
    "chi_reaFloSup_y", "chi_reaPChi_y", "chi_reaPPumDis_y", "chi_reaTRet_y", "chi_reaTSup_y",
    "heaPum_reaFloSup_y", "heaPum_reaPHeaPum_y", "heaPum_reaPPumDis_y", "heaPum_reaTRet_y",
    "heaPum_reaTSup_y", "hvac_reaAhu_PFanSup_y", "hvac_reaAhu_PPumCoo_y", "hvac_reaAhu_PPumHea_y",
    "hvac_reaAhu_TCooCoiRet_y", "hvac_reaAhu_TCooCoiSup_y", "hvac_reaAhu_THeaCoiRet_y",
    "hvac_reaAhu_THeaCoiSup_y", "hvac_reaAhu_TMix_y", "hvac_reaAhu_TRet_y", "hvac_reaAhu_TSup_y",
    "hvac_reaAhu_V_flow_ret_y", "hvac_reaAhu_V_flow_sup_y", "hvac_reaAhu_dp_sup_y",
) + tuple(f"hvac_reaZon{c}_{q}" for c in _CAP for q in ("CO2Zon_y", "TSup_y", "TZon_y",
                                                         "V_flow_y"))
#: All 66 measurements in BOPTEST's ``get_measurements.json`` order (sorted).
MEASUREMENTS: tuple[str, ...] = tuple(sorted(_PHYS + tuple(WEATHER_MEASUREMENTS)))
_AHU_U = ("TSupSet", "dpSet", "yCoo", "yFan", "yHea", "yOA", "yPumCoo", "yPumHea", "yRet")
#: The 29 ``_u`` inputs (BOPTEST order), in the order of a model output row after ``_PHYS``.
INPUTS: tuple[str, ...] = (tuple(f"hvac_oveAhu_{a}_u" for a in _AHU_U)
                           + tuple(f"hvac_oveZonAct{c}_{a}_u" for c in _CAP
                                   for a in ("yDam", "yReaHea"))
                           + tuple(f"hvac_oveZonSup{c}_{a}_u" for c in _CAP
                                   for a in ("TZonCooSet", "TZonHeaSet")))
_ROW = _PHYS + INPUTS
#: Columns of a model output row: the 43 non-weather measurements, then the 29 ``_u`` inputs.
ROW: tuple[str, ...] = _ROW
_PHYSICS_WEATHER = ("TDryBul", "TDewPoi", "TBlaSky", "winSpe", "HDirNor", "HDifHor", "HGloHor",
                    "solDec", "solHouAng")

# ---------------------------------------------------------------------- geometry (docs/boptest.md §2.2)
_AREA = (984.672, 131.416, 207.58, 207.58, 131.416)
_HEIGHT = 2.74
_VOL = tuple(a * _HEIGHT for a in _AREA)
_V_DES = (4.49667, 0.90020, 0.94795, 0.94795, 0.70016)
_V_OA = (0.52311, 0.06981, 0.11028, 0.11028, 0.06981)
_Q_RH_DES = (32.6e3, 6.52e3, 6.87e3, 6.87e3, 5.07e3)
_R_MIN = tuple(max(1.5 * o / v, 0.15) for o, v in zip(_V_OA, _V_DES))
_R_HEA_MAX = 0.3
# perimeter facades: zone index, facade length (m), azimuth (rad, south 0, west +pi/2)
_FACADES = ((1, 33.27, -math.pi / 2), (2, 49.91, math.pi), (3, 49.91, 0.0), (4, 33.27, math.pi / 2))
_WWR = 0.33
_SHGC = 0.39      # ASHRAE 90.1-2004, climate 5A, non-residential vertical glazing
_H_IN = 3.0       # interior film of the exterior wall, W/m2K
_ALPHA_WALL = 0.6
_H_O = 20.0       # exterior film (convective + radiative), W/m2K
_H_R_OUT = 4.0 * 0.9 * 5.670374419e-8 * 283.0**3
_RHO = 1.2
_CP = 1006.0
_RHO_W = 995.0
_CP_W = 4184.0
_H_FG = 2.45e6
_CO2_OUT = 400.0
_CO2_GEN = 8.64e-6 / _RHO * (28.97 / 44.01) * 1e6   # ppm m3/s per person
_T_HW = 318.15
_T_CHW = 279.15
_DP_PUMP = 45e3
_ETA_PUMP = 0.49
_ETA_FAN = 0.49
_Q_HEA_AHU_MAX = 122e3 / 0.85 - sum(_Q_RH_DES)
_Q_COO_MAX = 101e3
_DT_HW = 20.0
_DT_CHW = 5.0
_COIL_FLOW_HW = 2.9 / _RHO_W
_COIL_FLOW_CHW = 4.3 / _RHO_W
CHILLER_TABLE_PATH = PARAMS_PATH.parents[1] / "chiller_york_ycal0033ee.json"


def _chiller_input_coefficients() -> tuple[float, ...]:
    """Coefficients of ``1 / COP = EIR_T(x1, x2) / COP_nom``, a biquadratic in degC, through the
    chiller's full-load table (``EIR_T = COP_nom p / -q``, normalised to 1 at the record's nominal
    point).

    Least squares over the 4 x 4 table; the table itself is such a biquadratic (largest residual
    3e-5 against ``EIR_T`` values of 0.7-1.7, the rounding of its powers to 1 W).
    """
    try:
        tab = json.loads(CHILLER_TABLE_PATH.read_text())
    except (OSError, ValueError) as exc:  # a broken installation, not user input
        raise RuntimeError(f"chiller table {CHILLER_TABLE_PATH} (vendored with the package) could not be read: {exc}") from exc
    x1, x2 = np.meshgrid(np.asarray(tab["t_chw_leaving_k"]) - 273.15,
                         np.asarray(tab["t_condenser_entering_k"]) - 273.15, indexing="ij")
    eir = tab["cop_nominal"] * np.asarray(tab["p_w"], float) / -np.asarray(tab["q_w"], float)
    basis = np.stack([np.ones_like(x1), x1, x1 * x1, x2, x2 * x2, x1 * x2], axis=-1).reshape(-1, 6)
    coef = np.linalg.lstsq(basis, eir.ravel(), rcond=None)[0]
    return tuple(float(c) / tab["cop_nominal"] for c in coef)


#: ``1 / COP`` of the chiller as ``c0 + c1 x1 + c2 x1^2 + c3 x2 + c4 x2^2 + c5 x1 x2`` in the
#: leaving chilled-water (``x1``) and condenser entering air (``x2``) temperatures, degC.
_CHI_C = _chiller_input_coefficients()


def chiller_eir(t_out_k, t_chw_k=_T_CHW):
    """Electric input per unit of cooling, ``1 / COP``, of the chiller at outdoor temperature ``t_out_k`` (K).

    BOPTEST's chiller is Buildings' ``ElectricEIR`` with the York YCAL0033EE record (air-cooled,
    101 kW, ``COP_nom`` 3.1): ``P = Q EIR_T(T_chw, T_con) / COP_nom`` when the part-load curve is
    proportional, as the record's table shows, so ``1 / COP = EIR_T / COP_nom``. ``T_chw`` is the
    leaving chilled-water temperature ``t_chw_k`` (the emulator's: its 6 degC set point) and
    ``T_con`` the condenser entering air, ``t_out_k``; ``EIR_T`` is the biquadratic fitted to the
    vendored table (``cases/data/multizone_office_simple_air/chiller_york_ycal0033ee.json``), not
    clipped, like ElectricEIR. Works on floats and numpy arrays.

    >>> round(1.0 / chiller_eir(306.3), 2)   # 33.15 degC outdoor (the table: 3.06 / 3.17 at 4.4 / 6.3 degC)
    3.15
    """
    c = _CHI_C
    x1 = t_chw_k - 273.15
    x2 = t_out_k - 273.15
    return c[0] + x1 * (c[1] + x1 * c[2]) + x2 * (c[3] + x2 * c[4] + x1 * c[5])


def chiller_cop(t_out_k, t_chw_k=_T_CHW):
    """Chiller COP at outdoor temperature ``t_out_k`` (K): ``1 / chiller_eir(t_out_k, t_chw_k)``.

    >>> [round(float(chiller_cop(273.15 + t)), 2) for t in (15.0, 24.0, 35.0)]
    [5.61, 4.16, 2.99]
    """
    return 1.0 / chiller_eir(t_out_k, t_chw_k)


# baseline controller
_PI_K = 0.1
_PI_TI = 120.0
_PI_NI = 0.9
_C3_K = 0.01
_C3_TI = 120.0
# C3 signal split of BOPTEST's ``SupplyAirTemperature`` block (ASHRAE 2006 VAV 2A2-21232), in
# this model's sign (u > 0: heating): heating valve 0 -> 1 over u in [0.5, 1], a dead band over
# [0, 0.5], economiser (outdoor-air fraction from the minimum to 1) over [-0.5, 0], cooling valve
# 0 -> 1 over [-1, -0.5]; the PI restarts at u = 0.5 (the heating end of the dead band) when
# the fan starts
_C3_HEA0 = 0.5
_C3_ECO = 0.5
_C3_COO0 = -0.5
_C3_I_RESET = _C3_HEA0 / _C3_K
#: dead band of the mode selector's room-temperature transitions (``delTRooOnOff``, K)
_DT_ROO_ON_OFF = 1.0
_OCC = 0
_OFF = 1
_SETBACK = 2
_SETUP = 3
_WARMUP = 4
_PRECOOL = 5
_MODE_NAMES = ("occupied", "off", "setback", "setup", "warmup", "precool")

#: Prior parameter values (docs/boptest.md §2.2 where stated, engineering estimates otherwise).
PRIOR_PARAMS: dict[str, float] = {
    "air_capacity_factor": 5.0,
    "mass_capacity_j_m2k": 1.5e5,
    "h_mass_w_m2k": 5.0,
    "u_wall_w_m2k": 0.7,
    "u_window_w_m2k": 3.24,
    "shgc_factor": 1.0,
    "solar_to_air_fraction": 0.2,
    "infiltration_ach_per_h": 0.2,
    "interzone_w_k": 500.0,
    "reheat_gain": 1.7,
    "dp_nominal_pa": 46.2,
    "fan_dp0_pa": 1196.0,
    "fan_k_s_pa_s2_m6": 31.6,
    "ahu_k_pa_s2_m6": 19.0,
    "oa_damper_gain": 0.645,
    "hp_evaporator_approach_k": 1.5,
    "pump_heating_coil_w": 29.4,
    "pump_cooling_coil_w": 43.6,
    "coil_time_constant_s": 540.0,
    "reheat_time_constant_s": 420.0,
    "reheat_valve_start": 0.0,
    "chiller_capacity_w": 101e3,
    "heating_flow_hysteresis_k": 0.0,
    "duct_pressure_reset_gain_pa_s": 0.39,
    "box_control_dp_pa": 50.0,
    "box_overflow_per_pa": 5.2e-4,
    "reheat_valve_quick_fraction": 0.0,
    "reheat_valve_quick_signal": 0.0033,
}


_CAL = calibrated_values(PARAMS_PATH, PRIOR_PARAMS)


@dataclass(frozen=True)
class MultizoneParams:
    """Physical parameters; defaults are the calibrated values of
    ``cases/data/multizone_office_simple_air/calibration/params.json`` (:data:`PRIOR_PARAMS`
    are the priors).

    Attributes
    ----------
    air_capacity_factor : float
        Zone air-node capacity / air capacity (furnishings, light surfaces).
    mass_capacity_j_m2k : float
        Internal-mass capacity per floor area, J/m2K.
    h_mass_w_m2k : float
        Air to internal-mass conductance per floor area, W/m2K.
    u_wall_w_m2k : float
        Exterior-wall node to sol-air conductance per opaque area, W/m2K.
    u_window_w_m2k : float
        Window U value, W/m2K.
    shgc_factor : float
        Multiplier on the solar heat gain coefficient 0.39.
    solar_to_air_fraction : float
        Share of transmitted solar given directly to the air node.
    infiltration_ach_per_h : float
        Perimeter infiltration at 4 m/s wind, air changes per hour.
    interzone_w_k : float
        Conductance (air exchange) between each perimeter zone and the core, W/K.
    reheat_gain : float
        Reheat capacity at full valve / design reheat load.
    dp_nominal_pa : float
        Duct pressure at which a fully open damper passes the design flow, Pa.
    fan_dp0_pa : float
        Fan pressure at full speed and zero flow, Pa.
    fan_k_s_pa_s2_m6 : float
        Quadratic flow term of the fan/system curve, Pa s2/m6.
    ahu_k_pa_s2_m6 : float
        AHU internal pressure loss coefficient (fan power), Pa s2/m6.
    oa_damper_gain : float
        Outdoor vs return damper authority ``g`` in ``f_oa = g y_oa / (g y_oa + y_ret)``.
    hp_evaporator_approach_k : float
        Heat-pump evaporator temperature below outdoor air, K.
    pump_heating_coil_w, pump_cooling_coil_w : float
        AHU coil pump powers at full signal, W.
    coil_time_constant_s : float
        Time constant (s) of the AHU coil section: the supply air follows the static coil
        outlet temperature through a first-order lag (coil metal, water and duct heat storage);
        0 gives the static coil.
    reheat_time_constant_s : float
        Time constant (s) of the terminal reheat (valve, coil and discharge duct): the reheat
        heat follows the valve signal through a first-order lag; 0 gives a static reheat coil.
    reheat_valve_start : float
        Heating-loop output (0-1) at which the reheat valve starts to open (valve
        ``(y_h - s) / (1 - s)``); below it the heating loop only raises the airflow to the
        heating maximum.
    chiller_capacity_w : float
        Limit of the chiller load (cooling coil sensible + latent), W (BOPTEST: 101 kW
        nominal); 0: no limit.
    heating_flow_hysteresis_k : float
        Width (K) of the hysteresis that holds a zone box at the heating airflow (0.3 of
        design): on when the zone falls below its heating set point, off only once it is
        this much above it (BOPTEST's Buildings ``RoomVAV``: ``dTHys`` = 0.5 K, seen in the
        reference series); 0 (default): the box is at the heating airflow only while the heating
        loop output is positive (the earlier simplification; with the present envelope and
        reheat calibration 0.5 K overheats the shoulder season, see the calibration report).
    duct_pressure_reset_gain_pa_s : float
        Rate (Pa/s per unit of damper error) of the dynamic C2 duct-pressure reset: the set
        point starts at 410 Pa when the fan starts after at least 30 min off and moves by ``-g (0.9 - y_max)`` per
        second (``y_max`` the most open damper signal) within [50, 410] Pa, never below the
        static reset (BOPTEST's ``results_initialize_initial``: 410 -> 50 Pa in ~25 min after
        the 05:31 fan start with the dampers at 0.3); 0: the static reset alone.
    box_control_dp_pa : float
        Duct pressure (Pa) above which the VAV boxes hold their flow (pressure-independent
        boxes): ``V_z = V_des (y sqrt(dp_c / dp_n) + c min(y / r_min, 1) (dp - dp_c))`` for
        ``dp > dp_c``; 0: the
        pressure-dependent law ``V_des y sqrt(dp / dp_n)`` at every pressure.
    box_overflow_per_pa : float
        ``c`` above: flow in excess of the set point per Pa above ``box_control_dp_pa``, as a
        fraction of the design flow (BOPTEST's boxes at 360 Pa pass 1.58 x the 0.3 set point,
        at 50 Pa 1.04 x: 5.2e-4 /Pa).
    reheat_valve_quick_fraction : float
        ``b`` of the reheat valve/coil characteristic ``f(y) = (1 - b) y + b (1 - exp(-y /
        y_q))`` (reheat heat ``k_rh Q_rh,des f(y)``): the share of the reheat capacity that the
        first few percent of valve travel give (BOPTEST's ``results_set_scenario`` and
        ``results_initialize_*``: 0.16 ``Q_rh,des`` at a valve signal of 0.005-0.01, 0.23 at
        0.02-0.05, then linear); 0: a linear valve.
    reheat_valve_quick_signal : float
        ``y_q`` above: the valve signal (> 0) over which the quick part opens.
    """

    air_capacity_factor: float = _CAL["air_capacity_factor"]
    mass_capacity_j_m2k: float = _CAL["mass_capacity_j_m2k"]
    h_mass_w_m2k: float = _CAL["h_mass_w_m2k"]
    u_wall_w_m2k: float = _CAL["u_wall_w_m2k"]
    u_window_w_m2k: float = _CAL["u_window_w_m2k"]
    shgc_factor: float = _CAL["shgc_factor"]
    solar_to_air_fraction: float = _CAL["solar_to_air_fraction"]
    infiltration_ach_per_h: float = _CAL["infiltration_ach_per_h"]
    interzone_w_k: float = _CAL["interzone_w_k"]
    reheat_gain: float = _CAL["reheat_gain"]
    dp_nominal_pa: float = _CAL["dp_nominal_pa"]
    fan_dp0_pa: float = _CAL["fan_dp0_pa"]
    fan_k_s_pa_s2_m6: float = _CAL["fan_k_s_pa_s2_m6"]
    ahu_k_pa_s2_m6: float = _CAL["ahu_k_pa_s2_m6"]
    oa_damper_gain: float = _CAL["oa_damper_gain"]
    hp_evaporator_approach_k: float = _CAL["hp_evaporator_approach_k"]
    pump_heating_coil_w: float = _CAL["pump_heating_coil_w"]
    pump_cooling_coil_w: float = _CAL["pump_cooling_coil_w"]
    coil_time_constant_s: float = _CAL["coil_time_constant_s"]
    reheat_time_constant_s: float = _CAL["reheat_time_constant_s"]
    reheat_valve_start: float = _CAL["reheat_valve_start"]
    chiller_capacity_w: float = _CAL["chiller_capacity_w"]
    heating_flow_hysteresis_k: float = _CAL["heating_flow_hysteresis_k"]
    duct_pressure_reset_gain_pa_s: float = _CAL["duct_pressure_reset_gain_pa_s"]
    box_control_dp_pa: float = _CAL["box_control_dp_pa"]
    box_overflow_per_pa: float = _CAL["box_overflow_per_pa"]
    reheat_valve_quick_fraction: float = _CAL["reheat_valve_quick_fraction"]
    reheat_valve_quick_signal: float = _CAL["reheat_valve_quick_signal"]

    def __post_init__(self) -> None:
        for name in ("coil_time_constant_s", "reheat_time_constant_s", "chiller_capacity_w"):
            v = getattr(self, name)
            if not v >= 0.0:
                raise ValueError(f"{name}: expected a number >= 0 (0: off), received {v!r}")
        if not 0.0 <= self.reheat_valve_start < 1.0:
            raise ValueError(f"reheat_valve_start: expected a heating-loop output in [0, 1), received {self.reheat_valve_start!r}")
        # field, admitted range [low, high] ((low, high] for the valve signal), what the message says
        for name, low, high, what in (
                ("heating_flow_hysteresis_k", 0.0, 5.0, "a temperature difference in [0, 5] K"),
                ("duct_pressure_reset_gain_pa_s", 0.0, 100.0, "a rate in [0, 100] Pa/s (0: static reset)"),
                ("box_control_dp_pa", 0.0, 410.0, "a duct pressure in [0, 410] Pa (0: pressure-dependent boxes)"),
                ("box_overflow_per_pa", 0.0, 0.01, "a flow fraction per Pa in [0, 0.01]"),
                ("reheat_valve_quick_fraction", 0.0, 1.0, "a share of the reheat capacity in [0, 1] (0: linear valve)"),
                ("reheat_valve_quick_signal", 0.0, 1.0, "a valve signal in (0, 1]")):
            v = getattr(self, name)
            open_low = name == "reheat_valve_quick_signal"
            if not ((v > low if open_low else v >= low) and v <= high):
                raise ValueError(f"{name}: expected {what}, received {v!r}")

    def to_dict(self) -> dict[str, float]:
        """Parameters as a plain ``dict``."""
        return {k: float(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, values: Mapping[str, float]) -> MultizoneParams:
        """Build from a mapping (unknown keys raise ``ValueError``)."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            removed = {"chiller_cop_ratio_max": "the chiller COP is the York YCAL0033EE curve (chiller_cop), "
                                                "which has no parameter"}
            why = "".join(f"; {k}: {removed[k]}" for k in unknown if k in removed)
            raise ValueError(f"unknown MultizoneParams fields: {unknown}; expected some of {sorted(names)}{why}")
        return replace(cls(), **{k: float(v) for k, v in values.items()})


def load_calibrated_params(path: Path = PARAMS_PATH) -> MultizoneParams:
    """Calibrated parameters read from ``params.json`` (the priors where the file lacks one)."""
    return MultizoneParams.from_dict(calibrated_values(path, PRIOR_PARAMS))


@dataclass
class MultizoneState:
    """Mutable simulation state: thermal vector, CO2, humidity and controller memory.

    One building holds floats (``x``: ``(14,)``); a batch of ``B`` buildings
    (:class:`MultizoneBatch`) holds ``(B,)`` arrays in the same fields (``x``: ``(B, 14)``);
    the per-zone fields are lists of 5 such values.
    """

    time_s: float
    x: np.ndarray
    co2: list
    w_sup: float = 0.006
    i_coo: list = field(default_factory=lambda: [0.0] * 5)
    i_hea: list = field(default_factory=lambda: [0.0] * 5)
    mode: int = _OFF
    mode_since_s: float = 0.0
    i_sup: float = _C3_I_RESET
    t_sup: float = 293.15
    warmup_done_day: float = -1
    dt_coil: float = 0.0
    y_rh_act: list = field(default_factory=lambda: [0.0] * 5)
    hea_flow: list = field(default_factory=lambda: [0.0] * 5)
    dp_reset: float = 410.0

    def copy(self) -> MultizoneState:
        """Deep copy."""
        c = _copy_value
        return MultizoneState(c(self.time_s), self.x.copy(), [c(v) for v in self.co2],
                              c(self.w_sup), [c(v) for v in self.i_coo],
                              [c(v) for v in self.i_hea], c(self.mode), c(self.mode_since_s),
                              c(self.i_sup), c(self.t_sup), c(self.warmup_done_day),
                              c(self.dt_coil), [c(v) for v in self.y_rh_act],
                              [c(v) for v in self.hea_flow], c(self.dp_reset))


def _copy_value(v):  # noqa: ANN001, ANN202 - float or array
    return v.copy() if isinstance(v, np.ndarray) else v


def _cos_incidence(dec: np.ndarray, hour_angle: np.ndarray, lat: float,
                   azimuth: float) -> np.ndarray:
    """Cosine of the beam incidence on a vertical surface of azimuth ``azimuth`` (clipped at 0)."""
    sd, cd = np.sin(dec), np.cos(dec)
    sl, cl = math.sin(lat), math.cos(lat)
    ca, sa = math.cos(azimuth), math.sin(azimuth)
    c = -sd * cl * ca + cd * sl * ca * np.cos(hour_angle) + cd * sa * np.sin(hour_angle)
    return np.maximum(c, 0.0)


def _cos_zenith(dec: np.ndarray, hour_angle: np.ndarray, lat: float) -> np.ndarray:
    return math.sin(lat) * np.sin(dec) + math.cos(lat) * np.cos(dec) * np.cos(hour_angle)


def _humidity_ratio(t_dew_k: np.ndarray | float) -> np.ndarray:
    """Humidity ratio (kg/kg) at the dew point ``t_dew_k`` and 101325 Pa (Magnus formula)."""
    tc = np.asarray(t_dew_k, dtype=float) - 273.15
    p_v = 611.2 * np.exp(17.62 * tc / (243.12 + tc))
    return 0.622 * p_v / (101325.0 - p_v)


# ------------------------------------------------------------------ element-wise operations
# The controller/HVAC equations are written once (MultizoneModel._evaluate) against one of two
# operation sets: Python floats (one building) or numpy arrays with a leading batch dimension
# (MultizoneBatch). Both give the same IEEE results element by element; a "where" evaluates both
# branches, so a division whose result a guard discards must not raise on floats (``div``).
class _FloatOps:
    """Operations on Python floats and bools (one building)."""

    batched = False

    @staticmethod
    def where(c, a, b):  # noqa: ANN001, ANN205
        return a if c else b

    @staticmethod
    def clip(v, lo, hi):  # noqa: ANN001, ANN205
        return lo if v < lo else (hi if v > hi else v)

    @staticmethod
    def minimum(v, hi):  # noqa: ANN001, ANN205
        return hi if v > hi else v

    @staticmethod
    def maximum(v, lo):  # noqa: ANN001, ANN205
        return lo if v < lo else v

    @staticmethod
    def max5(vals):  # noqa: ANN001, ANN205
        return max(vals)

    @staticmethod
    def min5(vals):  # noqa: ANN001, ANN205
        return min(vals)

    @staticmethod
    def div(a, b):  # noqa: ANN001, ANN205
        return a / b if b != 0.0 else 0.0

    sqrt = staticmethod(math.sqrt)
    exp = staticmethod(math.exp)

    @staticmethod
    def sqrt_pos(v):  # noqa: ANN001, ANN205
        return math.sqrt(v) if v > 0.0 else 0.0

    @staticmethod
    def pow2(v):  # noqa: ANN001, ANN205
        return v * v

    @staticmethod
    def take(table, i):  # noqa: ANN001, ANN205
        return table[i]


class _ArrayOps:
    """The same operations on ``(B,)`` numpy arrays (evaluated under ``np.errstate``)."""

    batched = True
    where = staticmethod(np.where)

    @staticmethod
    def clip(v, lo, hi):  # noqa: ANN001, ANN205
        return np.minimum(np.maximum(v, lo), hi)

    minimum = staticmethod(np.minimum)
    maximum = staticmethod(np.maximum)

    @staticmethod
    def max5(vals):  # noqa: ANN001, ANN205
        return functools.reduce(np.maximum, vals)

    @staticmethod
    def min5(vals):  # noqa: ANN001, ANN205
        return functools.reduce(np.minimum, vals)

    @staticmethod
    def div(a, b):  # noqa: ANN001, ANN205
        return a / b

    sqrt = staticmethod(np.sqrt)

    @staticmethod
    def exp(v):  # noqa: ANN001, ANN205
        # libm's exp per element, as for floats: numpy's SIMD exp may differ from it in the last bit
        return np.fromiter(map(math.exp, v.ravel().tolist()), float, v.size).reshape(v.shape)

    @staticmethod
    def sqrt_pos(v):  # noqa: ANN001, ANN205
        return np.where(v > 0.0, np.sqrt(v), 0.0)

    @staticmethod
    def pow2(v):  # noqa: ANN001, ANN205
        return v * v

    @staticmethod
    def take(table, i):  # noqa: ANN001, ANN205
        return np.asarray(table)[i]


# point names, built once
_KEY_HEA = tuple(f"hvac_oveZonSup{c}_TZonHeaSet_u" for c in _CAP)
_KEY_COO = tuple(f"hvac_oveZonSup{c}_TZonCooSet_u" for c in _CAP)
_KEY_DAM = tuple(f"hvac_oveZonAct{c}_yDam_u" for c in _CAP)
_KEY_RH = tuple(f"hvac_oveZonAct{c}_yReaHea_u" for c in _CAP)
_LAT_POINTS = tuple(f"InternalGainsLat[{zn}]" for zn in ZONES)
# mode tables (index: _OCC, _OFF, _SETBACK, _SETUP, _WARMUP, _PRECOOL)
_HEA_BY_MODE = (293.15, 285.15, 285.15, 285.15, 293.15, 285.15)
_COO_BY_MODE = (297.15, 303.15, 303.15, 303.15, 303.15, 297.15)
_TSUP_BY_MODE = (285.15, 285.15, 308.15, 308.15, 308.15, 285.15)
_ECON_BY_MODE = (True, False, False, True, False, True)
_REHEAT_BY_MODE = (True, True, False, False, False, True)
_RHO_CP_VOL = tuple(_RHO * _CP * v for v in _VOL)


def _pi(ops, e, i, dt, decay, commit):  # noqa: ANN001, ANN202
    """LimPID-like PI: output ``clamp(k (e + I), 0, 1)``, integrator after ``dt`` when
    ``commit`` (anti-windup factor ``decay = exp(-dt / (Ni Ti))``)."""
    v = _PI_K * (e + i)
    y = ops.clip(v, 0.0, 1.0)
    if commit:
        i_star = e * (_PI_NI - 1.0) + y / _PI_K
        i = ops.where(y == v, i + dt / _PI_TI * e, i_star + (i - i_star) * decay)
    return y, i


def _co2_next(co2, vz, c_sup, dt, vinf, v_iz, occ):  # noqa: ANN001, ANN202
    """Zone CO2 (ppm) one explicit step ``dt`` later (``occ``: generation, ppm m3/s)."""
    c0 = co2[0]
    new = [0.0] * 5
    ex0 = 0.0
    for z in range(1, 5):
        cz = co2[z]
        ex0 += v_iz * (cz - c0)
        new[z] = cz + dt / _VOL[z] * (vz[z] * (c_sup - cz) + vinf * _VOL[z] * (_CO2_OUT - cz)
                                      + v_iz * (c0 - cz) + occ[z])
    new[0] = c0 + dt / _VOL[0] * (vz[0] * (c_sup - c0) + ex0 + occ[0])
    return new


class MultizoneModel:
    """Time-stepping model of ``multizone_office_simple_air`` (equations: module docstring).

    Parameters
    ----------
    params : MultizoneParams, optional
        Physical parameters; the calibrated ones by default.
    latitude_rad : float
        Site latitude (Chicago O'Hare 41.98 deg).
    """

    N_STATE = 14

    def __init__(self, params: MultizoneParams | None = None,
                 latitude_rad: float = math.radians(41.98)) -> None:
        self.params = load_calibrated_params() if params is None else params
        self.latitude_rad = float(latitude_rad)
        self._build()
        self._disc_cache: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    # ------------------------------------------------------------------ linear network
    def _build(self) -> None:
        p = self.params
        n = self.N_STATE
        cap = np.zeros(n)
        g = np.zeros((n, n))
        # inputs: T_out, T_sa (4 facades), Q_con (5), Q_rad (5), Q_sol (4 facades), Q_hvac (5)
        self.n_dist = 19
        b = np.zeros((n, self.n_dist + 5))

        def link(i: int, j: int, h: float) -> None:
            g[i, i] -= h
            g[j, j] -= h
            g[i, j] += h
            g[j, i] += h

        for z in range(5):
            cap[z] = p.air_capacity_factor * _RHO * _CP * _VOL[z]
            cap[5 + z] = p.mass_capacity_j_m2k * _AREA[z]
            link(z, 5 + z, p.h_mass_w_m2k * _AREA[z])
            b[z, 5 + z] = 1.0           # convective gains
            b[5 + z, 10 + z] = 1.0      # radiant gains
            b[z, 19 + z] = 1.0          # HVAC heat
        for f, (z, length, _az) in enumerate(_FACADES):
            a_gross = length * _HEIGHT
            a_win = _WWR * a_gross
            a_op = a_gross - a_win
            w = 10 + f
            cap[w] = 2.0e4 * a_op  # light steel-framed wall (per opaque area)
            link(z, w, _H_IN * a_op)
            g[w, w] -= p.u_wall_w_m2k * a_op
            b[w, 1 + f] = p.u_wall_w_m2k * a_op
            g[z, z] -= p.u_window_w_m2k * a_win
            b[z, 0] += p.u_window_w_m2k * a_win
            b[z, 15 + f] = p.solar_to_air_fraction
            b[5 + z, 15 + f] = 1.0 - p.solar_to_air_fraction
            link(0, z, p.interzone_w_k)
        self._a = g / cap[:, None]
        self._b = b / cap[:, None]
        self._a_win = tuple(_WWR * length * _HEIGHT for _, length, _ in _FACADES)

    def _discrete(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact ZOH discretisation over ``dt``: (Phi, Gamma_dist, Gamma_hvac)."""
        key = round(float(dt), 9)
        hit = self._disc_cache.get(key)
        if hit is not None:
            return hit
        if len(self._disc_cache) > 256:
            self._disc_cache.clear()
        n, m = self._b.shape
        aug = np.zeros((n + m, n + m))
        aug[:n, :n] = self._a * dt
        aug[:n, n:] = self._b * dt
        e = expm(aug)
        out = (e[:n, :n].copy(), e[:n, n:n + self.n_dist].copy(), e[:n, n + self.n_dist:].copy())
        self._disc_cache[key] = out
        return out

    # ------------------------------------------------------------------ disturbances
    def disturbances(self, times_s: np.ndarray, weather: Mapping[str, np.ndarray],
                     gains: Mapping[str, np.ndarray]) -> np.ndarray:
        """Disturbances ``times_s.shape + (19,)`` of the linear network."""
        t_out = weather["TDryBul"]
        t_sky = weather["TBlaSky"]
        dni = weather["HDirNor"]
        dif = weather["HDifHor"]
        ghi = weather["HGloHor"]
        dec, hou = weather["solDec"], weather["solHouAng"]
        p = self.params
        out = np.empty(np.shape(times_s) + (self.n_dist,))
        out[..., 0] = t_out
        sky_term = 0.9 * 0.5 * _H_R_OUT * (t_out - t_sky)
        for f, (z, _length, az) in enumerate(_FACADES):
            cos_t = _cos_incidence(dec, hou, self.latitude_rad, az)
            beam = dni * cos_t
            diffuse = 0.5 * dif + 0.5 * 0.2 * ghi
            i_tot = beam + diffuse
            out[..., 1 + f] = t_out + (_ALPHA_WALL * i_tot - sky_term) / _H_O
            k_iam = np.where(cos_t > 0.05, 1.0 - 0.1 * (1.0 / np.maximum(cos_t, 0.05) - 1.0), 0.0)
            out[..., 15 + f] = (p.shgc_factor * _SHGC * self._a_win[f]
                              * (beam * np.maximum(k_iam, 0.0) + 0.9 * diffuse))
        for z, zn in enumerate(ZONES):
            out[..., 5 + z] = gains[f"InternalGainsCon[{zn}]"]
            out[..., 10 + z] = gains[f"InternalGainsRad[{zn}]"]
        return out

    # ------------------------------------------------------------------ state
    def initial_state(self, time_s: float) -> MultizoneState:
        """All temperatures 293.15 K, CO2 400 ppm, controllers at rest (docs/boptest.md §2.2)."""
        return MultizoneState(float(time_s), np.full(self.N_STATE, 293.15), [_CO2_OUT] * 5,
                              mode=_OFF, mode_since_s=float(time_s) - 3600.0)

    # ------------------------------------------------------------------ controller + HVAC
    def _evaluate(self, ops, st: MultizoneState, t, t_out, w_out, wind, lat_gain,  # noqa: ANN001
                  ov: Mapping[str, float], dt, decays, commit: bool):  # noqa: ANN001, ANN202
        """Baseline control and HVAC at the state ``st`` at time ``t``.

        ``ops`` is :class:`_FloatOps` (one building: floats) or :class:`_ArrayOps` (a batch:
        ``(B,)`` arrays in every argument and state field). Returns the output row (a tuple of
        the 72 values of :data:`ROW`), the zone heat inputs ``Q_hvac + Q_inf`` (W), the zone
        supply flows (m3/s) and the supply CO2 (ppm); updates the controller memory of ``st``
        over ``dt`` (> 0; ``decays``: the anti-windup factors of the zone and supply loops)
        when ``commit``.
        """
        W = ops.where
        div = ops.div
        p = self.params
        x = st.x
        if ops.batched:
            ta = [x[:, 0], x[:, 1], x[:, 2], x[:, 3], x[:, 4]]
        else:
            ta = [float(x[0]), float(x[1]), float(x[2]), float(x[3]), float(x[4])]
        # ---- operating mode
        tod = t % 86400.0
        occupied = (21600.0 <= tod) & (tod < 68400.0)
        t_min = ops.min5(ta)
        t_max = ops.max5(ta)
        t_mean = (ta[0] + ta[1] + ta[2] + ta[3] + ta[4]) / 5.0
        mode = st.mode
        mode0 = mode
        held = t - st.mode_since_s
        day = t // 86400.0
        window = (19800.0 <= tod) & (tod < 21600.0)
        new = W(t_max > 303.15, _SETUP, _OFF)
        new = W(t_min < 285.15, _SETBACK, new)
        new = W((mode == _SETUP) & ((t_max > 302.15) | (held < 1800.0)), _SETUP, new)
        new = W((mode == _SETBACK) & ((t_min < 286.15) | (held < 1800.0)), _SETBACK, new)
        new = W(window & (t_out < 286.15) & (t_mean > 297.15), _PRECOOL, new)
        new = W(window & (st.warmup_done_day != day) & (t_mean < 293.15), _WARMUP, new)
        # BOPTEST's mode selector (Buildings ``VAVReheat.Controls.ModeSelector``): a warm-up
        # runs until the coldest zone is within delTRooOnOff / 2 = 0.5 K of the 20 degC
        # occupied heating set point (transition ``t3``) and then goes straight to the
        # occupied mode, which it leaves only after the occupied period (``t4``): the fan and
        # the C3 loop run on from the warm-up into 06:00
        new = W(window & (mode == _WARMUP), W(t_min + _DT_ROO_ON_OFF / 2.0 > 293.15, _OCC,
                                              _WARMUP), new)
        new = W(window & (mode == _OCC), _OCC, new)
        new = W(occupied, _OCC, new)
        if commit:
            st.warmup_done_day = W((mode == _WARMUP) & (new != _WARMUP), day,
                                   st.warmup_done_day)
            st.mode_since_s = W(new != mode, t, st.mode_since_s)
            st.mode = new
        mode = new
        hea_s = ops.take(_HEA_BY_MODE, mode)
        coo_s = ops.take(_COO_BY_MODE, mode)
        fan_sched = mode != _OFF
        tsup_set_s = ops.take(_TSUP_BY_MODE, mode)
        econ_mode = ops.take(_ECON_BY_MODE, mode)
        reheat_mode = ops.take(_REHEAT_BY_MODE, mode)
        # ---- C1: zone loops
        ov_get = ov.get
        y_dam = [0.0] * 5
        y_rh = [0.0] * 5
        r_set = [0.0] * 5
        t_hea = [0.0] * 5
        t_coo = [0.0] * 5
        i_coo = st.i_coo
        i_hea = st.i_hea
        dec = decays[0] if commit else None
        y_v0 = p.reheat_valve_start
        hys = -p.heating_flow_hysteresis_k
        hea_flow = st.hea_flow
        for z in range(5):
            th = ov_get(_KEY_HEA[z], hea_s)
            tc = ov_get(_KEY_COO[z], coo_s)
            t_hea[z] = th
            t_coo[z] = tc
            yc, ic = _pi(ops, ta[z] - tc, i_coo[z], dt, dec, commit)
            yh, ih = _pi(ops, th - ta[z], i_hea[z], dt, dec, commit)
            if commit:
                i_coo[z] = ic
                i_hea[z] = ih
            rm = _R_MIN[z]
            if hys < 0.0:
                # heating airflow flag: hysteresis on T_set,hea - T (on above 0, off below
                # -dT_hys); airflow from the minimum (or the heating airflow) up to 1 with y_c
                e_h = th - ta[z]
                hf = W(e_h > 0.0, 1.0, W(e_h < hys, 0.0, hea_flow[z]))
                if commit:
                    hea_flow[z] = hf
                rb = W(hf > 0.5, _R_HEA_MAX, rm)
                r_set[z] = rb + (1.0 - rb) * yc
            else:
                # heating airflow while the heating loop output is positive
                r = rm + (1.0 - rm) * yc
                r_set[z] = W((yh > 0.0) & (r < _R_HEA_MAX), _R_HEA_MAX, r)
            # reheat only in the occupied / pre-cool modes (BOPTEST's warm-up and setback heat
            # with the 35 degC AHU supply alone: yReaHea stays 0 in results_initialize_initial)
            y_rh[z] = W(reheat_mode, ops.maximum((yh - y_v0) / (1.0 - y_v0), 0.0), 0.0)
        # ---- C2: duct pressure reset and damper positions
        dp_n = p.dp_nominal_pa
        dp_set_b = ops.clip(dp_n * ops.pow2(ops.max5(r_set) / 0.9), 50.0, 410.0)
        for z in range(5):
            y_dam[z] = ov_get(_KEY_DAM[z], ops.minimum(r_set[z], 1.0))
            y_rh[z] = ov_get(_KEY_RH[z], y_rh[z])
        g_rst = p.duct_pressure_reset_gain_pa_s
        if g_rst > 0.0:
            # dynamic reset: from 410 Pa at each fan start, -g (0.9 - y_max) Pa/s, never below
            # the static reset
            # the reset restarts only when the fan starts after at least 30 min off; through a
            # shorter stop the reset goes on as if it ran
            dp_rst = W((mode0 == _OFF) & (held >= 1800.0), 410.0, st.dp_reset)
            dp_set_b = ops.maximum(dp_set_b, W(fan_sched, dp_rst, 410.0))
            if commit:
                st.dp_reset = ops.clip(dp_rst - g_rst * (0.9 - ops.max5(y_dam)) * dt, 50.0, 410.0)
        dp_set = ov_get("hvac_oveAhu_dpSet_u", dp_set_b)
        vd = [_V_DES[z] * y_dam[z] for z in range(5)]
        s_coef = (vd[0] + vd[1] + vd[2] + vd[3] + vd[4]) / math.sqrt(dp_n)
        ks = p.fan_k_s_pa_s2_m6
        dp0 = p.fan_dp0_pa
        dp_c = p.box_control_dp_pa
        if dp_c > 0.0:
            # pressure-independent boxes above dp_c: total flow a + l dp there
            # (the excess of each box in proportion to its damper signal below its minimum
            # flow ratio: a closed damper passes nothing)
            w_ov = [_V_DES[z] * ops.minimum(y_dam[z] / _R_MIN[z], 1.0) for z in range(5)]
            l_ov = p.box_overflow_per_pa * (w_ov[0] + w_ov[1] + w_ov[2] + w_ov[3] + w_ov[4])
            a_ov = s_coef * math.sqrt(dp_c) - l_ov * dp_c

        def dp_of_fan(y):  # noqa: ANN001, ANN202 - duct pressure at fan speed y
            yy = y * y * dp0
            dp_d = yy / (1.0 + ks * s_coef * s_coef)
            if dp_c <= 0.0:
                return dp_d
            # dp + ks (a + l dp)^2 = y^2 dp0 (root > dp_c exactly when dp_d > dp_c)
            c_q = yy - ks * a_ov * a_ov
            b_q = 1.0 + 2.0 * ks * a_ov * l_ov
            dp_i = 2.0 * c_q / (b_q + ops.sqrt_pos(b_q * b_q + 4.0 * ks * l_ov * l_ov * c_q))
            return W(dp_d > dp_c, dp_i, dp_d)

        fan_ov = ov_get("hvac_oveAhu_yFan_u")
        if fan_ov is not None:
            y_fan = fan_ov
            dp = dp_of_fan(y_fan)
            fan_on = True
        else:
            v_b = s_coef * ops.sqrt(dp_set)
            if dp_c > 0.0:
                v_b = W(dp_set > dp_c, a_ov + l_ov * dp_set, v_b)
            y_b = ops.sqrt((dp_set + ks * v_b * v_b) / dp0)
            out = (y_b < 0.1) | (y_b > 1.0)
            y_c = W(y_b < 0.1, 0.1, 1.0)
            y_fan = W(fan_sched, W(out, y_c, y_b), 0.0)
            dp = W(fan_sched, W(out, dp_of_fan(y_c), dp_set), 0.0)
            fan_on = fan_sched
        if dp_c > 0.0:
            sq = ops.sqrt_pos(ops.minimum(dp, dp_c) / dp_n)
            ex = p.box_overflow_per_pa * ops.maximum(dp - dp_c, 0.0)
            vz = [vd[z] * sq + w_ov[z] * ex for z in range(5)]
        else:
            sq = ops.sqrt_pos(dp / dp_n)
            vz = [vd[z] * sq for z in range(5)]
        v_tot = vz[0] + vz[1] + vz[2] + vz[3] + vz[4]
        m_tot = _RHO * v_tot
        flow = v_tot > 1e-9
        co2 = st.co2
        t_ret = W(flow, div(vz[0] * ta[0] + vz[1] * ta[1] + vz[2] * ta[2] + vz[3] * ta[3]
                            + vz[4] * ta[4], v_tot), t_mean)
        c_ret = W(flow, div(vz[0] * co2[0] + vz[1] * co2[1] + vz[2] * co2[2] + vz[3] * co2[3]
                            + vz[4] * co2[4], v_tot),
                  (co2[0] + co2[1] + co2[2] + co2[3] + co2[4]) / 5.0)
        # ---- C3: supply temperature, economiser, coils
        tsup_set = ov_get("hvac_oveAhu_TSupSet_u", tsup_set_s)
        g_oa = p.oa_damper_gain
        f_fan = ops.clip(y_fan, 0.44, 1.0)
        y_oa_min = W(fan_on & (mode == _OCC), 0.47 + (0.32 - 0.47) * (f_fan - 0.44) / 0.56, 0.0)
        # PI on the supply temperature (k 0.01, Ti 120 s; error from the previous sample),
        # output u in [-1, 1] split as _C3_HEA0 / _C3_ECO / _C3_COO0 (dead band 0 < u < 0.5).
        mflow = m_tot > 1e-9
        e_sup = tsup_set - st.t_sup
        v_sup = _C3_K * (e_sup + st.i_sup)
        u = ops.clip(v_sup, -1.0, 1.0)
        if commit:
            i_star = e_sup * (_PI_NI - 1.0) + u / _C3_K
            st.i_sup = W(mflow, W(u == v_sup, st.i_sup + dt / _C3_TI * e_sup,
                                  i_star + (st.i_sup - i_star) * decays[1]), _C3_I_RESET)
        y_hea_b = W(mflow & (u > _C3_HEA0), (u - _C3_HEA0) / (1.0 - _C3_HEA0), 0.0)
        f_min = g_oa * y_oa_min / (g_oa * y_oa_min + 1.0 - y_oa_min)
        a_e = -u / _C3_ECO
        f = f_min + (1.0 - f_min) * ops.minimum(a_e, 1.0)
        y_oa_b = W(mflow & (u <= 0.0) & econ_mode & (t_out < t_ret),
                   f / (g_oa - g_oa * f + f), y_oa_min)
        y_coo_b = W(mflow & (u < _C3_COO0), (_C3_COO0 - u) / (1.0 + _C3_COO0), 0.0)
        y_oa = ov_get("hvac_oveAhu_yOA_u", y_oa_b)
        y_ret = ov_get("hvac_oveAhu_yRet_u", 1.0 - y_oa_b)
        den = g_oa * y_oa + y_ret
        f_oa = W(den > 1e-9, div(g_oa * y_oa, den), 1.0)
        t_mix = W(mflow, f_oa * t_out + (1.0 - f_oa) * t_ret, t_ret)
        y_hea = ov_get("hvac_oveAhu_yHea_u", y_hea_b)
        y_coo = ov_get("hvac_oveAhu_yCoo_u", y_coo_b)
        mcp = m_tot * _CP
        pos = mcp > 0.0
        q_hea = y_hea * _Q_HEA_AHU_MAX
        lim = mcp * (_T_HW - 3.0 - t_mix)
        q_hea = W(lim <= 0.0, 0.0, W(q_hea > lim, lim, q_hea))
        t_after = t_mix + div(q_hea, mcp)
        q_coo = y_coo * _Q_COO_MAX
        lim = mcp * (t_after - _T_CHW - 3.0)
        q_coo = W(lim <= 0.0, 0.0, W(q_coo > lim, lim, q_coo))
        t_sup = W(pos, t_after - div(q_coo, mcp), t_mix)
        q_hea = W(pos, q_hea, 0.0)
        q_coo = W(pos, q_coo, 0.0)
        pum_hea_b = W((y_hea > 0.0) | (fan_on & (t_out < 283.15)), 1.0, 0.0)
        pum_coo_b = W(y_coo > 0.0, 1.0, 0.0)
        y_pum_hea = ov_get("hvac_oveAhu_yPumHea_u", pum_hea_b)
        y_pum_coo = ov_get("hvac_oveAhu_yPumCoo_u", pum_coo_b)
        off = (y_pum_hea <= 0.0) & (q_hea > 0.0)
        t_sup = W(off, t_sup - div(q_hea, mcp), t_sup)
        q_hea = W(off, 0.0, q_hea)
        off = (y_pum_coo <= 0.0) & (q_coo > 0.0)
        t_sup = W(off, t_sup + div(q_coo, mcp), t_sup)
        q_coo = W(off, 0.0, q_coo)
        # latent load on the cooling coil
        w_ret = st.w_sup + div(lat_gain, m_tot * _H_FG)
        w_mix = f_oa * w_out + (1.0 - f_oa) * w_ret
        t_del = t_mix + st.dt_coil
        tc = t_del - 1.0 - 273.15
        p_v = 611.2 * ops.exp(17.62 * tc / (243.12 + tc))
        ws = 0.622 * p_v / (101325.0 - p_v)
        dry = mflow & (q_coo > 0.0) & (w_mix > ws)
        q_lat_coil = W(dry, m_tot * _H_FG * (w_mix - ws), 0.0)
        if commit:
            st.w_sup = W(mflow, W(dry, ws, w_mix), w_out)
        # chiller capacity: sensible + latent coil load at most chiller_capacity_w
        if p.chiller_capacity_w > 0.0:
            q_max = ops.maximum(p.chiller_capacity_w - q_lat_coil, 0.0)
            cut = q_coo > q_max
            t_sup = W(cut, t_sup + div(q_coo - q_max, mcp), t_sup)
            q_coo = W(cut, q_max, q_coo)
        # coil section lag: the supply air sees the coil temperature rise dT_coil (state,
        # K) that follows the static rise with the factor decays[2] = 1 - exp(-dt / tau)
        dt_static = W(pos, t_sup - t_mix, 0.0)
        t_sup = t_del
        if commit:
            st.dt_coil = st.dt_coil + (dt_static - st.dt_coil) * decays[2]
            st.t_sup = t_sup
        # ---- terminal units
        q_zone = [0.0] * 5
        t_dis = [0.0] * 5
        q_rh_tot = 0.0
        kr = p.reheat_gain
        b_q = p.reheat_valve_quick_fraction
        inv_yq = 1.0 / p.reheat_valve_quick_signal
        inf_fac = p.infiltration_ach_per_h / 3600.0 * wind / 4.0
        for z in range(5):
            v = vz[z]
            vpos = v > 1e-9
            mc = _RHO * v * _CP
            # effective reheat signal (state) lagging the valve signal: decays[3]
            y_act = st.y_rh_act[z]
            if commit:
                # valve/coil characteristic f(y_rh) (linear when b_q = 0), then the lag
                y_f = y_rh[z]
                if b_q > 0.0:
                    y_f = (1.0 - b_q) * y_f + b_q * (1.0 - ops.exp(-ops.maximum(y_f, 0.0) * inv_yq))
                st.y_rh_act[z] = y_act + (y_f - y_act) * decays[3]
            q_rh = y_act * kr * _Q_RH_DES[z]
            lim = mc * (_T_HW - t_sup)
            q_rh = W(vpos, W(q_rh > lim, W(lim > 0.0, lim, 0.0), q_rh), 0.0)
            td = W(vpos, t_sup + div(q_rh, mc), ta[z])
            q = W(vpos, mc * (td - ta[z]), 0.0)
            q_rh_tot += q_rh
            t_dis[z] = td
            if z > 0:
                q += _RHO_CP_VOL[z] * inf_fac * (t_out - ta[z])
            q_zone[z] = q
        # ---- plant
        q_hp = q_hea + q_rh_tot
        t_eva = t_out - p.hp_evaporator_approach_k
        cop_hp = 0.3 * _T_HW / ops.maximum(_T_HW - t_eva, 5.0)
        p_hp = q_hp / cop_hp
        v_hw = q_hp / (_RHO_W * _CP_W * _DT_HW)
        q_chi = q_coo + q_lat_coil
        p_chi = q_chi * chiller_eir(t_out)
        v_chw = q_chi / (_RHO_W * _CP_W * _DT_CHW)
        p_fan = v_tot * (dp + p.ahu_k_pa_s2_m6 * v_tot * v_tot) / _ETA_FAN
        heat = q_hea > 0.0
        thc_sup = W(heat, _T_HW, t_mix)
        thc_ret = W(heat, _T_HW - q_hea / (_RHO_W * _CP_W * _COIL_FLOW_HW), t_mix)
        cool = q_coo > 0.0
        tcc_sup = W(cool, _T_CHW, t_sup)
        tcc_ret = W(cool, _T_CHW + (q_coo + q_lat_coil) / (_RHO_W * _CP_W * _COIL_FLOW_CHW), t_sup)
        c_sup = f_oa * _CO2_OUT + (1.0 - f_oa) * c_ret
        row = (
            v_chw, p_chi, v_chw * _DP_PUMP / _ETA_PUMP,
            _T_CHW + W(q_chi > 0.0, _DT_CHW, 0.0), _T_CHW,
            v_hw, p_hp, v_hw * _DP_PUMP / _ETA_PUMP, _T_HW - W(q_hp > 0.0, _DT_HW, 0.0), _T_HW,
            p_fan, p.pump_cooling_coil_w * y_pum_coo, p.pump_heating_coil_w * y_pum_hea,
            tcc_ret, tcc_sup, thc_ret, thc_sup, t_mix, t_ret, t_sup,
            0.895 * v_tot, v_tot, dp,
            co2[0], t_dis[0], ta[0], vz[0],
            co2[1], t_dis[1], ta[1], vz[1],
            co2[2], t_dis[2], ta[2], vz[2],
            co2[3], t_dis[3], ta[3], vz[3],
            co2[4], t_dis[4], ta[4], vz[4],
            tsup_set, dp_set, y_coo, y_fan, y_hea, y_oa, y_pum_coo, y_pum_hea, y_ret,
            y_dam[0], y_rh[0], y_dam[1], y_rh[1], y_dam[2], y_rh[2], y_dam[3], y_rh[3],
            y_dam[4], y_rh[4],
            t_coo[0], t_hea[0], t_coo[1], t_hea[1], t_coo[2], t_hea[2], t_coo[3], t_hea[3],
            t_coo[4], t_hea[4],
        )
        return row, q_zone, vz, c_sup

    def _decays(self, dt: float) -> tuple[float, float, float, float]:
        """Anti-windup factors ``exp(-dt / (Ni Ti))`` of the zone loops and the supply loop,
        and the lag factors ``1 - exp(-dt / tau)`` of the AHU coil and the reheat (1: static)."""
        tau = self.params.coil_time_constant_s
        lag = 1.0 - math.exp(-dt / tau) if tau > 0.0 else 1.0
        tau = self.params.reheat_time_constant_s
        lag_rh = 1.0 - math.exp(-dt / tau) if tau > 0.0 else 1.0
        return (math.exp(-dt / (_PI_NI * _PI_TI)), math.exp(-dt / (_PI_NI * _C3_TI)), lag,
                lag_rh)

    # ------------------------------------------------------------------ simulation
    def run(self, state: MultizoneState, times_s: np.ndarray, weather: Mapping[str, np.ndarray],
            gains: Mapping[str, np.ndarray], overrides: Mapping[str, float]
            ) -> dict[str, np.ndarray]:
        """Advance ``state`` (one building, in place) through the sample times ``times_s``.

        Parameters
        ----------
        state : MultizoneState
            State at ``state.time_s``; updated to ``times_s[-1]``.
        times_s : numpy.ndarray
            Increasing sample times (> ``state.time_s``).
        weather : Mapping[str, numpy.ndarray]
            Weather points (at least ``TDryBul, TDewPoi, TBlaSky, winSpe, HDirNor, HDifHor,
            HGloHor, solDec, solHouAng``) at ``[state.time_s, *times_s]``.
        gains : Mapping[str, numpy.ndarray]
            ``InternalGains{Con,Rad,Lat}[z]`` (W) at ``[state.time_s, *times_s]``.
        overrides : Mapping[str, float]
            ``{"<stem>_u": value}`` of the overridden inputs (already clipped).

        Returns
        -------
        dict[str, numpy.ndarray]
            Non-weather measurements and the 29 ``_u`` inputs at ``times_s``.
        """
        times = np.asarray(times_s, dtype=float)
        n = times.size
        t_all = np.concatenate([[state.time_s], times])
        dist = self.disturbances(t_all, weather, gains)
        mid = 0.5 * (dist[1:] + dist[:-1])
        dts = np.diff(t_all)
        phi, gam_d, gam_q = self._discrete(SAMPLE_S)
        w = mid @ gam_d.T
        special = {}
        for k in np.nonzero(np.abs(dts - SAMPLE_S) > 1e-9)[0]:
            phi_k, gd_k, gq_k = self._discrete(float(dts[k]))
            w[k] = gd_k @ mid[k]
            special[int(k)] = (phi_k, gq_k)
        t_out_l = weather["TDryBul"].tolist()
        w_out_l = _humidity_ratio(weather["TDewPoi"]).tolist()
        wind_l = weather["winSpe"].tolist()
        lat = sum(gains[g] for g in _LAT_POINTS)
        lat_l = lat.tolist()
        occ = [(gains[g] / 80.0 * _CO2_GEN).tolist() for g in _LAT_POINTS]
        t_l = t_all.tolist()
        dts_l = dts.tolist()
        rows: list[tuple[float, ...]] = []
        x = state.x
        v_iz = self.params.interzone_w_k / (_RHO * _CP)
        inf_base = self.params.infiltration_ach_per_h / 3600.0 / 4.0
        ev = self._evaluate
        ops = _FloatOps
        decays = self._decays
        for k in range(n):
            dt = dts_l[k]
            sp = special.get(k)
            row, q, vz, c_sup = ev(ops, state, t_l[k], t_out_l[k], w_out_l[k], wind_l[k],
                                   lat_l[k], overrides, dt, decays(dt), True)
            if k > 0:
                rows.append(row)
            if sp is None:
                x = phi @ x + gam_q @ q + w[k]
            else:
                x = sp[0] @ x + sp[1] @ q + w[k]
            state.x = x
            state.co2 = _co2_next(state.co2, vz, c_sup, dt, inf_base * wind_l[k], v_iz,
                                  [o[k] for o in occ])
            state.time_s = t_l[k + 1]
        row, _, _, _ = ev(ops, state, t_l[n], t_out_l[n], w_out_l[n], wind_l[n], lat_l[n],
                          overrides, 0.0, None, False)
        rows.append(row)
        arr = np.array(rows)
        return {name: arr[:, j] for j, name in enumerate(_ROW)}

    def outputs_at_state(self, state: MultizoneState, weather: Mapping[str, np.ndarray],
                         gains: Mapping[str, np.ndarray], overrides: Mapping[str, float]
                         ) -> dict[str, float]:
        """Non-weather measurements and inputs in effect at ``state.time_s`` (one building;
        weather and gains given as one-element arrays at that time)."""
        lat = float(sum(gains[g][0] for g in _LAT_POINTS))
        row, _, _, _ = self._evaluate(
            _FloatOps, state.copy(), state.time_s, float(weather["TDryBul"][0]),
            float(_humidity_ratio(weather["TDewPoi"][0])), float(weather["winSpe"][0]), lat,
            overrides, 0.0, None, False)
        return {name: float(v) for name, v in zip(_ROW, row)}

    # ------------------------------------------------------------------ batch
    def initial_batch_state(self, times_s: np.ndarray) -> MultizoneState:
        """:meth:`initial_state` of ``B`` buildings at ``times_s`` ``(B,)`` (array fields)."""
        t = np.asarray(times_s, dtype=float)
        if t.ndim != 1 or t.size == 0:
            raise ValueError(f"times_s: expected a non-empty 1-D array, received shape {t.shape}")
        b = t.size
        z = np.zeros(b)
        return MultizoneState(t.copy(), np.full((b, self.N_STATE), 293.15),
                              [np.full(b, _CO2_OUT) for _ in range(5)], np.full(b, 0.006),
                              [z.copy() for _ in range(5)], [z.copy() for _ in range(5)],
                              np.full(b, _OFF), t - 3600.0, np.full(b, _C3_I_RESET),
                              np.full(b, 293.15),
                              np.full(b, -1.0), z.copy(), [z.copy() for _ in range(5)],
                              [z.copy() for _ in range(5)], np.full(b, 410.0))

    def run_batch(self, state: MultizoneState, times_s: np.ndarray,
                  weather: Mapping[str, np.ndarray], gains: Mapping[str, np.ndarray],
                  overrides: Mapping[str, np.ndarray | float]) -> np.ndarray:
        """:meth:`run` for ``B`` buildings at once (state from :meth:`initial_batch_state`).

        Every building gives the same values as :meth:`run` on it alone.

        Parameters
        ----------
        state : MultizoneState
            Batch state at ``state.time_s`` ``(B,)``; updated to ``times_s[:, -1]``.
        times_s : numpy.ndarray
            ``(B, n)`` increasing sample times (> ``state.time_s``).
        weather, gains : Mapping[str, numpy.ndarray]
            As for :meth:`run`, ``(B, n + 1)`` at ``[state.time_s, *times_s]`` per building.
        overrides : Mapping[str, numpy.ndarray or float]
            ``{"<stem>_u": value}``: the same inputs overridden in every building, a float for
            all or a ``(B,)`` array (already clipped).

        Returns
        -------
        numpy.ndarray
            ``(n, B, 72)`` outputs at ``times_s`` (columns :data:`ROW`).
        """
        b = state.time_s.shape[0]
        times = np.asarray(times_s, dtype=float)
        if times.ndim != 2 or times.shape[0] != b or times.shape[1] < 1:
            raise ValueError(f"times_s: expected shape ({b}, n >= 1), received {times.shape}")
        unknown = sorted(set(overrides) - set(INPUTS))
        if unknown:
            raise ValueError(f"overrides: expected '_u' inputs of {CASE}, received {unknown}")
        ov = {}
        for key, v in overrides.items():
            a = np.asarray(v, dtype=float)
            if a.shape not in ((), (b,)):
                raise ValueError(f"overrides[{key!r}]: expected a float or shape ({b},), "
                                 f"received shape {a.shape}")
            ov[key] = np.broadcast_to(a, (b,))
        n = times.shape[1]
        t_all = np.concatenate([state.time_s[:, None], times], axis=1)
        dist = self.disturbances(t_all, weather, gains)
        mid = 0.5 * (dist[:, 1:] + dist[:, :-1])
        dts = np.diff(t_all, axis=1)
        phi, gam_d, gam_q = self._discrete(SAMPLE_S)
        w = mid @ gam_d.T
        special: dict[int, list[tuple[int, np.ndarray, np.ndarray]]] = {}
        for bi, k in zip(*np.nonzero(np.abs(dts - SAMPLE_S) > 1e-9)):
            phi_k, gd_k, gq_k = self._discrete(float(dts[bi, k]))
            w[bi, k] = gd_k @ mid[bi, k]
            special.setdefault(int(k), []).append((int(bi), phi_k, gq_k))
        t_out = weather["TDryBul"]
        w_out = _humidity_ratio(weather["TDewPoi"])
        wind = weather["winSpe"]
        lat = sum(gains[g] for g in _LAT_POINTS)
        occ = [gains[g] / 80.0 * _CO2_GEN for g in _LAT_POINTS]
        rows = np.empty((n, b, _N_ROW))
        v_iz = self.params.interzone_w_k / (_RHO * _CP)
        inf_base = self.params.infiltration_ach_per_h / 3600.0 / 4.0
        ev = self._evaluate
        ops = _ArrayOps
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for k in range(n):
                dt = dts[:, k]
                # the factors of the one-building path (libm exp), per building only where the
                # sample lengths differ
                if (dt == dt[0]).all():
                    decays = self._decays(float(dt[0]))
                else:
                    decays = tuple(np.array(f) for f in zip(*(self._decays(float(d)) for d in dt)))
                row, q, vz, c_sup = ev(ops, state, t_all[:, k], t_out[:, k], w_out[:, k],
                                       wind[:, k], lat[:, k], ov, dt, decays, True)
                if k > 0:
                    _fill_row(rows[k - 1], row)
                x = state.x
                qa = np.stack(q, axis=1)
                xn = (np.matmul(phi, x[:, :, None])[..., 0]
                      + np.matmul(gam_q, qa[:, :, None])[..., 0] + w[:, k])
                for bi, phi_k, gq_k in special.get(k, ()):
                    xn[bi] = phi_k @ x[bi] + gq_k @ qa[bi] + w[bi, k]
                state.x = xn
                state.co2 = _co2_next(state.co2, vz, c_sup, dt, inf_base * wind[:, k], v_iz,
                                      [o[:, k] for o in occ])
                state.time_s = t_all[:, k + 1].copy()
            row, _, _, _ = ev(ops, state, t_all[:, n], t_out[:, n], w_out[:, n], wind[:, n],
                              lat[:, n], ov, np.zeros(b), None, False)
            _fill_row(rows[n - 1], row)
        return rows

    def outputs_at_batch_state(self, state: MultizoneState, weather: Mapping[str, np.ndarray],
                               gains: Mapping[str, np.ndarray]) -> np.ndarray:
        """:meth:`outputs_at_state` (no override) of a batch: ``(B, 72)`` (columns :data:`ROW`);
        weather and gains as ``(B, 1)`` arrays."""
        b = state.time_s.shape[0]
        lat = sum(gains[g][:, 0] for g in _LAT_POINTS)
        out = np.empty((b, _N_ROW))
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            row, _, _, _ = self._evaluate(
                _ArrayOps, state.copy(), state.time_s, weather["TDryBul"][:, 0],
                _humidity_ratio(weather["TDewPoi"][:, 0]), weather["winSpe"][:, 0], lat, {},
                np.zeros(b), None, False)
        _fill_row(out, row)
        return out


_N_ROW = len(_ROW)


def _fill_row(dest: np.ndarray, row: tuple) -> None:
    """Write a batch output row (arrays and floats) into ``dest`` ``(B, 72)``."""
    for j, v in enumerate(row):
        dest[:, j] = v


_GAIN_POINTS = tuple(f"InternalGains{k}[{z}]" for z in ZONES for k in ("Con", "Rad", "Lat"))


class MultizonePhysics:
    """``CasePhysics`` plug-in of the embedded ``multizone_office_simple_air`` emulator.

    Parameters
    ----------
    params : MultizoneParams, optional
        Physical parameters (calibrated defaults).

    Notes
    -----
    ``simulate`` returns 30-s samples of all 66 measurements (weather-station outputs from
    ``boundary.weather_measured``) and of the 29 ``_u`` inputs in effect. Internal gains are
    the boundary data's ``InternalGains*`` points (rebuilt from BOPTEST's ``sim.csv``).
    """

    def __init__(self, params: MultizoneParams | None = None) -> None:
        self.spec = get_spec(CASE)
        self.model = MultizoneModel(params)
        self._state: MultizoneState | None = None
        self._cache: WeatherCache | None = None
        self._cache_owner: BoundaryData | None = None
        self._weather_names = tuple(sorted(set(WEATHER_MEASUREMENTS.values())
                                           | set(_PHYSICS_WEATHER)))

    @property
    def state(self) -> MultizoneState:
        """Current simulation state (after ``reset``)."""
        if self._state is None:
            raise RuntimeError("call reset() before simulate()")
        return self._state

    def batch(self, boundary: BoundaryData | None = None) -> MultizoneBatch:
        """Buildings of these parameters simulated in lockstep (:class:`MultizoneBatch`)."""
        return MultizoneBatch(boundary, self.model.params)

    def _weather(self, boundary: BoundaryData, times: np.ndarray) -> dict[str, np.ndarray]:
        if self._cache is None or self._cache_owner is not boundary:
            self._cache = WeatherCache(boundary, self._weather_names)
            self._cache_owner = boundary
        return self._cache.at(times)

    @staticmethod
    def _gains(boundary: BoundaryData, times: np.ndarray) -> dict[str, np.ndarray]:
        return {g: boundary.lookup_zoh(g, times) for g in _GAIN_POINTS}

    def reset(self, start_time_s: float, boundary: BoundaryData | None = None
              ) -> dict[str, float]:
        """Initial state at ``start_time_s``: every measurement and ``_u`` input there."""
        if boundary is None:
            boundary = BoundaryData.for_case(CASE)
        self._state = self.model.initial_state(float(start_time_s))
        t = np.array([float(start_time_s)])
        wx = self._weather(boundary, t)
        out = self.model.outputs_at_state(self._state, wx, self._gains(boundary, t), {})
        for meas, point in WEATHER_MEASUREMENTS.items():
            out[meas] = float(wx[point][0])
        return {"time": float(start_time_s), **{k: out[k] for k in MEASUREMENTS + INPUTS}}

    def simulate(self, t0_s: float, t1_s: float, overrides: Mapping[str, float],
                 boundary: BoundaryData) -> dict[str, np.ndarray]:
        """Advance from ``t0_s`` to ``t1_s``; samples at BOPTEST's 30-s storage times.

        Parameters
        ----------
        t0_s, t1_s : float
            Interval (s); ``t0_s`` must be the current state time.
        overrides : Mapping[str, float]
            ``{"<stem>_u": value}`` for the activated inputs (already clipped).
        boundary : cases.boundary.BoundaryData
            Boundary data (weather-station curves, internal gains).

        Returns
        -------
        dict[str, numpy.ndarray]
            ``"time"``, every measurement and every ``_u`` input.
        """
        st = self.state
        if abs(st.time_s - float(t0_s)) > 1e-6:
            raise ValueError(f"t0_s: expected the current time {st.time_s}, received {t0_s}")
        if not t1_s > t0_s:
            raise ValueError(f"t1_s: expected > t0_s = {t0_s}, received {t1_s}")
        times = sample_times(float(t0_s), float(t1_s))
        t_all = np.concatenate([[float(t0_s)], times])
        wx = self._weather(boundary, t_all)
        res = self.model.run(st, times, wx, self._gains(boundary, t_all), overrides)
        out: dict[str, np.ndarray] = {"time": times}
        for meas, point in WEATHER_MEASUREMENTS.items():
            out[meas] = wx[point][1:]
        out.update(res)
        return out


class MultizoneBatch:
    """``B`` independent ``multizone_office_simple_air`` buildings simulated in lockstep.

    Building ``b`` gives the same values as a :class:`MultizonePhysics` reset at
    ``start_times_s[b]`` and driven through the same ``simulate`` calls (baseline control on
    every input that is not overridden, 30-s samples), from the same
    :meth:`MultizoneModel._evaluate` equations evaluated on ``(B,)`` arrays.

    Parameters
    ----------
    boundary : BoundaryData, optional
        Boundary data (default the shared instance of the case).
    params : MultizoneParams, optional
        Physical parameters (calibrated defaults).

    Examples
    --------
    >>> import numpy as np
    >>> batch = MultizoneBatch()
    >>> batch.reset(np.array([0.0, 86400.0])).shape   # (B, len(ROW)) outputs at the start
    (2, 72)
    >>> times, rows = batch.simulate(np.array([900.0, 87300.0]),
    ...                              {"hvac_oveAhu_yFan_u": np.array([0.2, 0.8])})
    >>> times.shape, rows.shape                     # 30 samples of 900 s per building
    ((2, 30), (30, 2, 72))
    """

    #: Columns of the output rows.
    columns: tuple[str, ...] = ROW

    def __init__(self, boundary: BoundaryData | None = None,
                 params: MultizoneParams | None = None) -> None:
        self.boundary = boundary if boundary is not None else BoundaryData.for_case(CASE)
        self.model = MultizoneModel(params)
        self._state: MultizoneState | None = None
        self._caches: list[WeatherCache] = []

    @property
    def state(self) -> MultizoneState:
        """Current batch state (after ``reset``)."""
        if self._state is None:
            raise RuntimeError("call reset() before simulate()")
        return self._state

    def _weather(self, times: np.ndarray) -> dict[str, np.ndarray]:
        parts = [c.at(row) for c, row in zip(self._caches, times)]
        return {k: np.stack([p[k] for p in parts]) for k in _PHYSICS_WEATHER}

    def _gains(self, times: np.ndarray) -> dict[str, np.ndarray]:
        # lookup_zoh wraps relative to the year of the first time of a request: one request
        # per building (as MultizonePhysics makes), unless all lie in the same year
        years = np.floor(times[:, 0] / 31_536_000.0)
        if np.all(years == years[0]) and np.all(times < 31_536_000.0 * (years[0] + 1.0)):
            flat = times.ravel()
            return {g: self.boundary.lookup_zoh(g, flat).reshape(times.shape)
                    for g in _GAIN_POINTS}
        return {g: np.stack([self.boundary.lookup_zoh(g, r) for r in times])
                for g in _GAIN_POINTS}

    def reset(self, start_times_s: np.ndarray) -> np.ndarray:
        """Initial states at ``start_times_s`` ``(B,)``; returns the ``(B, 72)`` outputs there
        (columns :data:`ROW`)."""
        t = np.asarray(start_times_s, dtype=float)
        if t.ndim != 1 or t.size == 0 or not np.all(np.isfinite(t)):
            raise ValueError(f"start_times_s: expected a non-empty 1-D array of finite times, "
                             f"received {t!r}")
        self._caches = [WeatherCache(self.boundary, _PHYSICS_WEATHER) for _ in t]
        self._state = self.model.initial_batch_state(t)
        tt = t[:, None]
        return self.model.outputs_at_batch_state(self._state, self._weather(tt),
                                                 self._gains(tt))

    def simulate(self, t1_s: float | np.ndarray, overrides: Mapping[str, np.ndarray | float]
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Advance every building from its current time to ``t1_s``.

        Parameters
        ----------
        t1_s : float or numpy.ndarray
            End time (s) of every building, or ``(B,)``; the spans must give every building the
            same number of samples.
        overrides : Mapping[str, numpy.ndarray or float]
            ``{"<stem>_u": value}``: the inputs overridden in every building (already
            clipped), a float for all or a ``(B,)`` array; the others follow the baseline.

        Returns
        -------
        times : numpy.ndarray
            ``(B, n)`` sample times (:func:`cases.emulators.base.sample_times` per building).
        rows : numpy.ndarray
            ``(n, B, 72)`` outputs at the samples (columns :data:`ROW`).
        """
        st = self.state
        t1 = np.broadcast_to(np.asarray(t1_s, dtype=float), st.time_s.shape)
        if not np.all(np.isfinite(t1) & (t1 > st.time_s)):
            raise ValueError(f"t1_s: expected finite times after the current ones {st.time_s}, "
                             f"received {t1}")
        per = [sample_times(a, b) for a, b in zip(st.time_s.tolist(), t1.tolist())]
        if len({p.size for p in per}) != 1:
            raise ValueError("t1_s: the spans give the buildings different numbers of samples "
                             f"({sorted({p.size for p in per})})")
        times = np.stack(per)
        t_all = np.concatenate([st.time_s[:, None], times], axis=1)
        rows = self.model.run_batch(st, times, self._weather(t_all), self._gains(t_all),
                                    overrides)
        return times, rows
