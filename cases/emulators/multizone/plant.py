"""Plant of the ``multizone_office_simple_air`` emulator.

Heat pump, chiller (BOPTEST's York YCAL0033EE ElectricEIR curve), distribution and coil pumps,
supply fan power (equations: the docstring of :mod:`cases.emulators.multizone_office_simple_air`).
"""

from __future__ import annotations

import json

import numpy as np

from cases.emulators.multizone.params import (
    _COIL_FLOW_CHW,
    _COIL_FLOW_HW,
    _CP_W,
    _DP_PUMP,
    _DT_CHW,
    _DT_HW,
    _ETA_FAN,
    _ETA_PUMP,
    _RHO_W,
    _T_CHW,
    _T_HW,
    CHILLER_TABLE_PATH,
    MultizoneParams,
)


def _chiller_input_coefficients() -> tuple[float, ...]:
    """Return the coefficients of ``1 / COP = EIR_T(x1, x2) / COP_nom``, a biquadratic in degC.

    It goes through the chiller's full-load table (``EIR_T = COP_nom p / -q``, normalised to 1 at
    the record's nominal point).

    Least squares over the 4 x 4 table; the table itself is such a biquadratic (largest residual
    3e-5 against ``EIR_T`` values of 0.7-1.7, the rounding of its powers to 1 W).
    """
    try:
        tab = json.loads(CHILLER_TABLE_PATH.read_text())
    except (OSError, ValueError) as exc:  # a broken installation, not user input
        raise RuntimeError(f"chiller table {CHILLER_TABLE_PATH} (vendored with the package) "
                           f"could not be read: {exc}") from exc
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


def plant(ops, p: MultizoneParams, q_hea, q_rh_tot, q_coo, q_lat_coil, t_out, t_mix, t_sup,
          v_tot, dp, y_pum_coo, y_pum_hea):
    """Plant and fan powers, flows and water temperatures: the first 17 values of an output row.

    These are ``chi_reaFloSup_y`` .. ``hvac_reaAhu_THeaCoiSup_y``, in the order of ``_PHYS``.
    """
    W = ops.where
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
    return (
        v_chw, p_chi, v_chw * _DP_PUMP / _ETA_PUMP,
        _T_CHW + W(q_chi > 0.0, _DT_CHW, 0.0), _T_CHW,
        v_hw, p_hp, v_hw * _DP_PUMP / _ETA_PUMP, _T_HW - W(q_hp > 0.0, _DT_HW, 0.0), _T_HW,
        p_fan, p.pump_cooling_coil_w * y_pum_coo, p.pump_heating_coil_w * y_pum_hea,
        tcc_ret, tcc_sup, thc_ret, thc_sup,
    )
