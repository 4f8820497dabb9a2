"""Reduced-order physics of BOPTEST's ``bestest_air`` (BESTEST case 900 with an ideal fan-coil unit).

This is a calibrated lumped-parameter (RC) model, not the Modelica model: it reproduces the
zone temperature, fan-coil powers and CO2 of BOPTEST's emulator to the accuracy stated in
``docs/calibration/bestest_air.md``.

Model
-----
Thermal states (K): zone air ``T_a``, exterior-wall concrete block as two nodes ``T_w1``
(room side) and ``T_w2`` (insulation side), roof inner layer ``T_r`` and floor slab ``T_f``::

    C_a  dT_a/dt  = H_aw1 (T_w1 - T_a) + H_ar (T_r - T_a) + H_af (T_f - T_a)
                    + (U_win A_win + rho c_p V_inf) (T_out - T_a) + Q_con + Q_hvac
    C_w1 dT_w1/dt = H_aw1 (T_a - T_w1) + H_w12 (T_w2 - T_w1) + f_w (Q_rad + (1 - f_fl) Q_sol)
    C_w2 dT_w2/dt = H_w12 (T_w1 - T_w2) + H_w2o (T_sa,w - T_w2)
    C_r  dT_r/dt  = H_ar (T_a - T_r) + H_ro (T_sa,r - T_r) + f_r (Q_rad + (1 - f_fl) Q_sol)
    C_f  dT_f/dt  = H_af (T_a - T_f) + H_fg (T_gnd - T_f) + f_f Q_rad + f_fl Q_sol

with the sol-air temperatures of the opaque exterior surfaces (absorptance ``alpha``, exterior
film ``h_o = h_c + h_r``, sky view factor ``F_sky``)::

    T_sa = T_out + (alpha I_surf - eps F_sky h_r (T_out - T_sky)) / h_o

``I_surf`` is the beam (``HDirNor cos(theta)``), isotropic sky-diffuse and ground-reflected
irradiance on each facade / the roof, and ``Q_sol`` the solar power transmitted by the 12 m2
south glazing (Fresnel double clear glazing, beam and diffuse). Internal gains are split into
convective ``Q_con`` and radiant ``Q_rad`` parts (docs/boptest.md §2.1).

CO2 (ppm): zone ``C`` and sensor ``C_s`` (first-order lag)::

    V dC/dt = V_inf (C_out - C) + n_occ g_CO2,        tau_s dC_s/dt = C - C_s

Fan-coil unit (ideal coil imposing the supply temperature ``T_sup``; no capacity limit)::

    m = fan * 0.55 kg/s,    Q_hvac = m c_p (T_sup - T_a)
    P_gas = max(Q_hvac, 0) / 0.9,    P_cool,el = max(-Q_hvac, 0) / 3
    P_fan = (m / rho) dp / 0.49,  dp = 185 Pa (m / 0.55)^2        (173 W at fan = 1)

Baseline thermostat (acting on every input that is not overridden): two PI controllers
(``k = 0.1``, ``Ti = 120 s``, output 0...1, back-calculation anti-windup ``Ni = 0.9`` as in
Modelica's ``LimPID``) on ``T_set,hea - T_a`` and ``T_a - T_set,coo``; ``fan = clamp(y_hea + y_coo)``;
``T_sup = 21 + 19 y_hea`` (degC) unless a hysteresis on ``T_a - T_set,coo,schedule`` (on above
0 K, off below -1 K) selects the cooling branch ``T_sup = 24 - 12 y_coo``.

Numerics: the linear part is discretised exactly for each 30-s sample (matrix exponential,
inputs averaged over the sample); the fan-coil power enters with the air temperature averaged
over the sample (implicit, unconditionally stable); controllers update at the 30-s samples.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np
from scipy.linalg import expm

from cases.boundary import BoundaryData
from cases.emulators._common import WeatherCache, calibrated_values
from cases.emulators.base import SAMPLE_S, sample_times
from cases.specs import get_spec

__all__ = [
    "BestestAirModel",
    "BestestAirParams",
    "BestestAirState",
    "MEASUREMENTS",
    "INPUTS",
    "WEATHER_MEASUREMENTS",
    "fan_power_w",
    "load_calibrated_params",
    "PARAMS_PATH",
    "PRIOR_PARAMS",
]

PARAMS_PATH = Path(__file__).resolve().parents[1] / "data" / "bestest_air" / "calibration" / "params.json"

_SIGMA = 5.670374419e-8

#: The 23 weather-station measurements (name -> weather point of the boundary data).
WEATHER_MEASUREMENTS: dict[str, str] = {
    "zon_weaSta_reaWeaCeiHei_y": "ceiHei",
    "zon_weaSta_reaWeaCloTim_y": "cloTim",
    "zon_weaSta_reaWeaHDifHor_y": "HDifHor",
    "zon_weaSta_reaWeaHDirNor_y": "HDirNor",
    "zon_weaSta_reaWeaHGloHor_y": "HGloHor",
    "zon_weaSta_reaWeaHHorIR_y": "HHorIR",
    "zon_weaSta_reaWeaLat_y": "lat",
    "zon_weaSta_reaWeaLon_y": "lon",
    "zon_weaSta_reaWeaNOpa_y": "nOpa",
    "zon_weaSta_reaWeaNTot_y": "nTot",
    "zon_weaSta_reaWeaPAtm_y": "pAtm",
    "zon_weaSta_reaWeaRelHum_y": "relHum",
    "zon_weaSta_reaWeaSolAlt_y": "solAlt",
    "zon_weaSta_reaWeaSolDec_y": "solDec",
    "zon_weaSta_reaWeaSolHouAng_y": "solHouAng",
    "zon_weaSta_reaWeaSolTim_y": "solTim",
    "zon_weaSta_reaWeaSolZen_y": "solZen",
    "zon_weaSta_reaWeaTBlaSky_y": "TBlaSky",
    "zon_weaSta_reaWeaTDewPoi_y": "TDewPoi",
    "zon_weaSta_reaWeaTDryBul_y": "TDryBul",
    "zon_weaSta_reaWeaTWetBul_y": "TWetBul",
    "zon_weaSta_reaWeaWinDir_y": "winDir",
    "zon_weaSta_reaWeaWinSpe_y": "winSpe",
}

_PHYS_MEASUREMENTS: tuple[str, ...] = (
    "fcu_reaFloSup_y",
    "fcu_reaPCoo_y",
    "fcu_reaPFan_y",
    "fcu_reaPHea_y",
    "zon_reaCO2RooAir_y",
    "zon_reaPLig_y",
    "zon_reaPPlu_y",
    "zon_reaTRooAir_y",
)

#: All 31 measurements in BOPTEST's ``get_measurements.json`` order.
MEASUREMENTS: tuple[str, ...] = tuple(sorted(_PHYS_MEASUREMENTS + tuple(WEATHER_MEASUREMENTS)))

#: The four ``_u`` inputs.
INPUTS: tuple[str, ...] = ("con_oveTSetCoo_u", "con_oveTSetHea_u", "fcu_oveFan_u", "fcu_oveTSup_u")

#: Weather points the physics needs.
PHYSICS_WEATHER: tuple[str, ...] = ("TDryBul", "TBlaSky", "HDirNor", "HDifHor", "HGloHor", "solDec", "solHouAng")

# Geometry (docs/boptest.md §2.1).
_A_FLOOR = 48.0
_VOLUME = 48.0 * 2.7
_A_WIN = 12.0
# opaque facades: (area m2, azimuth rad, S=0, W=+pi/2)
_FACADES = ((9.6, 0.0), (16.2, -math.pi / 2), (16.2, math.pi / 2), (21.6, math.pi))
_A_WALL = sum(a for a, _ in _FACADES)  # 63.6
_A_ROOF = 48.0
# layer resistances (m2K/W)
_R_BLOCK = 0.100 / 0.510
_R_WALL_INS = 0.009 / 0.140 + 0.0615 / 0.040
_R_ROOF_IN = 0.010 / 0.160
_R_ROOF_INS = 0.019 / 0.140 + 0.1118 / 0.040
_R_SLAB = 0.080 / 1.130
_R_FLOOR_INS = 1.007 / 0.040 + 2.0 / 1.3
# heat capacities per area (J/m2K)
_C_BLOCK = 0.100 * 1000.0 * 1400.0
_C_WALL_LIGHT = 0.009 * 900.0 * 530.0 + 0.0615 * 1400.0 * 10.0
_C_ROOF = 0.010 * 840.0 * 950.0 + 0.1118 * 840.0 * 12.0 + 0.019 * 900.0 * 530.0
_C_SLAB = 0.080 * 1000.0 * 1400.0

_CP_AIR = 1006.0
_RHO_AIR = 1.2
_FAN_DESIGN_KG_S = 0.55
_DP_DESIGN_PA = 185.0
_ETA_FAN = 0.49
_ETA_BOILER = 0.9
_COP = 3.0
_T_GROUND_K = 283.15
_CO2_OUT_PPM = 400.0
# CO2 generation per person, ppm*m3/s (8.64e-6 kg/s, mole fraction with M_air/M_CO2)
_CO2_GEN_PPM_M3_S = 8.64e-6 / _RHO_AIR * (28.97 / 44.01) * 1e6

# Internal gains (W) occupied / unoccupied (docs/boptest.md §2.1)
_Q_RAD = (552.24, 46.464)
_Q_CON = (419.36, 36.096)
_P_LIG = (566.4, 56.64)
_P_PLU = (259.2, 25.92)

# Baseline thermostat
_PI_K = 0.1
_PI_TI_S = 120.0
_PI_NI = 0.9


def fan_power_w(fan: np.ndarray | float) -> np.ndarray:
    """Fan electric power (W) from the normalised fan signal.

    ``P = (m / rho) dp / 0.49`` with ``m = 0.55 fan`` kg/s and ``dp = 185 (m / 0.55)^2`` Pa, i.e.
    ``P = 173.04 fan^3`` W.
    """
    f = np.asarray(fan, dtype=float)
    m = _FAN_DESIGN_KG_S * f
    return m / _RHO_AIR * _DP_DESIGN_PA * (f * f) / _ETA_FAN


#: Prior (uncalibrated) parameter values: BESTEST 900 physics where stated (docs/boptest.md §2.1),
#: engineering guesses otherwise. The calibration starts from these.
PRIOR_PARAMS: dict[str, float] = {
    "air_capacity_factor": 2.0,
    "h_in_w_m2k": 3.0,
    "u_window_w_m2k": 3.0,
    "solar_transmittance_factor": 1.0,
    "envelope_conductance_factor": 1.0,
    "mass_factor": 1.0,
    "solar_absorptance": 0.6,
    "floor_solar_fraction": 0.6,
    "infiltration_ach_per_h": 0.5,
    "h_out_w_m2k": 10.0,
    "co2_initial_ppm": 253.0,
    "co2_sensor_tau_s": 30.0,
}


# Calibrated defaults: written by `nice .venv/bin/python scripts/calibrate_bestest_air.py`.
_CAL = calibrated_values(PARAMS_PATH, PRIOR_PARAMS)


@dataclass(frozen=True)
class BestestAirParams:
    """Physical parameters of the ``bestest_air`` emulator.

    The defaults are the calibrated values of ``cases/data/bestest_air/calibration/params.json``
    (:data:`PRIOR_PARAMS` are the priors).

    Attributes
    ----------
    air_capacity_factor : float
        Zone heat capacity / air heat capacity (furniture, interior surfaces).
    h_in_w_m2k : float
        Interior surface film coefficient (convective plus radiative share to air), W/m2K.
    u_window_w_m2k : float
        Window U value (air to outdoor), W/m2K.
    solar_transmittance_factor : float
        Multiplier on the Fresnel double-glazing transmittance (includes absorbed-inward share).
    envelope_conductance_factor : float
        Multiplier on the insulation conductances of walls and roof.
    mass_factor : float
        Multiplier on the heavy-mass capacities (wall block, floor slab).
    solar_absorptance : float
        Exterior solar absorptance of the opaque surfaces.
    floor_solar_fraction : float
        Share of transmitted solar absorbed by the floor slab.
    infiltration_ach_per_h : float
        Infiltration air changes per hour.
    h_out_w_m2k : float
        Exterior convective film coefficient, W/m2K.
    co2_initial_ppm : float
        Zone CO2 at the start of a simulation (the sensor starts at 0 ppm).
    co2_sensor_tau_s : float
        Time constant of the CO2 sensor, s.
    """

    air_capacity_factor: float = _CAL["air_capacity_factor"]
    h_in_w_m2k: float = _CAL["h_in_w_m2k"]
    u_window_w_m2k: float = _CAL["u_window_w_m2k"]
    solar_transmittance_factor: float = _CAL["solar_transmittance_factor"]
    envelope_conductance_factor: float = _CAL["envelope_conductance_factor"]
    mass_factor: float = _CAL["mass_factor"]
    solar_absorptance: float = _CAL["solar_absorptance"]
    floor_solar_fraction: float = _CAL["floor_solar_fraction"]
    infiltration_ach_per_h: float = _CAL["infiltration_ach_per_h"]
    h_out_w_m2k: float = _CAL["h_out_w_m2k"]
    co2_initial_ppm: float = _CAL["co2_initial_ppm"]
    co2_sensor_tau_s: float = _CAL["co2_sensor_tau_s"]

    def to_dict(self) -> dict[str, float]:
        """Parameters as a plain ``dict``."""
        return {k: float(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, values: Mapping[str, float]) -> BestestAirParams:
        """Build from a mapping (unknown keys raise ``ValueError``)."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ValueError(f"unknown BestestAirParams fields: {unknown}")
        return replace(cls(), **{k: float(v) for k, v in values.items()})


def load_calibrated_params(path: Path = PARAMS_PATH) -> BestestAirParams:
    """Calibrated parameters read from ``params.json`` (the priors where the file lacks a value).

    ``load_calibrated_params()`` equals ``BestestAirParams()`` unless the file changed after import.
    """
    return BestestAirParams.from_dict(calibrated_values(path, PRIOR_PARAMS))


@dataclass
class BestestAirState:
    """Mutable simulation state (thermal/CO2 state vector, controller memory)."""

    time_s: float
    x: np.ndarray
    i_hea: float = 0.0
    i_coo: float = 0.0
    cooling_mode: bool = False

    def copy(self) -> BestestAirState:
        """Deep copy."""
        return BestestAirState(self.time_s, self.x.copy(), self.i_hea, self.i_coo, self.cooling_mode)


def _glazing_table() -> tuple[np.ndarray, np.ndarray, float]:
    """Solar transmittance of the double clear glazing vs cos(incidence), and its diffuse value.

    Two 3.175-mm panes (n = 1.526, extinction so that one pane transmits 0.834 at normal
    incidence), Fresnel reflection per polarisation, multiple reflections between panes.
    """
    n = 1.526
    thick = 3.175e-3
    # extinction coefficient chosen for a single-pane normal transmittance of 0.834
    r0 = ((n - 1) / (n + 1)) ** 2
    target = 0.834
    # solve tau = (1-r)^2 a / (1 - r^2 a^2) for a
    lo, hi = 0.5, 1.0
    for _ in range(60):
        a = 0.5 * (lo + hi)
        tau = (1 - r0) ** 2 * a / (1 - r0**2 * a**2)
        lo, hi = (a, hi) if tau < target else (lo, a)
    k_ext = -math.log(a) / thick
    cos_t = np.linspace(1e-4, 1.0, 201)
    th = np.arccos(cos_t)
    sin_r = np.sin(th) / n
    cos_r = np.sqrt(1 - sin_r**2)
    rs = ((cos_t - n * cos_r) / (cos_t + n * cos_r)) ** 2
    rp = ((cos_r - n * cos_t) / (cos_r + n * cos_t)) ** 2
    att = np.exp(-k_ext * thick / cos_r)
    total = np.zeros_like(cos_t)
    for r in (rs, rp):
        t1 = (1 - r) ** 2 * att / (1 - r**2 * att**2)
        r1 = r + (1 - r) ** 2 * r * att**2 / (1 - r**2 * att**2)
        total += 0.5 * t1 * t1 / (1 - r1 * r1)
    # hemispherical (diffuse) transmittance: 2 int tau cos sin dtheta = 2 int tau c dc
    tau_dif = float(2.0 * np.trapezoid(total * cos_t, cos_t))
    return cos_t, total, tau_dif


_GLZ_COS, _GLZ_TAU, _GLZ_TAU_DIF = _glazing_table()


def _cos_incidence(dec: np.ndarray, hour_angle: np.ndarray, lat: float, azimuth: float, vertical: bool) -> np.ndarray:
    """Cosine of the beam incidence angle on a vertical (or horizontal) surface, clipped at 0."""
    sd, cd = np.sin(dec), np.cos(dec)
    sl, cl = math.sin(lat), math.cos(lat)
    if not vertical:
        c = sl * sd + cl * cd * np.cos(hour_angle)
    else:
        ca, sa = math.cos(azimuth), math.sin(azimuth)
        c = -sd * cl * ca + cd * sl * ca * np.cos(hour_angle) + cd * sa * np.sin(hour_angle)
    return np.maximum(c, 0.0)


class BestestAirModel:
    """Time-stepping model of ``bestest_air`` (see module docstring for the equations).

    Parameters
    ----------
    params : BestestAirParams, optional
        Physical parameters; the calibrated ones by default.
    latitude_rad : float
        Site latitude (Denver 39.76 deg).
    """

    N_THERMAL = 5
    N_STATE = 7  # + zone CO2, sensor CO2

    def __init__(self, params: BestestAirParams | None = None, latitude_rad: float = math.radians(39.76)) -> None:
        self.params = load_calibrated_params() if params is None else params
        self.latitude_rad = float(latitude_rad)
        self._build()
        self._disc_cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._modal_cache: dict[float, tuple[tuple[float, ...], np.ndarray]] = {}
        lam, vec = np.linalg.eig(self._a[:5, :5])
        if np.max(np.abs(np.imag(lam))) > 0.0:  # A = C^-1 G (G symmetric) has real eigenvalues
            raise RuntimeError("thermal network with complex modes")
        self._lam = np.real(lam)
        self._v = np.real(vec)
        self._v_inv = np.linalg.inv(self._v)
        self._v_row = tuple(self._v[0].tolist())

    # ------------------------------------------------------------------ model matrices
    def _build(self) -> None:
        p = self.params
        h_in = p.h_in_w_m2k
        h_r_out = 4.0 * 0.9 * _SIGMA * 283.0**3
        h_o = p.h_out_w_m2k + h_r_out
        self._h_o = h_o
        self._h_r_out = h_r_out
        f_ua = p.envelope_conductance_factor
        c_air = _RHO_AIR * _CP_AIR * _VOLUME
        v_inf = p.infiltration_ach_per_h * _VOLUME / 3600.0
        self._v_inf_m3_s = v_inf
        h_aw1 = _A_WALL / (1.0 / h_in + _R_BLOCK / 4.0)
        h_w12 = _A_WALL / (_R_BLOCK / 2.0)
        h_w2o = _A_WALL / (_R_BLOCK / 4.0 + (_R_WALL_INS + 1.0 / h_o) / f_ua)
        h_ar = _A_ROOF / (1.0 / h_in + _R_ROOF_IN / 2.0)
        h_ro = _A_ROOF / (_R_ROOF_IN / 2.0 + (_R_ROOF_INS + 1.0 / h_o) / f_ua)
        h_af = _A_FLOOR / (1.0 / h_in + _R_SLAB / 2.0)
        h_fg = _A_FLOOR / (_R_SLAB / 2.0 + _R_FLOOR_INS)
        h_out = p.u_window_w_m2k * _A_WIN + _RHO_AIR * _CP_AIR * v_inf
        caps = np.array([
            p.air_capacity_factor * c_air,
            p.mass_factor * _A_WALL * _C_BLOCK / 2.0,
            p.mass_factor * _A_WALL * _C_BLOCK / 2.0 + _A_WALL * _C_WALL_LIGHT,
            _A_ROOF * _C_ROOF,
            p.mass_factor * _A_FLOOR * _C_SLAB,
        ])
        n = self.N_STATE
        g = np.zeros((5, 5))

        def link(i: int, j: int, h: float) -> None:
            g[i, j] += h
            g[j, i] += h
            g[i, i] -= h
            g[j, j] -= h

        link(0, 1, h_aw1)
        link(1, 2, h_w12)
        link(0, 3, h_ar)
        link(0, 4, h_af)
        a = np.zeros((n, n))
        a[:5, :5] = g
        a[0, 0] -= h_out
        a[2, 2] -= h_w2o
        a[3, 3] -= h_ro
        a[4, 4] -= h_fg
        a[:5, :5] /= caps[:, None]
        # CO2
        a[5, 5] = -v_inf / _VOLUME
        a[6, 5] = 1.0 / p.co2_sensor_tau_s
        a[6, 6] = -1.0 / p.co2_sensor_tau_s
        # inputs: T_out, T_sa_wall, T_sa_roof, Q_con, Q_rad, Q_sol, n_occ, const(1), Q_hvac
        b = np.zeros((n, 9))
        b[0, 0] = h_out
        b[2, 1] = h_w2o
        b[3, 2] = h_ro
        b[0, 3] = 1.0
        a_opq = _A_WALL + _A_ROOF + _A_FLOOR
        fw, fr, ff = _A_WALL / a_opq, _A_ROOF / a_opq, _A_FLOOR / a_opq
        b[1, 4], b[3, 4], b[4, 4] = fw, fr, ff
        fl = p.floor_solar_fraction
        rest = 1.0 - fl
        b[1, 5] = rest * _A_WALL / (_A_WALL + _A_ROOF)
        b[3, 5] = rest * _A_ROOF / (_A_WALL + _A_ROOF)
        b[4, 5] = fl
        b[4, 7] = h_fg * _T_GROUND_K
        b[:5, :] /= caps[:, None]
        b[0, 8] = 1.0 / caps[0]
        b[5, 6] = _CO2_GEN_PPM_M3_S / _VOLUME
        b[5, 7] = v_inf / _VOLUME * _CO2_OUT_PPM
        self._a = a
        self._b = b
        self.capacities_j_k = caps

    def _discrete(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        key = round(float(dt), 9)
        hit = self._disc_cache.get(key)
        if hit is not None:
            return hit
        n, m = self._b.shape
        big = np.zeros((n + m, n + m))
        big[:n, :n] = self._a * dt
        big[:n, n:] = self._b * dt
        e = expm(big)
        out = (e[:n, :n].copy(), e[:n, n:].copy())
        self._disc_cache[key] = out
        return out

    def _modal(self, dt: float) -> tuple[tuple[float, ...], np.ndarray]:
        """Per-sample recursion in modal coordinates for a step ``dt``.

        Returns ``(ed, gm)``: ``ed`` = 5 thermal-mode factors ``e^(lambda dt)`` followed by the CO2
        factors ``(Phi_CC, Phi_SS, Phi_SC)``; ``gm`` (7, 9) maps the inputs to the 5 modes and the
        two CO2 states.
        """
        key = round(float(dt), 9)
        hit = self._modal_cache.get(key)
        if hit is not None:
            return hit
        if len(self._modal_cache) > 256:  # arbitrary step sizes: keep the cache bounded
            self._modal_cache.clear()
            self._disc_cache.clear()
        phi, gam = self._discrete(dt)
        vinv = self._v_inv
        ed_th = np.exp(self._lam * dt)
        gm = np.zeros((7, 9))
        gm[:5] = vinv @ gam[:5]
        gm[5:] = gam[5:]
        ed = tuple(ed_th.tolist()) + (float(phi[5, 5]), float(phi[6, 6]), float(phi[6, 5]))
        out = (ed, gm)
        self._modal_cache[key] = out
        return out

    # ------------------------------------------------------------------ drivers
    def disturbances(self, time_s: np.ndarray, weather: Mapping[str, np.ndarray]) -> np.ndarray:
        """Input matrix (len(time), 8) without the HVAC column: T_out, T_sa,w, T_sa,r, Q_con, Q_rad, Q_sol, n_occ, 1."""
        p = self.params
        t_out = np.asarray(weather["TDryBul"], dtype=float)
        t_sky = np.asarray(weather["TBlaSky"], dtype=float)
        dni = np.maximum(np.asarray(weather["HDirNor"], dtype=float), 0.0)
        dhi = np.maximum(np.asarray(weather["HDifHor"], dtype=float), 0.0)
        ghi = np.maximum(np.asarray(weather["HGloHor"], dtype=float), 0.0)
        dec = np.asarray(weather["solDec"], dtype=float)
        ha = np.asarray(weather["solHouAng"], dtype=float)
        lat = self.latitude_rad
        rho_g = 0.2
        i_dif_vert = 0.5 * dhi + 0.5 * rho_g * ghi
        alpha = p.solar_absorptance
        # walls: area-weighted absorbed irradiance
        q_wall = np.zeros_like(t_out)
        for area, az in _FACADES:
            q_wall += area * (dni * _cos_incidence(dec, ha, lat, az, True) + i_dif_vert)
        cos_s = _cos_incidence(dec, ha, lat, 0.0, True)
        cos_h = _cos_incidence(dec, ha, lat, 0.0, False)
        i_roof = dni * cos_h + dhi
        eps_hr = 0.9 * self._h_r_out
        h_o = self._h_o
        t_sa_w = t_out + (alpha * q_wall / _A_WALL - eps_hr * 0.5 * (t_out - t_sky)) / h_o
        t_sa_r = t_out + (alpha * i_roof - eps_hr * 1.0 * (t_out - t_sky)) / h_o
        tau_b = np.interp(cos_s, _GLZ_COS, _GLZ_TAU) * (cos_s > 0)
        q_sol = p.solar_transmittance_factor * _A_WIN * (dni * cos_s * tau_b + _GLZ_TAU_DIF * i_dif_vert)
        occ = _occupied(time_s)
        q_con = np.where(occ, _Q_CON[0], _Q_CON[1])
        q_rad = np.where(occ, _Q_RAD[0], _Q_RAD[1])
        n_occ = np.where(occ, 2.0, 0.0)
        return np.column_stack([t_out, t_sa_w, t_sa_r, q_con, q_rad, q_sol, n_occ, np.ones_like(t_out)])

    # ------------------------------------------------------------------ state
    def initial_state(self, time_s: float) -> BestestAirState:
        """State at the start of a simulation: all temperatures 20 degC, zone CO2 initial, sensor 0."""
        x = np.full(self.N_STATE, 293.15)
        x[5] = self.params.co2_initial_ppm
        x[6] = 0.0
        return BestestAirState(float(time_s), x)

    @staticmethod
    def schedule_setpoints(time_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Baseline heating and cooling set points (K) of the thermostat schedule."""
        occ = _occupied(time_s)
        return np.where(occ, 294.15, 288.15), np.where(occ, 297.15, 303.15)

    # ------------------------------------------------------------------ simulation
    def outputs_at_state(
        self, state: BestestAirState, overrides: Mapping[str, float]
    ) -> dict[str, float]:
        """Measurements (non-weather) and inputs in effect at ``state.time_s``."""
        t = np.array([state.time_s])
        t_hea_s, t_coo_s = self.schedule_setpoints(t)
        t_hea = float(overrides.get("con_oveTSetHea_u", t_hea_s[0]))
        t_coo = float(overrides.get("con_oveTSetCoo_u", t_coo_s[0]))
        fan, t_sup, _, _, _ = _control(
            float(state.x[0]), t_hea, t_coo, state.i_hea, state.i_coo, state.cooling_mode,
            float(t_coo_s[0]), overrides.get("fcu_oveFan_u"), overrides.get("fcu_oveTSup_u"), 0.0,
        )
        return self._measure(state.time_s, float(state.x[0]), float(state.x[6]), fan, t_sup, t_hea, t_coo)

    def _measure(
        self, t: float, t_a: float, co2: float, fan: float, t_sup: float, t_hea: float, t_coo: float
    ) -> dict[str, float]:
        m = _FAN_DESIGN_KG_S * fan
        q = m * _CP_AIR * (t_sup - t_a)
        occ = bool(_occupied(np.array([t]))[0])
        return {
            "fcu_reaFloSup_y": m,
            "fcu_reaPCoo_y": max(-q, 0.0) / _COP,
            "fcu_reaPFan_y": float(fan_power_w(fan)),
            "fcu_reaPHea_y": max(q, 0.0) / _ETA_BOILER,
            "zon_reaCO2RooAir_y": co2,
            "zon_reaPLig_y": _P_LIG[0] if occ else _P_LIG[1],
            "zon_reaPPlu_y": _P_PLU[0] if occ else _P_PLU[1],
            "zon_reaTRooAir_y": t_a,
            "con_oveTSetCoo_u": t_coo,
            "con_oveTSetHea_u": t_hea,
            "fcu_oveFan_u": fan,
            "fcu_oveTSup_u": t_sup,
        }

    def run(
        self,
        state: BestestAirState,
        times_s: np.ndarray,
        weather: Mapping[str, np.ndarray],
        overrides: Mapping[str, float],
    ) -> dict[str, np.ndarray]:
        """Advance ``state`` (in place) through the sample times ``times_s`` (> state.time_s).

        Parameters
        ----------
        state : BestestAirState
            State at ``state.time_s``; updated to ``times_s[-1]``.
        times_s : numpy.ndarray
            Increasing sample times (30-s spacing except possibly the last one).
        weather : Mapping[str, numpy.ndarray]
            :data:`PHYSICS_WEATHER` points at ``[state.time_s, *times_s]``.
        overrides : Mapping[str, float]
            ``{"<stem>_u": value}`` of the overridden inputs (already clipped).

        Returns
        -------
        dict[str, numpy.ndarray]
            Non-weather measurements and the four ``_u`` inputs at ``times_s``.
        """
        times = np.asarray(times_s, dtype=float)
        n = times.size
        t_all = np.concatenate([[state.time_s], times])
        dist = self.disturbances(t_all, weather)
        mid = 0.5 * (dist[1:] + dist[:-1])
        dts = np.diff(t_all)
        # modal coordinates of the thermal block: z = V^-1 x, z+ = e^(lambda dt) z + W u + g Q
        ed_u, gm_u = self._modal(SAMPLE_S)
        w = mid @ gm_u[:, :8].T  # (n, 7): 5 thermal modes + 2 CO2 states
        steps = [(ed_u, gm_u[:, 8])] * n
        for j in np.nonzero(np.abs(dts - SAMPLE_S) > 1e-9)[0]:
            ed_j, gm_j = self._modal(float(dts[j]))
            w[j] = gm_j[:, :8] @ mid[j]
            steps[j] = (ed_j, gm_j[:, 8])
        t_hea_s, t_coo_s = self.schedule_setpoints(t_all)
        ov_hea = overrides.get("con_oveTSetHea_u")
        ov_coo = overrides.get("con_oveTSetCoo_u")
        t_hea_a = np.full(n + 1, float(ov_hea)) if ov_hea is not None else t_hea_s
        t_coo_a = np.full(n + 1, float(ov_coo)) if ov_coo is not None else t_coo_s
        ov_fan = overrides.get("fcu_oveFan_u")
        ov_sup = overrides.get("fcu_oveTSup_u")
        ov_fan = None if ov_fan is None else float(ov_fan)
        ov_sup = None if ov_sup is None else float(ov_sup)

        v_row = self._v_row
        z0, z1, z2, z3, z4 = (self._v_inv @ state.x[:5]).tolist()
        c_z, c_s = float(state.x[5]), float(state.x[6])
        i_hea, i_coo, cmode = state.i_hea, state.i_coo, state.cooling_mode
        ta_l = [0.0] * n
        co2_l = [0.0] * n
        fan_l = [0.0] * n
        sup_l = [0.0] * n
        mcp_full = _FAN_DESIGN_KG_S * _CP_AIR
        t_hea_l = t_hea_a.tolist()
        t_coo_l = t_coo_a.tolist()
        t_coo_sl = t_coo_s.tolist()
        dts_l = dts.tolist()
        w_l = w.tolist()
        v0, v1, v2, v3, v4 = v_row
        cache_key = None
        for k in range(n):
            ta = v0 * z0 + v1 * z1 + v2 * z2 + v3 * z3 + v4 * z4
            # control in effect at t_k (reported there), held over [t_k, t_k+1]
            fan, t_sup, i_hea, i_coo, cmode = _control(
                ta, t_hea_l[k], t_coo_l[k], i_hea, i_coo, cmode, t_coo_sl[k], ov_fan, ov_sup, dts_l[k]
            )
            if k > 0:
                fan_l[k - 1] = fan
                sup_l[k - 1] = t_sup
            ed, gh = steps[k]
            if ed is not cache_key:
                cache_key = ed
                e0, e1, e2, e3, e4, e5, e6, e7 = ed
                g0, g1, g2, g3, g4 = gh[:5].tolist()
                g_air = v0 * g0 + v1 * g1 + v2 * g2 + v3 * g3 + v4 * g4
            wk = w_l[k]
            z0 = e0 * z0 + wk[0]
            z1 = e1 * z1 + wk[1]
            z2 = e2 * z2 + wk[2]
            z3 = e3 * z3 + wk[3]
            z4 = e4 * z4 + wk[4]
            c_s = e6 * c_s + e7 * c_z + wk[6]
            c_z = e5 * c_z + wk[5]
            if fan > 0.0:
                mc = mcp_full * fan
                ta_free = v0 * z0 + v1 * z1 + v2 * z2 + v3 * z3 + v4 * z4
                t1 = (ta_free + g_air * mc * (t_sup - 0.5 * ta)) / (1.0 + 0.5 * g_air * mc)
                q_bar = mc * (t_sup - 0.5 * (ta + t1))
                z0 += g0 * q_bar
                z1 += g1 * q_bar
                z2 += g2 * q_bar
                z3 += g3 * q_bar
                z4 += g4 * q_bar
            ta_l[k] = v0 * z0 + v1 * z1 + v2 * z2 + v3 * z3 + v4 * z4
            co2_l[k] = c_s
        fan, t_sup, _, _, cmode = _control(
            ta_l[n - 1], t_hea_l[n], t_coo_l[n], i_hea, i_coo, cmode, t_coo_sl[n], ov_fan, ov_sup, 0.0
        )
        fan_l[n - 1] = fan
        sup_l[n - 1] = t_sup
        x = np.empty(self.N_STATE)
        x[:5] = self._v @ np.array([z0, z1, z2, z3, z4])
        x[5], x[6] = c_z, c_s
        state.x = x
        state.i_hea, state.i_coo, state.cooling_mode = i_hea, i_coo, cmode
        state.time_s = float(times[-1])
        ta_out = np.array(ta_l)
        co2_out = np.array(co2_l)
        fan_out = np.array(fan_l)
        sup_out = np.array(sup_l)
        m = _FAN_DESIGN_KG_S * fan_out
        q = m * _CP_AIR * (sup_out - ta_out)
        occ = _occupied(times)
        return {
            "fcu_reaFloSup_y": m,
            "fcu_reaPCoo_y": np.maximum(-q, 0.0) / _COP,
            "fcu_reaPFan_y": fan_power_w(fan_out),
            "fcu_reaPHea_y": np.maximum(q, 0.0) / _ETA_BOILER,
            "zon_reaCO2RooAir_y": co2_out,
            "zon_reaPLig_y": np.where(occ, _P_LIG[0], _P_LIG[1]),
            "zon_reaPPlu_y": np.where(occ, _P_PLU[0], _P_PLU[1]),
            "zon_reaTRooAir_y": ta_out,
            "con_oveTSetCoo_u": t_coo_a[1:].copy(),
            "con_oveTSetHea_u": t_hea_a[1:].copy(),
            "fcu_oveFan_u": fan_out,
            "fcu_oveTSup_u": sup_out,
        }


def _occupied(time_s: np.ndarray) -> np.ndarray:
    tod = np.mod(time_s, 86400.0)
    return (tod >= 8 * 3600.0) & (tod < 18 * 3600.0)


def _control(
    ta: float,
    t_hea: float,
    t_coo: float,
    i_hea: float,
    i_coo: float,
    cmode: bool,
    t_coo_sched: float,
    ov_fan: float | None,
    ov_sup: float | None,
    dt: float,
) -> tuple[float, float, float, float, bool]:
    """Baseline thermostat at one sample: returns fan, T_sup and the updated PI/hysteresis state.

    PI (reverse or direct acting): ``v = k (e + I)``, ``y = clamp(v, 0, 1)``,
    ``dI/dt = (e + (y - v) / (k Ni)) / Ti``; the integrators advance by ``dt`` after the output
    (explicit while unsaturated, exact exponential relaxation while saturated).
    """
    # hysteresis on the schedule (not the overwritten set point)
    d = ta - t_coo_sched
    if cmode:
        if d < -1.0:
            cmode = False
    elif d > 0.0:
        cmode = True
    e_h = t_hea - ta
    v_h = _PI_K * (e_h + i_hea)
    y_h = 0.0 if v_h < 0.0 else (1.0 if v_h > 1.0 else v_h)
    e_c = ta - t_coo
    v_c = _PI_K * (e_c + i_coo)
    y_c = 0.0 if v_c < 0.0 else (1.0 if v_c > 1.0 else v_c)
    if dt > 0.0:
        # unsaturated: dI/dt = e / Ti (Euler); saturated at y: exact relaxation to I* = e (Ni - 1) + y / k
        if y_h == v_h:
            i_hea += dt / _PI_TI_S * e_h
        else:
            i_star = e_h * (_PI_NI - 1.0) + y_h / _PI_K
            i_hea = i_star + (i_hea - i_star) * math.exp(-dt / (_PI_NI * _PI_TI_S))
        if y_c == v_c:
            i_coo += dt / _PI_TI_S * e_c
        else:
            i_star = e_c * (_PI_NI - 1.0) + y_c / _PI_K
            i_coo = i_star + (i_coo - i_star) * math.exp(-dt / (_PI_NI * _PI_TI_S))
    if ov_fan is None:
        s = y_h + y_c
        fan = 1.0 if s > 1.0 else s
    else:
        fan = ov_fan
    if ov_sup is None:
        t_sup = 297.15 - 12.0 * y_c if cmode else 294.15 + 19.0 * y_h
    else:
        t_sup = ov_sup
    return fan, t_sup, i_hea, i_coo, cmode


class BestestAirPhysics:
    """``CasePhysics`` plug-in of the embedded ``bestest_air`` emulator.

    Parameters
    ----------
    params : BestestAirParams, optional
        Physical parameters (calibrated defaults).

    Notes
    -----
    ``simulate`` returns 30-s samples of every measurement (weather-station outputs from
    ``boundary.weather_measured``) and of the four ``_u`` inputs in effect.
    """

    def __init__(self, params: BestestAirParams | None = None) -> None:

        self.spec = get_spec("bestest_air")
        self.model = BestestAirModel(params)
        self._state: BestestAirState | None = None
        self._cache: WeatherCache | None = None
        self._cache_owner: BoundaryData | None = None
        self._weather_names = tuple(sorted(set(WEATHER_MEASUREMENTS.values()) | set(PHYSICS_WEATHER)))

    @property
    def state(self) -> BestestAirState:
        """Current simulation state (after ``reset``)."""
        if self._state is None:
            raise RuntimeError("call reset() before simulate()")
        return self._state

    def _weather(self, boundary: BoundaryData, times: np.ndarray) -> dict[str, np.ndarray]:
        if self._cache is None or self._cache_owner is not boundary:
            self._cache = WeatherCache(boundary, self._weather_names)
            self._cache_owner = boundary
        return self._cache.at(times)

    def reset(self, start_time_s: float, boundary: BoundaryData | None = None) -> dict[str, float]:
        """Set the initial state (20 degC everywhere, CO2 sensor 0 ppm, controllers at rest) at ``start_time_s``.

        Returns ``time``, every measurement and every ``_u`` input at ``start_time_s``
        (weather-station values from ``boundary``, default the vendored bestest_air data).
        """
        self._state = self.model.initial_state(float(start_time_s))
        out = self.model.outputs_at_state(self._state, {})
        if boundary is None:
            boundary = BoundaryData.for_case("bestest_air")
        wx = self._weather(boundary, np.array([float(start_time_s)]))
        for meas, point in WEATHER_MEASUREMENTS.items():
            out[meas] = float(wx[point][0])
        return {"time": float(start_time_s), **{k: out[k] for k in MEASUREMENTS + INPUTS}}

    def simulate(
        self, t0_s: float, t1_s: float, overrides: Mapping[str, float], boundary: BoundaryData
    ) -> dict[str, np.ndarray]:
        """Advance from ``t0_s`` to ``t1_s``; samples at BOPTEST's storage times (30 s, last at ``t1``).

        Parameters
        ----------
        t0_s, t1_s : float
            Interval (s); ``t0_s`` must be the current state time.
        overrides : Mapping[str, float]
            ``{"<stem>_u": value}`` for the activated inputs (already clipped).
        boundary : cases.boundary.BoundaryData
            Boundary data (weather-station curves).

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
        wx = self._weather(boundary, np.concatenate([[float(t0_s)], times]))
        res = self.model.run(st, times, wx, overrides)
        out: dict[str, np.ndarray] = {"time": times}
        for meas, point in WEATHER_MEASUREMENTS.items():
            out[meas] = wx[point][1:]
        out.update(res)
        return out
