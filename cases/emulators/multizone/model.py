"""Time-stepping model of the ``multizone_office_simple_air`` emulator.

The state, the linear thermal network (exact ZOH per sample), CO2 and the sample loop that calls
the control, HVAC and plant functions (equations: the docstring of
:mod:`cases.emulators.multizone_office_simple_air`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import cast

import numpy as np
from scipy.linalg import expm

from cases.emulators.base import SAMPLE_S
from cases.emulators.multizone.controls import (
    _C3_I_RESET,
    _ECON_BY_MODE,
    _OFF,
    _TSUP_BY_MODE,
    decays,
    duct_pressure,
    select_mode,
    supply_air_loop,
    zone_loops,
)
from cases.emulators.multizone.hvac import (
    _humidity_ratio,
    ahu,
    fan_and_boxes,
    return_air,
    terminal_units,
)
from cases.emulators.multizone.ops import _ArrayOps, _FloatOps
from cases.emulators.multizone.params import (
    _ALPHA_WALL,
    _AREA,
    _CO2_GEN,
    _CO2_OUT,
    _CP,
    _FACADES,
    _H_IN,
    _H_O,
    _H_R_OUT,
    _HEIGHT,
    _RHO,
    _SHGC,
    _VOL,
    _WWR,
    CASE,
    INPUTS,
    ROW,
    ZONES,
    MultizoneParams,
    load_calibrated_params,
)
from cases.emulators.multizone.plant import plant

_ROW = ROW
_LAT_POINTS = tuple(f"InternalGainsLat[{zn}]" for zn in ZONES)


@dataclass
class MultizoneState:
    """Mutable simulation state: thermal vector, CO2, humidity and controller memory.

    One building holds floats (``x``: ``(14,)``); a batch of ``B`` buildings
    (:class:`MultizoneBatch`) holds ``(B,)`` arrays in the same fields (``x``: ``(B, 14)``);
    the per-zone fields are lists of 5 such values.
    """

    time_s: float | np.ndarray
    x: np.ndarray
    co2: list
    w_sup: float | np.ndarray = 0.006
    i_coo: list = field(default_factory=lambda: [0.0] * 5)
    i_hea: list = field(default_factory=lambda: [0.0] * 5)
    mode: int | np.ndarray = _OFF
    mode_since_s: float | np.ndarray = 0.0
    i_sup: float | np.ndarray = _C3_I_RESET
    t_sup: float | np.ndarray = 293.15
    warmup_done_day: float | np.ndarray = -1
    dt_coil: float | np.ndarray = 0.0
    y_rh_act: list = field(default_factory=lambda: [0.0] * 5)
    hea_flow: list = field(default_factory=lambda: [0.0] * 5)
    dp_reset: float | np.ndarray = 410.0

    def copy(self) -> MultizoneState:
        """Deep copy."""
        c = _copy_value
        return MultizoneState(c(self.time_s), self.x.copy(), [c(v) for v in self.co2],
                              c(self.w_sup), [c(v) for v in self.i_coo],
                              [c(v) for v in self.i_hea], c(self.mode), c(self.mode_since_s),
                              c(self.i_sup), c(self.t_sup), c(self.warmup_done_day),
                              c(self.dt_coil), [c(v) for v in self.y_rh_act],
                              [c(v) for v in self.hea_flow], c(self.dp_reset))


def _copy_value(v):
    return v.copy() if isinstance(v, np.ndarray) else v


def _cos_incidence(dec: np.ndarray, hour_angle: np.ndarray, lat: float,
                   azimuth: float) -> np.ndarray:
    """Cosine of the beam incidence on a vertical surface of azimuth ``azimuth`` (clipped at 0)."""
    sd, cd = np.sin(dec), np.cos(dec)
    sl, cl = math.sin(lat), math.cos(lat)
    ca, sa = math.cos(azimuth), math.sin(azimuth)
    c = -sd * cl * ca + cd * sl * ca * np.cos(hour_angle) + cd * sa * np.sin(hour_angle)
    return np.maximum(c, 0.0)


def _co2_next(co2, vz, c_sup, dt, vinf, v_iz, occ):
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
        #: heat capacities (J/K) of the 14 thermal states (zone air, internal mass, walls)
        self.capacities_j_k = cap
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
        for f, (_zone, _length, az) in enumerate(_FACADES):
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
    def _evaluate(self, ops, st: MultizoneState, t, t_out, w_out, wind, lat_gain,
                  ov: Mapping[str, float | np.ndarray], dt, decays, commit: bool):
        """Baseline control and HVAC at the state ``st`` at time ``t``.

        ``ops`` is :class:`_FloatOps` (one building: floats) or :class:`_ArrayOps` (a batch:
        ``(B,)`` arrays in every argument and state field). Returns the output row (a tuple of
        the 72 values of :data:`ROW`), the zone heat inputs ``Q_hvac + Q_inf`` (W), the zone
        supply flows (m3/s) and the supply CO2 (ppm); updates the controller memory of ``st``
        over ``dt`` (> 0; ``decays``: the anti-windup factors of the zone and supply loops)
        when ``commit``.
        """
        p = self.params
        x = st.x
        ta: list[float] | list[np.ndarray]
        if ops.batched:
            ta = [x[:, 0], x[:, 1], x[:, 2], x[:, 3], x[:, 4]]
        else:
            ta = [float(x[0]), float(x[1]), float(x[2]), float(x[3]), float(x[4])]
        mode, mode0, held, t_mean = select_mode(ops, st, t, ta, t_out, commit)
        fan_sched = mode != _OFF
        t_hea, t_coo, r_set, y_rh = zone_loops(ops, p, st, ta, mode, ov, dt, decays, commit)
        dp_set, y_dam = duct_pressure(ops, p, st, r_set, y_rh, mode0, held, fan_sched, ov, dt,
                                      commit)
        y_fan, dp, fan_on, vz = fan_and_boxes(ops, p, y_dam, dp_set, fan_sched, ov)
        co2 = st.co2
        v_tot, t_ret, c_ret = return_air(ops, vz, ta, co2, t_mean)
        m_tot = _RHO * v_tot
        tsup_set = ov.get("hvac_oveAhu_TSupSet_u", ops.take(_TSUP_BY_MODE, mode))
        baseline = supply_air_loop(ops, p, st, tsup_set, m_tot, mode, fan_on, y_fan,
                                   ops.take(_ECON_BY_MODE, mode), t_out, t_ret, dt, decays,
                                   commit)
        signals, f_oa, t_mix, t_sup, q_hea, q_coo, q_lat_coil = ahu(
            ops, p, st, ov, baseline, m_tot, fan_on, t_out, t_ret, w_out, lat_gain, decays,
            commit)
        y_hea, y_oa, y_ret, y_coo, y_pum_hea, y_pum_coo = signals
        q_zone, t_dis, q_rh_tot = terminal_units(ops, p, st, vz, y_rh, t_sup, ta, t_out, wind,
                                                 decays, commit)
        c_sup = f_oa * _CO2_OUT + (1.0 - f_oa) * c_ret
        row = plant(ops, p, q_hea, q_rh_tot, q_coo, q_lat_coil, t_out, t_mix, t_sup, v_tot, dp,
                    y_pum_coo, y_pum_hea) + (
            t_mix, t_ret, t_sup,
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

    def _decays(self, dt: float) -> tuple[float, float, float, float, float]:
        """:func:`cases.emulators.multizone.controls.decays` of these parameters."""
        return decays(self.params, dt)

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
        for j in np.nonzero(np.abs(dts - SAMPLE_S) > 1e-9)[0]:
            phi_j, gd_j, gq_j = self._discrete(float(dts[j]))
            w[j] = gd_j @ mid[j]
            special[int(j)] = (phi_j, gq_j)
        t_out_l = weather["TDryBul"].tolist()
        w_out_l = _humidity_ratio(weather["TDewPoi"]).tolist()
        wind_l = weather["winSpe"].tolist()
        lat = cast(np.ndarray, sum(gains[g] for g in _LAT_POINTS))  # arrays, _LAT_POINTS is not empty
        lat_l = lat.tolist()
        occ = [(gains[g] / 80.0 * _CO2_GEN).tolist() for g in _LAT_POINTS]
        t_l = t_all.tolist()
        dts_l = dts.tolist()
        rows: list[tuple[float, ...]] = []
        x = state.x
        v_iz = self.params.interzone_w_k / (_RHO * _CP)
        inf_base = self.params.infiltration_ach_per_h / 3600.0 / 4.0
        inf_co2 = inf_base * self.params.co2_infiltration_factor
        v_iz_co2 = v_iz * self.params.co2_interzone_factor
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
            state.co2 = _co2_next(state.co2, vz, c_sup, dt, inf_co2 * wind_l[k], v_iz_co2,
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
        """Return the non-weather measurements and inputs in effect at ``state.time_s``.

        One building; weather and gains are given as one-element arrays at that time.
        """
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
        t0 = np.asarray(state.time_s)  # a batch state holds (B,) arrays
        b = t0.shape[0]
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
        t_all = np.concatenate([t0[:, None], times], axis=1)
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
        lat = cast(np.ndarray, sum(gains[g] for g in _LAT_POINTS))  # arrays, _LAT_POINTS is not empty
        occ = [gains[g] / 80.0 * _CO2_GEN for g in _LAT_POINTS]
        rows = np.empty((n, b, _N_ROW))
        v_iz = self.params.interzone_w_k / (_RHO * _CP)
        inf_base = self.params.infiltration_ach_per_h / 3600.0 / 4.0
        inf_co2 = inf_base * self.params.co2_infiltration_factor
        v_iz_co2 = v_iz * self.params.co2_interzone_factor
        ev = self._evaluate
        ops = _ArrayOps
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for k in range(n):
                dt = dts[:, k]
                # the factors of the one-building path (libm exp), per building only where the
                # sample lengths differ
                decays: tuple[float | np.ndarray, ...]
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
                state.co2 = _co2_next(state.co2, vz, c_sup, dt, inf_co2 * wind[:, k], v_iz_co2,
                                      [o[:, k] for o in occ])
                state.time_s = t_all[:, k + 1].copy()
            row, _, _, _ = ev(ops, state, t_all[:, n], t_out[:, n], w_out[:, n], wind[:, n],
                              lat[:, n], ov, np.zeros(b), None, False)
            _fill_row(rows[n - 1], row)
        return rows

    def outputs_at_batch_state(self, state: MultizoneState, weather: Mapping[str, np.ndarray],
                               gains: Mapping[str, np.ndarray]) -> np.ndarray:
        """Return :meth:`outputs_at_state` (no override) of a batch: ``(B, 72)`` (columns :data:`ROW`).

        Weather and gains are given as ``(B, 1)`` arrays.
        """
        b = np.shape(state.time_s)[0]  # a batch state holds (B,) arrays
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
