"""HVAC of the ``multizone_office_simple_air`` emulator.

Supply fan and duct, VAV boxes, AHU mixing box and coils, terminal reheat (equations: the
docstring of :mod:`cases.emulators.multizone_office_simple_air`).

Functions work on one building or on a batch, as those of :mod:`cases.emulators.multizone.controls`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from cases.emulators.multizone.params import (
    _CP,
    _H_FG,
    _Q_COO_MAX,
    _Q_HEA_AHU_MAX,
    _Q_RH_DES,
    _R_MIN,
    _RHO,
    _T_CHW,
    _T_HW,
    _V_DES,
    _VOL,
    MultizoneParams,
)

_RHO_CP_VOL = tuple(_RHO * _CP * v for v in _VOL)


def _humidity_ratio(t_dew_k: np.ndarray | float) -> np.ndarray:
    """Humidity ratio (kg/kg) at the dew point ``t_dew_k`` and 101325 Pa (Magnus formula)."""
    tc = np.asarray(t_dew_k, dtype=float) - 273.15
    p_v = 611.2 * np.exp(17.62 * tc / (243.12 + tc))
    return 0.622 * p_v / (101325.0 - p_v)


def fan_and_boxes(ops, p: MultizoneParams, y_dam, dp_set, fan_sched, ov: Mapping[str, float | np.ndarray]):
    """Supply fan, duct and VAV boxes: returns ``(y_fan, dp, fan_on, vz)``.

    These are the fan speed, the duct pressure (Pa), whether the fan runs and the 5 zone supply
    flows (m3/s).
    """
    W = ops.where
    dp_n = p.dp_nominal_pa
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

    def dp_of_fan(y):
        yy = y * y * dp0
        dp_d = yy / (1.0 + ks * s_coef * s_coef)
        if dp_c <= 0.0:
            return dp_d
        # dp + ks (a + l dp)^2 = y^2 dp0 (root > dp_c exactly when dp_d > dp_c)
        c_q = yy - ks * a_ov * a_ov
        b_q = 1.0 + 2.0 * ks * a_ov * l_ov
        dp_i = 2.0 * c_q / (b_q + ops.sqrt_pos(b_q * b_q + 4.0 * ks * l_ov * l_ov * c_q))
        return W(dp_d > dp_c, dp_i, dp_d)

    fan_ov = ov.get("hvac_oveAhu_yFan_u")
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
    return y_fan, dp, fan_on, vz


def return_air(ops, vz, ta, co2, t_mean):
    """Return air: ``(v_tot, t_ret, c_ret)``.

    Total flow m3/s, temperature K, CO2 ppm; the zone means when nothing flows.
    """
    W = ops.where
    div = ops.div
    v_tot = vz[0] + vz[1] + vz[2] + vz[3] + vz[4]
    flow = v_tot > 1e-9
    t_ret = W(flow, div(vz[0] * ta[0] + vz[1] * ta[1] + vz[2] * ta[2] + vz[3] * ta[3]
                        + vz[4] * ta[4], v_tot), t_mean)
    c_ret = W(flow, div(vz[0] * co2[0] + vz[1] * co2[1] + vz[2] * co2[2] + vz[3] * co2[3]
                        + vz[4] * co2[4], v_tot),
              (co2[0] + co2[1] + co2[2] + co2[3] + co2[4]) / 5.0)
    return v_tot, t_ret, c_ret


def ahu(ops, p: MultizoneParams, st, ov: Mapping[str, float | np.ndarray], baseline, m_tot, fan_on,
        t_out, t_ret, w_out, lat_gain, decays, commit: bool):
    """AHU mixing box and coils from the C3 signals ``baseline = (y_hea, y_oa, y_coo)`` and overrides.

    Returns ``(signals, f_oa, t_mix, t_sup, q_hea, q_coo, q_lat_coil)`` with ``signals =
    (y_hea, y_oa, y_ret, y_coo, y_pum_hea, y_pum_coo)`` in effect; ``t_sup`` is the lagged supply
    temperature (K), the coil loads (W) are the static water-side ones.
    """
    W = ops.where
    div = ops.div
    ov_get = ov.get
    y_hea_b, y_oa_b, y_coo_b = baseline
    g_oa = p.oa_damper_gain
    mflow = m_tot > 1e-9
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
    signals = (y_hea, y_oa, y_ret, y_coo, y_pum_hea, y_pum_coo)
    return signals, f_oa, t_mix, t_sup, q_hea, q_coo, q_lat_coil


def terminal_units(ops, p: MultizoneParams, st, vz, y_rh, t_sup, ta, t_out, wind, decays,
                   commit: bool):
    """Terminal reheat and infiltration: returns ``(q_zone, t_dis, q_rh_tot)``.

    These are the 5 zone heat inputs ``Q_hvac + Q_inf`` (W), the 5 discharge temperatures (K) and
    the total reheat (W).
    """
    W = ops.where
    div = ops.div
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
    return q_zone, t_dis, q_rh_tot
