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
  coil load is cut, the supply air warms); distribution pumps ``P = V_w 45 kPa / 0.49`` with
  ``V_w = Q / (rho_w c_w dT_w)``;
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
  heating"): PI (``k = 0.1, Ti = 120 s``, back-calculation anti-windup) for cooling ``y_c``
  (``Ni = 0.9``) and heating ``y_h`` (``Ni = 10``, BOPTEST's ``conHea``: while the zone is
  above its heating set point the integrator winds well below zero, so the reheat comes late
  after the morning start); ``r_min = max(1.5 V_oa / V_des, 0.15)``, ``r_hea = 0.3``. Default
  (``heating_flow_hysteresis_k`` = 0): airflow ratio ``r = max(r_min + (1 - r_min) y_c,
  r_hea)`` while ``y_h > 0``, else ``r_min + (1 - r_min) y_c``. With
  ``heating_flow_hysteresis_k`` = ``dT`` > 0 (BOPTEST's logic, ``dT`` = 0.5 K):
  ``r = r_b + (1 - r_b) y_c`` with ``r_b = r_hea`` while a heating-airflow flag is on, else
  ``r_min``; the flag is a hysteresis on ``T_set,hea - T_a``, on above 0, off below ``-dT``
  (BOPTEST's ``results_set_scenario``: the south box drops 0.30 -> 0.174 when the zone passes
  20.5 degC and returns to 0.30 below 20.0 degC; the other boxes stay at 0.30 all occupied
  day at 20.0 degC with the valve near 0). Reheat valve ``y_rh = max((y_h - s) / (1 - s),
  0)`` (``s = reheat_valve_start``, hand-set 0.1; 0: ``y_rh = y_h``), held at 0 in the warm-up,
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

Code layout (package :mod:`cases.emulators.multizone`): ``params`` (point names, geometry,
constants, :class:`MultizoneParams`), ``controls`` (mode selector, C1-C3), ``hvac`` (fan, duct,
boxes, AHU, reheat), ``plant`` (heat pump, chiller, pumps, fan power), ``model`` (state, thermal
network, CO2, the sample loop); this module holds the ``CasePhysics`` plug-in and the batch.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from cases.boundary import BoundaryData
from cases.emulators._common import WeatherCache
from cases.emulators.base import sample_times
from cases.emulators.multizone.model import MultizoneModel, MultizoneState
from cases.emulators.multizone.params import (
    _PHYSICS_WEATHER,
    CASE,
    CHILLER_TABLE_PATH,
    INPUTS,
    MEASUREMENTS,
    PARAMS_PATH,
    PRIOR_PARAMS,
    ROW,
    WEATHER_MEASUREMENTS,
    ZONES,
    MultizoneParams,
    load_calibrated_params,
)
from cases.emulators.multizone.plant import chiller_cop, chiller_eir
from cases.specs import get_spec

__all__ = [
    "CHILLER_TABLE_PATH",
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

# the chiller curve's examples, run by doctest with this module's
__test__ = {"chiller_eir": chiller_eir, "chiller_cop": chiller_cop}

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
        """Return buildings of these parameters simulated in lockstep (:class:`MultizoneBatch`)."""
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
        """Set the initial state at ``start_time_s``; return every measurement and ``_u`` input there."""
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
        """Set the initial states at ``start_times_s`` ``(B,)``; return the ``(B, 72)`` outputs there.

        The columns are :data:`ROW`.
        """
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
        t0 = np.asarray(st.time_s)  # a batch state holds (B,) arrays
        t1 = np.broadcast_to(np.asarray(t1_s, dtype=float), t0.shape)
        if not np.all(np.isfinite(t1) & (t1 > t0)):
            raise ValueError(f"t1_s: expected finite times after the current ones {st.time_s}, "
                             f"received {t1}")
        per = [sample_times(a, b) for a, b in zip(t0.tolist(), t1.tolist())]
        if len({p.size for p in per}) != 1:
            raise ValueError("t1_s: the spans give the buildings different numbers of samples "
                             f"({sorted({p.size for p in per})})")
        times = np.stack(per)
        t_all = np.concatenate([t0[:, None], times], axis=1)
        rows = self.model.run_batch(st, times, self._weather(t_all), self._gains(t_all),
                                    overrides)
        return times, rows
