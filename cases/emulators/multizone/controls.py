"""Baseline control of the ``multizone_office_simple_air`` emulator.

The mode selector, the zone loops (C1), the duct-pressure reset (C2) and the supply-air loop (C3)
(equations: the docstring of :mod:`cases.emulators.multizone_office_simple_air`).

Every function works on one building (``ops`` = :class:`~cases.emulators.multizone.ops._FloatOps`)
or on a batch (``_ArrayOps``: ``(B,)`` arrays); ``st`` is the
:class:`~cases.emulators.multizone.model.MultizoneState`, whose controller memory is updated
only when ``commit``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from cases.emulators.multizone.params import _CAP, _R_HEA_MAX, _R_MIN, MultizoneParams

# baseline controller
_PI_K = 0.1
_PI_TI = 120.0
_PI_NI = 0.9
#: anti-windup ``Ni`` of the zone heating loop: BOPTEST's ``RoomVAV`` builds ``conHea`` as a CDL
#: ``PID`` with ``Ni = 10`` (``conCoo`` keeps the default 0.9)
_PI_NI_HEA = 10.0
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
# point names, built once
_KEY_HEA = tuple(f"hvac_oveZonSup{c}_TZonHeaSet_u" for c in _CAP)
_KEY_COO = tuple(f"hvac_oveZonSup{c}_TZonCooSet_u" for c in _CAP)
_KEY_DAM = tuple(f"hvac_oveZonAct{c}_yDam_u" for c in _CAP)
_KEY_RH = tuple(f"hvac_oveZonAct{c}_yReaHea_u" for c in _CAP)
# mode tables (index: _OCC, _OFF, _SETBACK, _SETUP, _WARMUP, _PRECOOL)
_HEA_BY_MODE = (293.15, 285.15, 285.15, 285.15, 293.15, 285.15)
_COO_BY_MODE = (297.15, 303.15, 303.15, 303.15, 303.15, 297.15)
_TSUP_BY_MODE = (285.15, 285.15, 308.15, 308.15, 308.15, 285.15)
_ECON_BY_MODE = (True, False, False, True, False, True)
_REHEAT_BY_MODE = (True, True, False, False, False, True)


def _pi(ops, e, i, dt, decay, commit, ni=_PI_NI):
    """LimPID-like PI: output ``clamp(k (e + I), 0, 1)``, integrator after ``dt`` when ``commit``.

    Anti-windup gain ``1 / ni``, factor ``decay = exp(-dt / (ni Ti))``.
    """
    v = _PI_K * (e + i)
    y = ops.clip(v, 0.0, 1.0)
    if commit:
        i_star = e * (ni - 1.0) + y / _PI_K
        i = ops.where(y == v, i + dt / _PI_TI * e, i_star + (i - i_star) * decay)
    return y, i


def select_mode(ops, st, t, ta, t_out, commit: bool):
    """Operating mode at time ``t`` from the zone temperatures ``ta`` (list of 5).

    Returns ``(mode, mode0, held, t_mean)``: the new mode, the mode before this sample, the time
    (s) the previous mode has been held and the mean zone temperature (K).
    """
    W = ops.where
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
    return new, mode0, held, t_mean


def zone_loops(ops, p: MultizoneParams, st, ta, mode, ov: Mapping[str, float | np.ndarray], dt, decays,
               commit: bool):
    """C1: the cooling and heating PI of each zone, its airflow set point and reheat signal.

    Returns ``(t_hea, t_coo, r_set, y_rh)`` (lists of 5): the heating and cooling set points in
    effect (K), the airflow ratio set points and the baseline reheat valve signals (the
    override of ``yReaHea`` is applied by :func:`duct_pressure`).
    """
    W = ops.where
    hea_s = ops.take(_HEA_BY_MODE, mode)
    coo_s = ops.take(_COO_BY_MODE, mode)
    reheat_mode = ops.take(_REHEAT_BY_MODE, mode)
    ov_get = ov.get
    y_rh = [0.0] * 5
    r_set = [0.0] * 5
    t_hea = [0.0] * 5
    t_coo = [0.0] * 5
    i_coo = st.i_coo
    i_hea = st.i_hea
    dec = decays[0] if commit else None
    dec_h = decays[4] if commit else None
    y_v0 = p.reheat_valve_start
    hys = -p.heating_flow_hysteresis_k
    hea_flow = st.hea_flow
    for z in range(5):
        th = ov_get(_KEY_HEA[z], hea_s)
        tc = ov_get(_KEY_COO[z], coo_s)
        t_hea[z] = th
        t_coo[z] = tc
        yc, ic = _pi(ops, ta[z] - tc, i_coo[z], dt, dec, commit)
        yh, ih = _pi(ops, th - ta[z], i_hea[z], dt, dec_h, commit, _PI_NI_HEA)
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
    return t_hea, t_coo, r_set, y_rh


def duct_pressure(ops, p: MultizoneParams, st, r_set, y_rh, mode0, held, fan_sched,
                  ov: Mapping[str, float | np.ndarray], dt, commit: bool):
    """C2: the duct-pressure set point and the damper signals.

    Applies the damper and reheat overrides (``y_rh`` is updated in place). Returns
    ``(dp_set, y_dam)``.
    """
    W = ops.where
    ov_get = ov.get
    y_dam = [0.0] * 5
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
    return ov_get("hvac_oveAhu_dpSet_u", dp_set_b), y_dam


def supply_air_loop(ops, p: MultizoneParams, st, tsup_set, m_tot, mode, fan_on, y_fan,
                    econ_mode, t_out, t_ret, dt, decays, commit: bool):
    """C3: the supply-temperature PI and its split into heating valve, economiser and cooling valve.

    Returns the baseline signals ``(y_hea, y_oa, y_coo)`` (before any override).
    """
    W = ops.where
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
    return y_hea_b, y_oa_b, y_coo_b


def decays(params: MultizoneParams, dt: float) -> tuple[float, float, float, float, float]:
    """Return the anti-windup and lag factors of one control step ``dt``.

    These are the anti-windup factors ``exp(-dt / (Ni Ti))`` of the zone cooling loops and the
    supply loop, the lag factors ``1 - exp(-dt / tau)`` of the AHU coil and the reheat (1: static),
    and the anti-windup factor of the zone heating loops.
    """
    tau = params.coil_time_constant_s
    lag = 1.0 - math.exp(-dt / tau) if tau > 0.0 else 1.0
    tau = params.reheat_time_constant_s
    lag_rh = 1.0 - math.exp(-dt / tau) if tau > 0.0 else 1.0
    return (math.exp(-dt / (_PI_NI * _PI_TI)), math.exp(-dt / (_PI_NI * _C3_TI)), lag,
            lag_rh, math.exp(-dt / (_PI_NI_HEA * _PI_TI)))
