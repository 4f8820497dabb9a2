r"""Delivered thermal power as the planned input of a fan-coil unit (``bestest_air``).

Why
---
BOPTEST's fan-coil imposes the supply temperature ``T_sup`` at the mass flow ``m = f·m_d``
(``f`` the fan signal, ``m_d = 0.55 kg/s``), so the zone receives

.. math::

    Q = f\, m_d\, c_p\, (T_{sup} - T_a)

which is **bilinear** in the two BOPTEST inputs (and in the zone temperature ``T_a``). A linear
ARX model in ``(T_sup, f)`` cannot represent it: fitted on random excitation it predicts heat
from a high ``T_sup`` at zero fan speed, and the QP exploits that (the supply temperature and the
fan chatter between their bounds after each set-point step, and the comfort band is missed).
The building itself is linear in ``Q`` (an RC network), and so are the priced powers:

.. math::

    P_{hea} = \max(Q, 0)/\eta,\qquad P_{coo} = \max(-Q, 0)/\mathrm{COP},\qquad
    P_{fan} = k_f\, f^3 .

Parametrisation
---------------
The planned inputs are the delivered heating and cooling powers ``u = (q_hea, q_coo)`` in kW,
both ``≥ 0`` with ``Q = 1000 (q_hea − q_coo)``. The prediction model then is linear and, for the
powers, exact: ``P_hea[t+1] = 1000 q_hea[t]/η`` and ``P_coo[t+1] = 1000 q_coo[t]/COP`` (the
priced energy of a step is the plan's), and the zone temperature an ARX in ``Q``
(:func:`fit_power_arx`). Both powers are priced, so an optimum never heats and cools at once.
The fan's power, a few watts against kilowatts, enters linearly by its secant at ``f = 0.3``.

Static inverse map (:meth:`FanCoil.signals`), applied to the first planned input: heating runs
at the highest supply temperature and cooling at the lowest, the fan at the flow that delivers
the power at the zone temperature expected over the step ``T̄`` (the mean of the measured and
the predicted one) — the smallest flow, hence the least fan power, and the power least
sensitive to the zone temperature's drift within the step:

.. math::

    T_{sup} = T_{sup,max},\ f = \frac{1000\,q_{hea}}{m_d c_p (T_{sup,max} - \bar T)}
    \quad\text{or}\quad
    T_{sup} = T_{sup,min},\ f = \frac{1000\,q_{coo}}{m_d c_p (\bar T - T_{sup,min})},

clipped to ``f ≤ 1``. The capacity at the measured zone temperature
(:meth:`FanCoil.capacity_kw`) bounds each step's plan, so the plan is deliverable.

Example
-------
>>> fc = FanCoil()
>>> t_sup, fan = fc.signals([2.0, 0.0], 294.15)
>>> round(t_sup - 273.15, 2), round(fan, 3)
(40.0, 0.19)
>>> [round(float(v), 3) for v in fc.delivered_kw(t_sup, fan, 294.15)]
[2.0, 0.0]
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpmpc.arx import ARXModel
from qpmpc.errors import ProblemError

__all__ = ["FanCoil", "POWER_INPUTS", "fit_power_arx"]

#: Names of the virtual inputs (kW delivered to the zone).
POWER_INPUTS = ("fcu_qHea_kW", "fcu_qCoo_kW")


@dataclass(frozen=True)
class FanCoil:
    """Catalogue data of the fan-coil and its BOPTEST signals (defaults: ``bestest_air``, BOPTEST.md §2.1).

    Parameters
    ----------
    supply_input, fan_input : str
        BOPTEST ``_u`` signals of the supply temperature (K) and the normalised fan flow.
    zone_output, heating_output, cooling_output, fan_output : str
        Measurements: zone air temperature (K), heating (gas), cooling (electric) and fan powers (W).
    design_flow_kg_s, cp_j_kgk : float
        ``m_d`` at ``f = 1`` and the air's ``c_p``.
    t_sup_min, t_sup_max : float
        Supply-temperature bounds (K).
    heating_efficiency, cooling_cop : float
        ``η`` of the heater and ``COP`` of the chiller.
    fan_power_w : float
        ``k_f``: fan power at ``f = 1`` (``P_fan = k_f f³``).
    full_flow_at_negative_price : bool
        Where the fan's electricity price is negative, run the fan at full flow with the supply
        temperature that delivers the planned power (consuming is paid; the delivered power is the same):
        :meth:`signals` with ``fan=1``, which :meth:`~qpmpc.loop.formulation.CaseFormulation.input_signals`
        passes when it is given the price.
    """

    supply_input: str = "fcu_oveTSup_u"
    fan_input: str = "fcu_oveFan_u"
    zone_output: str = "zon_reaTRooAir_y"
    heating_output: str = "fcu_reaPHea_y"
    cooling_output: str = "fcu_reaPCoo_y"
    fan_output: str = "fcu_reaPFan_y"
    design_flow_kg_s: float = 0.55
    cp_j_kgk: float = 1006.0
    t_sup_min: float = 285.15
    t_sup_max: float = 313.15
    heating_efficiency: float = 0.9
    cooling_cop: float = 3.0
    fan_power_w: float = 173.04
    full_flow_at_negative_price: bool = False

    def __post_init__(self) -> None:
        for name in ("design_flow_kg_s", "cp_j_kgk", "heating_efficiency", "cooling_cop", "fan_power_w"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ProblemError(f"{name}: expected a positive finite number, got {v!r}")
        if not isinstance(self.full_flow_at_negative_price, bool):
            raise ProblemError(
                f"full_flow_at_negative_price: expected a bool, got {self.full_flow_at_negative_price!r}")
        if not (math.isfinite(self.t_sup_min) and math.isfinite(self.t_sup_max) and self.t_sup_max > self.t_sup_min):
            raise ProblemError(f"t_sup_min, t_sup_max: expected finite bounds with max > min, got "
                               f"{self.t_sup_min!r}, {self.t_sup_max!r}")

    @property
    def mcp_kw_k(self) -> float:
        """``m_d c_p`` in kW/K (heat delivered per K of supply-zone difference at full flow)."""
        return self.design_flow_kg_s * self.cp_j_kgk / 1000.0

    def capacity_kw(self, t_zone: float) -> NDArray[np.float64]:
        """``(2,)`` largest heating and cooling power (kW) at zone temperature ``t_zone`` (K)."""
        t = float(t_zone)
        if not math.isfinite(t):
            raise ProblemError(f"t_zone: expected a finite zone temperature (K), got {t_zone!r}")
        return np.array([max(self.t_sup_max - t, 0.0), max(t - self.t_sup_min, 0.0)]) * self.mcp_kw_k

    def signals(self, q_kw: ArrayLike, t_zone: float, t_zone_end: float | None = None, *,
                fan: float | None = None) -> tuple[float, float]:
        """Return the BOPTEST ``(T_sup, fan)`` delivering ``q_kw = (q_hea, q_coo)`` over one step.

        The step starts at zone temperature ``t_zone`` and is expected to end at ``t_zone_end`` (default: the
        same). The net power ``q_hea − q_coo`` is delivered against the logarithmic mean of the
        supply-zone differences at both ends (:meth:`step_energy_kw`); beyond the capacity the
        fan saturates at 1. With no power the fan stops (``T_sup`` is then the zone temperature,
        clipped to its bounds). With ``fan`` in ``(0, 1]`` the flow is that one and the supply temperature
        delivers the power (the least-flow map where the supply bounds do not allow it).
        """
        q = np.asarray(q_kw, dtype=np.float64).reshape(-1)
        if q.shape != (2,) or not np.isfinite(q).all():
            raise ProblemError(f"q_kw: expected 2 finite powers (heating, cooling kW), got {q.tolist()}")
        t = float(t_zone)
        t1 = t if t_zone_end is None else float(t_zone_end)
        if not (math.isfinite(t) and math.isfinite(t1)):
            raise ProblemError(
                f"t_zone, t_zone_end: expected finite zone temperatures (K), got {t_zone!r}, {t_zone_end!r}")
        net = float(q[0] - q[1])
        if fan is not None:
            f = float(fan)
            if not (math.isfinite(f) and 0.0 < f <= 1.0):
                raise ProblemError(f"fan: expected a flow in (0, 1], got {fan!r}")
            lo, hi = self.t_sup_min, self.t_sup_max

            def gap(ts: float) -> float:
                return float(self.step_energy_kw(ts, f, t, t1)) - net

            if gap(lo) <= 0.0 <= gap(hi):  # the power is monotone in T_sup: bisect for it
                for _ in range(60):
                    mid = 0.5 * (lo + hi)
                    lo, hi = (mid, hi) if gap(mid) < 0.0 else (lo, mid)
                return 0.5 * (lo + hi), f
        if net > 0:
            t_sup = self.t_sup_max
        elif net < 0:
            t_sup = self.t_sup_min
        else:
            return min(max(t, self.t_sup_min), self.t_sup_max), 0.0
        dt = float(self.step_energy_kw(t_sup, 1.0, t, t1)) / self.mcp_kw_k
        if net * dt <= 0:  # the zone is beyond the supply bound: no flow delivers this sign
            return t_sup, 0.0
        return t_sup, min(net / (self.mcp_kw_k * dt), 1.0)

    def delivered_kw(self, t_sup: ArrayLike, fan: ArrayLike, t_zone: ArrayLike) -> NDArray[np.float64]:
        """Return the ``(..., 2)`` heating and cooling powers (kW) that ``(T_sup, fan)`` deliver at ``t_zone``.

        This is the forward map; e.g. for the history of steps the case's own controller acted on.
        """
        q = np.asarray(fan, dtype=np.float64) * self.mcp_kw_k * (np.asarray(t_sup, dtype=np.float64)
                                                                 - np.asarray(t_zone, dtype=np.float64))
        return np.stack([np.maximum(q, 0.0), np.maximum(-q, 0.0)], axis=-1)

    def step_energy_kw(self, t_sup: ArrayLike, fan: ArrayLike, t_start: ArrayLike, t_end: ArrayLike
                       ) -> NDArray[np.float64]:
        """Return the mean net power (kW, heating positive) of steps held at ``(T_sup, fan)``.

        The steps' zone temperature went from ``t_start`` to ``t_end``; the power is ``f m_d c_p`` times the
        logarithmic mean of the supply-zone differences (exact when the zone relaxes exponentially towards ``T_sup``,
        as it does when the fan-coil dominates; the arithmetic mean where the differences are
        close or of opposite signs).
        """
        ts = np.asarray(t_sup, dtype=np.float64)
        a = ts - np.asarray(t_start, dtype=np.float64)
        b = ts - np.asarray(t_end, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = a / b
            lm = np.where((ratio > 0) & (np.abs(ratio - 1.0) > 1e-6), (a - b) / np.log(ratio), 0.5 * (a + b))
        return np.asarray(fan, dtype=np.float64) * self.mcp_kw_k * lm

    @property
    def fan_w_per_kw(self) -> NDArray[np.float64]:
        """``(2,)`` secant of the fan power (W per kW delivered) at ``f = 0.3``.

        Heating and cooling at the supply bounds against a 21 °C / 25 °C zone.
        """
        f = 0.3
        dts = np.array([self.t_sup_max - 294.15, 298.15 - self.t_sup_min])
        return self.fan_power_w * f**3 / (f * self.mcp_kw_k * np.maximum(dts, 1.0))


def fit_power_arx(dataset: Any, outputs: Sequence[str], disturbances: Sequence[str], *,
                  fan_coil: FanCoil | None = None, lags: tuple[int, int, int] = (2, 2, 2),
                  ridge: float = 1e-6, split: str | None = "train") -> ARXModel:
    """ARX model of ``outputs`` with inputs ``(q_hea, q_coo)`` kW (:data:`POWER_INPUTS`).

    The zone temperature's row is fitted by least squares on ``dataset`` (a
    ``surrogates.TrajectoryDataset`` or anything with ``y, u, d, split, output_names,
    input_names, disturbance_names``): with inputs :data:`POWER_INPUTS` (the commanded powers of
    ``surrogates.control_data.generate_power_dataset``) as they are, with BOPTEST's
    ``(T_sup, fan)`` through :meth:`FanCoil.step_energy_kw`; the power rows are the exact static
    maps (``B_0`` only).

    Parameters
    ----------
    dataset : TrajectoryDataset
        Must hold the zone temperature among its outputs, the supply-temperature and fan signals
        among its inputs and ``disturbances`` among its disturbances.
    outputs : sequence of str
        Output order of the model (the zone temperature and any of the three powers).
    disturbances : sequence of str
        Disturbance order of the model (a subset of the dataset's).
    fan_coil : FanCoil, optional
    lags : (p, q, r)
        Lags on outputs, inputs and disturbances.
    ridge : float
        Tikhonov weight relative to the regressors' mean square.
    split : str or None
        Trajectories to fit on (``None``: all).
    """
    fc = FanCoil() if fan_coil is None else fan_coil
    p, q, r = lags
    for v in (p, q, r):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ProblemError(f"lags: expected three positive integers (p, q, r), got {lags!r}")
    outs, dists = tuple(outputs), tuple(disturbances)
    powers = tuple(dataset.input_names) == POWER_INPUTS
    need = [("outputs", fc.zone_output, dataset.output_names)]
    if not powers:
        need += [("inputs", fc.supply_input, dataset.input_names), ("inputs", fc.fan_input, dataset.input_names)]
    for label, name, pool in need:
        if name not in pool:
            raise ProblemError(
                f"dataset: expected {name!r} among its {label} (or inputs {POWER_INPUTS}), got {list(pool)}")
    if fc.zone_output not in outs:
        raise ProblemError(f"outputs: expected the zone temperature {fc.zone_output!r} among them, got {list(outs)}")
    known = {fc.zone_output, fc.heating_output, fc.cooling_output, fc.fan_output}
    bad = [n for n in outs if n not in known]
    if bad:
        raise ProblemError(f"outputs: expected names among {sorted(known)}, got unknown {bad}")
    bad = [n for n in dists if n not in dataset.disturbance_names]
    if bad:
        raise ProblemError(
            f"disturbances: expected names of the dataset's {list(dataset.disturbance_names)}, got {bad}")
    keep = [k for k, s in enumerate(dataset.split) if split is None or s == split]
    if not keep:
        raise ProblemError(f"split: no trajectory labelled {split!r} in the dataset")
    iz = dataset.output_names.index(fc.zone_output)
    if powers:
        isup, ifan = 0, 1
    else:
        isup, ifan = dataset.input_names.index(fc.supply_input), dataset.input_names.index(fc.fan_input)
    idist = [dataset.disturbance_names.index(n) for n in dists]
    rows, target = [], []
    lag = max(p, q, r)
    for k in keep:
        T = np.asarray(dataset.y[k][:, iz])
        if powers:
            qnet = np.asarray(dataset.u[k][:, 0] - dataset.u[k][:, 1])
        else:
            qnet = fc.step_energy_kw(dataset.u[k][:, isup], dataset.u[k][:, ifan], T[:-1], T[1:])
        D = np.asarray(dataset.d[k])[:, idist]
        for t in range(lag - 1, T.size - 1):
            reg = [T[t - i] for i in range(p)] + [qnet[t - j] for j in range(q)]
            reg += [v for kk in range(r) for v in D[t - kk]]
            rows.append(reg + [1.0])
            target.append(T[t + 1])
    X, yv = np.asarray(rows), np.asarray(target)
    good = np.isfinite(X).all(axis=1) & np.isfinite(yv)
    X, yv = X[good], yv[good]
    scale = np.sqrt(np.mean(X**2, axis=0)) + 1e-12
    Xs = X / scale
    lam = ridge * X.shape[0]
    theta = np.linalg.solve(Xs.T @ Xs + lam * np.eye(Xs.shape[1]), Xs.T @ yv) / scale
    ny, nd = len(outs), len(dists)
    A = np.zeros((p, ny, ny))
    B = np.zeros((q, ny, 2))
    C = np.zeros((r, ny, nd))
    e = np.zeros(ny)
    jz = outs.index(fc.zone_output)
    A[:, jz, jz] = theta[:p]
    B[:, jz, 0] = theta[p:p + q]
    B[:, jz, 1] = -theta[p:p + q]
    C[:, jz, :] = theta[p + q:p + q + r * nd].reshape(r, nd)
    e[jz] = theta[-1]
    for j, n in enumerate(outs):
        if n == fc.heating_output:
            B[0, j, 0] = 1000.0 / fc.heating_efficiency
        elif n == fc.cooling_output:
            B[0, j, 1] = 1000.0 / fc.cooling_cop
        elif n == fc.fan_output:
            B[0, j, :] = fc.fan_w_per_kw
    return ARXModel(A, B, C, e)
