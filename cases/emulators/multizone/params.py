"""Parameters of the ``multizone_office_simple_air`` emulator.

Point names, geometry, physical constants, the priors and :class:`MultizoneParams` (equations: the
docstring of :mod:`cases.emulators.multizone_office_simple_air`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

from cases.emulators._common import calibrated_values

CASE = "multizone_office_simple_air"
PARAMS_PATH = (Path(__file__).resolve().parents[2] / "data" / CASE / "calibration"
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
    "co2_infiltration_factor": 1.0,
    "co2_interzone_factor": 1.0,
}


_CAL = calibrated_values(PARAMS_PATH, PRIOR_PARAMS)


@dataclass(frozen=True)
class MultizoneParams:
    """Physical parameters of the ``multizone_office_simple_air`` emulator.

    The defaults are the calibrated values of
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
    co2_infiltration_factor : float
        Outdoor-air change of the zone CO2 balance as a multiple of the thermal infiltration
        (``infiltration_ach_per_h``), in [0, 10]; fitted to the zone CO2 of the reference series.
    co2_interzone_factor : float
        Core-perimeter air exchange of the CO2 balance as a multiple of ``interzone_w_k / (rho
        c_p)`` (the thermal inter-zone conductance lumps partition conduction with the door
        airflow), in [0, 10].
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
    co2_infiltration_factor: float = _CAL["co2_infiltration_factor"]
    co2_interzone_factor: float = _CAL["co2_interzone_factor"]

    def __post_init__(self) -> None:
        for name in ("coil_time_constant_s", "reheat_time_constant_s", "chiller_capacity_w"):
            v = getattr(self, name)
            if not v >= 0.0:
                raise ValueError(f"{name}: expected a number >= 0 (0: off), received {v!r}")
        if not 0.0 <= self.reheat_valve_start < 1.0:
            raise ValueError("reheat_valve_start: expected a heating-loop output in [0, 1), "
                             f"received {self.reheat_valve_start!r}")
        # field, admitted range [low, high] ((low, high] for the valve signal), what the message says
        for name, low, high, what in (
                ("heating_flow_hysteresis_k", 0.0, 5.0, "a temperature difference in [0, 5] K"),
                ("duct_pressure_reset_gain_pa_s", 0.0, 100.0, "a rate in [0, 100] Pa/s (0: static reset)"),
                ("box_control_dp_pa", 0.0, 410.0, "a duct pressure in [0, 410] Pa (0: pressure-dependent boxes)"),
                ("box_overflow_per_pa", 0.0, 0.01, "a flow fraction per Pa in [0, 0.01]"),
                ("reheat_valve_quick_fraction", 0.0, 1.0, "a share of the reheat capacity in [0, 1] (0: linear valve)"),
                ("reheat_valve_quick_signal", 0.0, 1.0, "a valve signal in (0, 1]"),
                ("co2_infiltration_factor", 0.0, 10.0, "a factor in [0, 10] on the infiltration air change"),
                ("co2_interzone_factor", 0.0, 10.0, "a factor in [0, 10] on the inter-zone exchange")):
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
