r"""MPC formulation of a BOPTEST case from its spec (docs/design.md §3, §6, §7).

A :class:`CaseFormulation` maps the case's signals onto the canonical problem:

* inputs ``u``: the spec's MPC inputs (paper: ``bestest_air`` supply temperature and fan speed),
  hard boxes from BOPTEST's input bounds;
* outputs ``y``: what the surrogate predicts (zone temperatures, priced powers, ...);
* disturbances ``d``: BOPTEST forecast points (weather, gains, occupancy) and, when the model
  takes them, the derived clock signals ``tod_sin``, ``tod_cos`` of :mod:`cases.clock`
  (sin/cos of :math:`2\pi (t \bmod 86400)/86400`, ``t`` the start time of each step of the
  horizon, from the forecast's ``time``), which are computed, never requested;
* cost per step ``t`` (currency):

  .. math::

      \sum_{k \in \text{powers}} \pi_k[t]\,\frac{\Delta t}{3.6\cdot 10^6}\, y_k[t+1]
      + \Delta u^\top R\,\Delta u
      + \sum_{z} \gamma\, s_z[t] + \tfrac12 \rho\, s_z[t]^2

  with ``π_k`` the price forecast of the power's source (``PriceElectricPower<Scenario>`` or
  ``PriceGasPower``, currency/kWh), ``y_k`` in W, ``R = w_move·diag(1/range²)`` (one full-range move
  costs ``w_move``), comfort slacks ``s_z`` on the zone temperatures against the
  ``LowerSetp/UpperSetp`` forecasts (K) shrunk by a margin, and further slacked floors ``y_k ≥ 0``
  on every priced power (a learned power model may predict negative power, which would otherwise
  be a free gain) and the spec's constant output bounds (multizone supply-air temperature).

The comfort and floor bounds of output ``y[t+1]`` are those at time ``t+1`` (the end of step
``t``); prices and disturbances at time ``t``. One forecast of ``N+1`` points at the control step
therefore serves a step.

Example
-------
>>> from qpmpc.loop.formulation import formulate
>>> f = formulate("bestest_air", outputs=("zon_reaTRooAir_y", "fcu_reaPCoo_y", "fcu_reaPFan_y", "fcu_reaPHea_y"),
...               disturbances=("TDryBul", "HGloHor"))
>>> f.inputs, f.horizon, f.step_s
(('fcu_oveTSup_u', 'fcu_oveFan_u'), 10, 900.0)
>>> [s.output for s in f.soft]
['zon_reaTRooAir_y', 'fcu_reaPCoo_y', 'fcu_reaPFan_y', 'fcu_reaPHea_y']
>>> f.price_points
('PriceElectricPowerConstant', 'PriceElectricPowerConstant', 'PriceGasPower')
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpmpc.arx import ARXModel
from qpmpc.errors import ProblemError
from qpmpc.problem import MPCProblem, StepData

__all__ = ["ActuatorMap", "CaseFormulation", "SoftBound", "Weights", "formulate"]

_PRICE_SUFFIX = {"constant": "Constant", "dynamic": "Dynamic", "highly_dynamic": "HighlyDynamic"}
_J_PER_KWH = 3.6e6


def _positive(name: str, v: object, allow_zero: bool = True) -> float:
    if (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0
            or (v == 0 and not allow_zero)):
        want = "a non-negative" if allow_zero else "a positive"
        raise ProblemError(f"{name}: expected {want} finite number, got {v!r}")
    return float(v)


@dataclass(frozen=True)
class Weights:
    """Objective weights (currency units of the price forecasts).

    Parameters
    ----------
    comfort : float
        ``γ``, L1 comfort penalty per K of violation per step (e.g. €/(K·step)).
    comfort_quadratic : float
        ``ρ``, L2 comfort penalty per K² per step.
    comfort_margin_K : float
        The comfort band is shrunk by this much on each side (model error allowance); a band
        narrower than twice the margin is shrunk to its midpoint.
    comfort_margin_upper_K : float, optional
        A different margin below the upper bound (default ``comfort_margin_K`` on both sides).
    move : float
        Cost of one full-range input change (``R = move·diag(1/range²)``).
    power_floor : float
        Penalty per W of predicted negative power, as a multiple of the largest price
        coefficient of the horizon (so it always exceeds what negative power would earn).
    output_bounds : float
        L1 penalty per unit of violation of the spec's constant output bounds, per step.
    band_envelope : bool
        Bound ``y[t+1]`` by the tighter of the comfort band at ``t`` and ``t+1`` (the band is
        piecewise constant on a grid finer than the step: a change sampled at ``t+1`` may fall
        anywhere in the step, and the KPI counts the band until then).
    """

    comfort: float = 1.0
    comfort_quadratic: float = 1.0
    comfort_margin_K: float = 0.1
    move: float = 1e-3
    power_floor: float = 10.0
    output_bounds: float = 1.0
    band_envelope: bool = False
    comfort_margin_upper_K: float | None = None

    def __post_init__(self) -> None:
        for name in ("comfort", "comfort_quadratic", "comfort_margin_K", "move", "power_floor", "output_bounds"):
            _positive(name, getattr(self, name))
        if self.comfort_margin_upper_K is not None:
            _positive("comfort_margin_upper_K", self.comfort_margin_upper_K)
        if not isinstance(self.band_envelope, bool):
            raise ProblemError(f"band_envelope: expected a bool, got {self.band_envelope!r}")


@runtime_checkable
class ActuatorMap(Protocol):
    """A static map between planned virtual inputs and a case's BOPTEST signals (e.g. :class:`qpmpc.vav.VAVMap`).

    :func:`formulate` with ``actuator=`` plans ``input_names`` (``≥ 0``, bounded per step by
    ``capacity_kw`` of the steps' start times and priced per step by ``input_cost``) for the
    model's ``zone_outputs``; the runner realises the first planned input through ``payload``
    (from the plan's outputs at the end of the step and the comfort band ``bound_points`` at that
    time), hands the case back with ``release_payload`` and keeps what ``delivered_kw`` measures
    in the lag history. ``lower_offset_K`` raises the plan's comfort lower bound at given times.
    (The fan-coil of ``bestest_air`` keeps its own ``fan_coil=`` path, unchanged.)
    """

    @property
    def input_names(self) -> tuple[str, ...]: ...
    @property
    def zone_outputs(self) -> tuple[str, ...]: ...
    @property
    def disturbances(self) -> tuple[str, ...]: ...
    @property
    def case_inputs(self) -> tuple[str, ...]: ...
    @property
    def max_capacity_kw(self) -> NDArray[np.float64]: ...
    def bound_points(self) -> tuple[str, ...]: ...
    def capacity_kw(self, t_s: ArrayLike) -> NDArray[np.float64]: ...
    def input_cost(self, t_s: ArrayLike, t_out_k: ArrayLike, price: ArrayLike, step_s: float
                   ) -> NDArray[np.float64]: ...
    def lower_offset_K(self, t_s: ArrayLike) -> NDArray[np.float64]: ...
    def delivered_kw(self, state: Mapping[str, Any]) -> NDArray[np.float64]: ...
    def payload(self, u: ArrayLike, t_s: float, t_next: ArrayLike, lower: ArrayLike, upper: ArrayLike,
                measurements: Mapping[str, Any] | None = None) -> dict[str, float]: ...
    def release_payload(self) -> dict[str, float]: ...


@dataclass(frozen=True)
class SoftBound:
    """A slack-relaxed bound on one output: constant values or forecast points (``None`` = absent)."""

    output: str
    index: int
    kind: str  # "comfort", "power_floor" or "output_bound"
    lower: float | str | None
    upper: float | str | None


@dataclass(frozen=True, eq=False)
class CaseFormulation:
    """The MPC problem of one BOPTEST case (frozen; build it with :func:`formulate`).

    Attributes
    ----------
    case : str
    outputs, inputs, disturbances : tuple of str
        Signal order of ``y`` (measurements), ``u`` (``_u`` inputs) and ``d`` (forecast points and
        derived clock signals, :attr:`clock_disturbances`).
    horizon : int
        ``N`` control steps.
    step_s : float
        Control step (s).
    electricity_price : str
        BOPTEST price scenario (``constant``, ``dynamic``, ``highly_dynamic``).
    weights : Weights
    u_min, u_max : ndarray
        ``(nu,)`` BOPTEST input bounds.
    soft : tuple of SoftBound
        Soft-bounded outputs, in the order of the problem's ``soft_outputs``.
    power_indices : tuple of int
        Outputs that are priced powers (W); ``price_points`` gives each one's price forecast point.
    output_scale : ndarray
        ``(ny,)`` factors of the QP's output units (:mod:`qpmpc.loop.scaling`): powers enter the
        problem in kW (``1e-3``), everything else as measured. :meth:`problem` and
        :meth:`step_data` take physical values and scale them; plans are inputs, never scaled.
    fixed_inputs : tuple of (str, float)
        Case inputs outside the plan held at a constant value on every step (e.g. the constant AHU
        fan speed a surrogate's data were generated with); :meth:`advance_payload` sends them.
    fan_coil : qpmpc.fancoil.FanCoil or None
        With a fan-coil, the planned inputs are the delivered heating and cooling powers (kW,
        :data:`~qpmpc.fancoil.POWER_INPUTS`): each step's upper bounds are the capacity at
        the measured zone temperature, :meth:`advance_payload` maps the first input onto
        BOPTEST's supply temperature and fan signals (:mod:`qpmpc.fancoil`), and negative
        prices are floored at 0 (the unit delivers only the net power, so a plan that heats and
        cools at once to "earn" from a negative price would not be what happens).
    actuator : ActuatorMap or None
        A static map from planned virtual inputs to BOPTEST signals (e.g. :class:`qpmpc.vav.VAVMap`):
        the inputs are its ``input_names``, priced per step by its ``input_cost`` and bounded by its
        ``capacity_kw``; :meth:`advance_payload` realises the first input through its ``payload``
        and the lag history holds the inputs it measures (``delivered_kw``).
    """

    case: str
    outputs: tuple[str, ...]
    inputs: tuple[str, ...]
    disturbances: tuple[str, ...]
    horizon: int
    step_s: float
    electricity_price: str
    weights: Weights
    u_min: NDArray[np.float64]
    u_max: NDArray[np.float64]
    soft: tuple[SoftBound, ...]
    power_indices: tuple[int, ...]
    price_points: tuple[str, ...]
    output_scale: NDArray[np.float64] = field(repr=False, default_factory=lambda: np.ones(0))
    _points: tuple[str, ...] = field(repr=False, default=())
    fixed_inputs: tuple[tuple[str, float], ...] = ()
    fan_coil: Any = None
    actuator: Any = None

    @property
    def ny(self) -> int:
        return len(self.outputs)

    @property
    def nu(self) -> int:
        return len(self.inputs)

    @property
    def nd(self) -> int:
        return len(self.disturbances)

    @property
    def comfort_indices(self) -> tuple[int, ...]:
        """Outputs with a comfort band (zone temperatures)."""
        return tuple(s.index for s in self.soft if s.kind == "comfort")

    @property
    def forecast_points(self) -> tuple[str, ...]:
        """Every forecast point one step needs (disturbances, bounds, prices), without repeats.

        The clock signals are not among them (they are derived from the forecast's ``time``).
        """
        return self._points

    @property
    def clock_disturbances(self) -> tuple[str, ...]:
        """The disturbances derived from the simulation time (``tod_sin``, ``tod_cos``), in order."""
        return self._clock[1]

    @cached_property
    def _clock(self) -> tuple[list[int], tuple[str, ...]]:
        from cases.clock import is_clock_signal

        idx = [i for i, n in enumerate(self.disturbances) if is_clock_signal(n)]
        return idx, tuple(self.disturbances[i] for i in idx)

    @property
    def forecast_horizon_s(self) -> float:
        """``N·Δt``: a forecast of ``N+1`` points from now."""
        return self.horizon * self.step_s

    def price_to_cost(self) -> float:
        """Factor from (price per kWh) × (power in W) to cost per step: ``Δt / 3.6e6``."""
        return self.step_s / _J_PER_KWH

    # ---------------------------------------------------------------------------- problem
    def scaled(self, model: Any) -> Any:
        """Wrap a nonlinear (:class:`~qpmpc.sqp.Linearizable`) model in the problem's output units."""
        from qpmpc.loop.scaling import ScaledModel

        return ScaledModel(model, self.output_scale)

    def problem(self, model: ARXModel, *, dense_coefficients: bool | None = None) -> MPCProblem:
        """Build the :class:`~qpmpc.MPCProblem` with the physical ``model`` (sizes must match).

        The model is rescaled to the problem's output units (:attr:`output_scale`). Default
        costs and bounds are placeholders of the right finiteness; each step's
        :meth:`step_data` carries the forecast values.
        """
        if not isinstance(model, ARXModel):
            raise ProblemError(f"model: expected a qpmpc.ARXModel, got {type(model).__name__}")
        want = (self.ny, self.nu, self.nd)
        if (model.ny, model.nu, model.nd) != want:
            raise ProblemError(
                f"model: expected (ny, nu, nd) = {want} of the formulation, got {(model.ny, model.nu, model.nd)}")
        from qpmpc.loop.scaling import scale_arx

        N = self.horizon
        rng = self.u_max - self.u_min
        R = self.weights.move * np.diag(1.0 / rng**2)
        lo, hi, gamma = self._default_bounds()
        return MPCProblem(scale_arx(model, self.output_scale), N, soft_outputs=tuple(s.index for s in self.soft), R=R,
                          gamma=gamma, rho=self._rho(), u_min=self.u_min, u_max=self.u_max,
                          y_lo=lo, y_hi=hi, dense_coefficients=dense_coefficients)

    def _rho(self) -> NDArray[np.float64]:
        return np.array([self.weights.comfort_quadratic if s.kind == "comfort" else 0.0 for s in self.soft])

    def _default_bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Fresh copies of the per-step default bounds and weights (callers write into them)."""
        lo, hi, gamma = self._defaults
        return lo.copy(), hi.copy(), gamma.copy()

    @cached_property
    def _defaults(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        N = self.horizon
        sc = [self.output_scale[s.index] for s in self.soft]
        lo = np.array([-np.inf if s.lower is None else (s.lower * c if isinstance(s.lower, float) else 0.0)
                       for s, c in zip(self.soft, sc)])
        hi = np.array([np.inf if s.upper is None else (s.upper * c if isinstance(s.upper, float) else 1.0)
                       for s, c in zip(self.soft, sc)])
        gamma = np.array([self.weights.comfort if s.kind == "comfort" else self.weights.output_bounds
                          for s in self.soft])
        return np.tile(lo, (N, 1)), np.tile(hi, (N, 1)), np.tile(gamma, (N, 1))

    # ------------------------------------------------------------------------------- step
    def disturbance_forecast(self, forecast: Mapping[str, ArrayLike], steps: int | None = None
                             ) -> NDArray[np.float64]:
        r"""Return the ``(steps, nd)`` disturbances ``d[0..steps-1]`` (default ``N``) from one forecast.

        Forecast points are taken as given (``forecast[name][:steps]``); the clock signals
        (:attr:`clock_disturbances`) are computed from ``forecast["time"]``, the absolute
        simulation times (s since 1 January 00:00) of the forecast's points, which BOPTEST's
        ``/forecast`` returns: ``d[t]`` gets :math:`\sin, \cos(2\pi (\tau_t \bmod 86400)/86400)`
        of the start time ``τ_t = time[t]`` of step ``t``.
        """
        n = self.horizon if steps is None else steps
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ProblemError(f"steps: expected a positive integer, got {steps!r}")
        clock = self._clock[1]
        names = dict.fromkeys([d for d in self.disturbances if d not in clock] + (["time"] if clock else []))
        return self._disturbance_rows(self._forecast_rows(forecast, names, int(n)), int(n))

    def _forecast_rows(self, forecast: Mapping[str, ArrayLike], names: Iterable[str], n: int
                       ) -> dict[str, NDArray[np.float64]]:
        """Return the first ``n`` values of each forecast point ``names``, checked (present, 1-D, long enough)."""
        rows: dict[str, NDArray[np.float64]] = {}
        for name in names:
            if name not in forecast:
                why = (f" (the start times the clock disturbances {list(self._clock[1])} are derived from)"
                       if name == "time" else "")
                raise ProblemError(f"forecast: expected point {name!r}{why}, got keys {sorted(forecast)[:8]}…")
            v = np.asarray(forecast[name], dtype=np.float64)
            if v.ndim != 1 or v.size < n:
                raise ProblemError(f"forecast[{name!r}]: expected at least {n} values (horizon N·Δt at interval Δt), "
                                   f"got shape {v.shape}")
            rows[name] = v[:n]
        return rows

    def _disturbance_rows(self, rows: Mapping[str, NDArray[np.float64]], n: int) -> NDArray[np.float64]:
        """``(n, nd)`` from validated forecast rows (each with at least ``n`` values)."""
        idx, clock = self._clock
        if not clock:
            return np.column_stack([rows[d][:n] for d in self.disturbances]) if self.nd else np.zeros((n, 0))
        from cases.clock import clock_values

        t = rows["time"][:n]
        if not np.isfinite(t).all():
            raise ProblemError(f"forecast['time']: expected finite times (s), got {t.tolist()}")
        out = np.empty((n, self.nd))
        out[:, idx] = clock_values(clock, t)
        for j, d in enumerate(self.disturbances):
            if d not in clock:
                out[:, j] = rows[d][:n]
        return out

    def step_data(self, y_past: ArrayLike, u_past: ArrayLike, d_past: ArrayLike,
                  forecast: Mapping[str, ArrayLike], comfort_offset: ArrayLike | None = None) -> StepData:
        """Step data from the histories and one forecast of :attr:`forecast_points`.

        ``forecast[name]`` holds ``N+1`` values at ``now, now+Δt, …, now+NΔt`` (BOPTEST's
        ``/forecast`` with ``horizon = N·Δt``, ``interval = Δt``); extra values are ignored.
        With clock disturbances, ``forecast["time"]`` (part of BOPTEST's payload) gives the
        times they are derived from (:meth:`disturbance_forecast`).
        ``y_past`` is in physical units (as measured); the step data are in the problem's.
        ``comfort_offset`` (K, one per comfort output) shifts the comfort band the *model* must
        respect: with a model that over-predicts the zone temperature by ``b``, the band
        ``[lo + b, hi + b]`` in model terms is ``[lo, hi]`` in reality (offset-free MPC with a
        constant output disturbance, applied to the constraints); an ``(N, n_comfort)`` array gives
        one shift per step of the horizon (e.g. minus :meth:`qpmpc.estimation.OffsetEstimator.response`).
        """
        N = self.horizon
        rows = self._forecast_rows(forecast, self._points + (("time",) if self._clock[1] else ()), N + 1)
        d = self._disturbance_rows(rows, N)
        c_y = np.zeros((N, self.ny))
        k = self.price_to_cost()
        for idx, point in zip(self.power_indices, self.price_points, strict=True):
            c_y[:, idx] = rows[point][:N] * k / self.output_scale[idx]
        if self.fan_coil is not None:
            # the fan-coil delivers only the net power q_hea - q_coo: at a negative price the QP would
            # "earn" from cooling it then cancels by heating, which never happens; a price floor of 0
            # keeps the plan's powers the delivered ones (it never heats and cools at once)
            c_y = np.maximum(c_y, 0.0)
        lo, hi, gamma = self._default_bounds()
        floor_gamma = self.weights.power_floor * float(np.max(c_y, initial=0.0))
        margin = self.weights.comfort_margin_K
        margin_hi = margin if self.weights.comfort_margin_upper_K is None else self.weights.comfort_margin_upper_K
        offsets = None
        if comfort_offset is not None:
            nz = len(self.comfort_indices)
            offsets = np.asarray(comfort_offset, dtype=np.float64)
            offsets = np.tile(offsets.reshape(-1), (N, 1)) if offsets.ndim <= 1 else offsets
            if offsets.shape != (N, nz) or not np.isfinite(offsets).all():
                raise ProblemError(f"comfort_offset: expected {nz} finite values (K) or an ({N}, {nz}) array, "
                                   f"got shape {np.shape(comfort_offset)}")
        t_s = None if self.actuator is None else _step_times(forecast, N, self.step_s)
        # e.g. the VAV map's allowance for the occupied start-up transient, at the end of each step
        lo_offset = None if t_s is None else self.actuator.lower_offset_K(t_s + self.step_s)
        kz = 0
        for j, s in enumerate(self.soft):
            if s.kind == "power_floor":
                gamma[:, j] = floor_gamma
            env = self.weights.band_envelope and s.kind == "comfort"
            if isinstance(s.lower, str):
                v = rows[s.lower]
                lo[:, j] = (np.maximum(v[1:], v[:-1]) if env else v[1:]) * self.output_scale[s.index]
            if isinstance(s.upper, str):
                v = rows[s.upper]
                hi[:, j] = (np.minimum(v[1:], v[:-1]) if env else v[1:]) * self.output_scale[s.index]
            if s.kind == "comfort":
                if lo_offset is not None:
                    lo[:, j] += lo_offset
                if margin > 0 or margin_hi > 0:
                    mid = 0.5 * (lo[:, j] + hi[:, j])
                    lo[:, j] = np.minimum(lo[:, j] + margin, mid)
                    hi[:, j] = np.maximum(hi[:, j] - margin_hi, mid)
                if offsets is not None:
                    lo[:, j] += offsets[:, kz] * self.output_scale[s.index]
                    hi[:, j] += offsets[:, kz] * self.output_scale[s.index]
                kz += 1
        y_scaled = np.asarray(y_past, dtype=np.float64) * self.output_scale
        u_max = None
        c_u = None
        if self.actuator is not None and t_s is not None:
            c_u = self.actuator.input_cost(t_s, rows["TDryBul"][:N], rows[self._price_point][:N], self.step_s)
            u_max = np.minimum(self.actuator.capacity_kw(t_s), self.u_max)
        if self.fan_coil is not None:
            iz = self.outputs.index(self.fan_coil.zone_output)
            tz = float(np.asarray(y_past, dtype=np.float64).reshape(-1, self.ny)[-1, iz])
            if math.isfinite(tz):
                u_max = np.tile(np.minimum(self.fan_coil.capacity_kw(tz), self.u_max), (N, 1))
        return StepData(y_past=y_scaled, u_past=u_past, d_forecast=d, d_past=d_past, c_y=c_y, c_u=c_u,
                        y_lo=lo, y_hi=hi, gamma=gamma, u_max=u_max)

    @property
    def _price_point(self) -> str:
        return "PriceElectricPower" + _PRICE_SUFFIX[self.electricity_price]

    def input_signals(self, u: ArrayLike, y_now: ArrayLike | None = None, y_next: ArrayLike | None = None,
                      forecast: Mapping[str, ArrayLike] | None = None) -> NDArray[np.float64]:
        """Return the ``(nu_case,)`` BOPTEST values of the planned input ``u`` (:attr:`case_inputs` order).

        They are ``u`` itself, or with a :attr:`fan_coil` the supply temperature and fan signals delivering it
        between the measured ``y_now`` and predicted ``y_next`` zone temperatures (physical units); with the
        step's ``forecast`` and a fan-coil with ``full_flow_at_negative_price``, at full flow where the fan's
        electricity price now is negative.
        """
        uu = np.asarray(u, dtype=np.float64).reshape(-1)
        if uu.shape != (self.nu,) or not np.isfinite(uu).all():
            raise ProblemError(f"u: expected {self.nu} finite input values, got {uu.tolist()}")
        uu = np.clip(uu, self.u_min, self.u_max)
        if self.fan_coil is None:
            return uu
        iz = self.outputs.index(self.fan_coil.zone_output)
        if y_now is None or not math.isfinite(float(np.asarray(y_now, dtype=np.float64).reshape(-1)[iz])):
            raise ProblemError("y_now: expected the measured outputs (finite zone temperature) to map the powers "
                               f"onto {self.case_inputs}, got {y_now!r}")
        t0 = float(np.asarray(y_now, dtype=np.float64).reshape(-1)[iz])
        t1 = None if y_next is None else float(np.asarray(y_next, dtype=np.float64).reshape(-1)[iz])
        t1 = t1 if t1 is not None and math.isfinite(t1) else None
        fan = None
        if forecast is not None and self.fan_coil.full_flow_at_negative_price:
            # the fan's price point (none without a priced fan output: then no full flow)
            prices = {self.outputs[i]: pt for i, pt in zip(self.power_indices, self.price_points)}
            point = prices.get(self.fan_coil.fan_output)
            if point is not None and point in forecast:
                price = float(np.asarray(forecast[point], dtype=np.float64).reshape(-1)[0])
                fan = 1.0 if price < 0 else None
        return np.array(self.fan_coil.signals(uu, t0, t1, fan=fan))

    @property
    def case_inputs(self) -> tuple[str, ...]:
        """The BOPTEST ``_u`` signals the plan drives.

        They are :attr:`inputs`, or the fan-coil's supply temperature and fan signals.
        """
        if self.actuator is not None:
            return tuple(self.actuator.case_inputs)
        if self.fan_coil is None:
            return self.inputs
        return (self.fan_coil.supply_input, self.fan_coil.fan_input)

    def inputs_from_signals(self, signals: ArrayLike, y_now: ArrayLike, y_next: ArrayLike | None = None
                            ) -> NDArray[np.float64]:
        """Return the planned-input values equivalent to applied BOPTEST ``signals``.

        ``signals`` are in :attr:`case_inputs` order (e.g. the case's own controller's); the zone temperatures at
        both ends of the step convert them.
        """
        sig = np.asarray(signals, dtype=np.float64).reshape(-1)
        if self.fan_coil is None:
            return sig
        iz = self.outputs.index(self.fan_coil.zone_output)
        t0 = float(np.asarray(y_now, dtype=np.float64).reshape(-1)[iz])
        t1 = t0 if y_next is None else float(np.asarray(y_next, dtype=np.float64).reshape(-1)[iz])
        q = float(self.fan_coil.step_energy_kw(sig[0], sig[1], t0, t1))
        return np.array([max(q, 0.0), max(-q, 0.0)])

    def advance_payload(self, u: ArrayLike, y_now: ArrayLike | None = None, y_next: ArrayLike | None = None,
                        forecast: Mapping[str, ArrayLike] | None = None,
                        measurements: Mapping[str, Any] | None = None) -> dict[str, float]:
        """Return the ``/advance`` body overriding every MPC input with ``u`` and every fixed input with its value.

        The inputs go through :meth:`input_signals` (which needs ``y_now`` with a fan-coil); each override sets
        ``_activate = 1``. With an :attr:`actuator`, its ``payload`` realises ``u`` from the plan's outputs at
        the end of the step ``y_next`` and the step's ``forecast`` (its start time and comfort band), and may read
        further ``measurements`` (the last ``/advance`` payload, e.g. zone CO2).
        """
        if self.actuator is not None:
            return self._actuator_payload(u, y_now, y_next, forecast, measurements)
        sig = self.input_signals(u, y_now, y_next, forecast)
        out: dict[str, float] = {}
        for name, value in self.fixed_inputs:
            out[name] = value
            out[name[:-2] + "_activate"] = 1.0
        for name, v in zip(self.case_inputs, sig, strict=True):
            out[name] = float(v)
            out[name[:-2] + "_activate"] = 1.0
        return out

    def _actuator_payload(self, u: ArrayLike, y_now: ArrayLike | None, y_next: ArrayLike | None,
                          forecast: Mapping[str, ArrayLike] | None, measurements: Mapping[str, Any] | None
                          ) -> dict[str, float]:
        """Return the :attr:`actuator`'s ``/advance`` body of the planned input ``u`` (:meth:`advance_payload`)."""
        uu = np.clip(np.asarray(u, dtype=np.float64).reshape(-1), self.u_min, self.u_max)
        if forecast is None:
            raise ProblemError("forecast: expected the step's forecast (time and comfort band) to map the plan "
                               f"onto {self.case_inputs}, got None")
        ref = y_next if y_next is not None else y_now
        if ref is None:
            raise ProblemError("y_next: expected the plan's outputs at the end of the step, got None")
        yz = np.asarray(ref, dtype=np.float64).reshape(-1)[list(self.comfort_indices)]
        pts = self.actuator.bound_points()
        n = len(pts) // 2
        rows = self._forecast_rows(forecast, pts, 2)
        t_s = float(_step_times(forecast, 1, self.step_s)[0])
        return dict(self.actuator.payload(uu, t_s, yz, [rows[b][1] for b in pts[:n]], [rows[b][1] for b in pts[n:]],
                                          measurements=measurements))

    def release_payload(self) -> dict[str, float]:
        """``/advance`` body that hands every MPC input and every fixed input back to the case's own controller."""
        if self.actuator is not None:
            return dict(self.actuator.release_payload())
        return {name[:-2] + "_activate": 0.0 for name in (*self.case_inputs, *(n for n, _ in self.fixed_inputs))}


def formulate(
    case: str,
    outputs: Sequence[str] | None = None,
    inputs: Sequence[str] | None = None,
    disturbances: Sequence[str] | None = None,
    *,
    horizon: int = 10,
    step_s: float = 900.0,
    electricity_price: str = "constant",
    weights: Weights | None = None,
    fixed_inputs: Mapping[str, float] | None = None,
    fan_coil: Any = None,
    actuator: Any = None,
) -> CaseFormulation:
    """Build the :class:`CaseFormulation` of a BOPTEST case from its spec.

    Parameters
    ----------
    case : str
        ``bestest_air`` or ``multizone_office_simple_air``.
    outputs, inputs, disturbances : sequence of str, optional
        Signal order of the prediction model (a surrogate's ``output_names_`` …); default the
        spec's ``outputs``, ``control_inputs`` and ``disturbances``. Every comfort zone
        temperature must be among the outputs. Disturbances are forecast points of the case or
        derived clock signals (``tod_sin``, ``tod_cos``, :mod:`cases.clock`).
    horizon : int
        ``N`` steps (paper: 10).
    step_s : float
        Control step (s), default 900.
    electricity_price : str
        BOPTEST price scenario.
    weights : Weights, optional
    fixed_inputs : mapping of str to float, optional
        Case inputs, not among ``inputs``, held at a constant value on every step (the
        ``fixed_inputs`` a surrogate's data were generated with, e.g. ``{"hvac_oveAhu_yFan_u": 0.6}``).
    fan_coil : qpmpc.fancoil.FanCoil, optional
        Plan the delivered heating and cooling powers (kW) of this fan-coil instead of its BOPTEST
        signals (:mod:`qpmpc.fancoil`); ``inputs`` must then be
        :data:`~qpmpc.fancoil.POWER_INPUTS` or ``None``.
    actuator : ActuatorMap, optional
        Plan the virtual inputs of this map (e.g. :class:`qpmpc.vav.VAVMap`, the multizone zone powers) instead
        of BOPTEST signals; ``inputs`` must then be its ``input_names`` or ``None``.
    """
    from cases.clock import is_clock_signal
    from cases.specs import get_spec

    try:
        spec = get_spec(case)
    except ValueError as exc:
        raise ProblemError(f"case: {exc}") from None
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ProblemError(f"horizon: expected a positive integer number of steps, got {horizon!r}")
    step = _positive("step_s", step_s, allow_zero=False)
    if electricity_price not in _PRICE_SUFFIX:
        raise ProblemError(f"electricity_price: expected one of {list(_PRICE_SUFFIX)}, got {electricity_price!r}")
    w = Weights() if weights is None else weights
    if not isinstance(w, Weights):
        raise ProblemError(f"weights: expected a Weights, got {type(w).__name__}")
    if actuator is not None:
        if fan_coil is not None:
            raise ProblemError("actuator, fan_coil: expected at most one of them, got both")
        return _formulate_actuator(spec, case, outputs, inputs, disturbances, int(horizon), step, electricity_price,
                                   w, actuator)
    ys, us, ds = _formulation_signals(spec, case, outputs, inputs, disturbances, fan_coil)
    price_of = _price_points(spec, electricity_price)
    soft, power_idx = _soft_bounds(spec, ys, price_of)
    prices = tuple(price_of[ys[i]] for i in power_idx)
    points: list[str] = [n for n in ds if not is_clock_signal(n)]
    for s in soft:
        for b in (s.lower, s.upper):
            if isinstance(b, str):
                points.append(b)
    points += list(prices)
    u_min, u_max = _input_bounds(spec, us, fan_coil)
    fixed = _fixed_inputs(spec, case, us, fixed_inputs)
    scale = np.ones(len(ys))
    scale[list(power_idx)] = 1e-3  # W -> kW
    return CaseFormulation(case, ys, us, ds, int(horizon), step, electricity_price, w, u_min, u_max,
                           tuple(soft), power_idx, prices, scale, tuple(dict.fromkeys(points)), fixed, fan_coil)


def _formulation_signals(spec: Any, case: str, outputs: Sequence[str] | None, inputs: Sequence[str] | None,
                         disturbances: Sequence[str] | None, fan_coil: Any
                         ) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    """Return the validated ``(outputs, inputs, disturbances)`` names of :func:`formulate` (defaults: the spec's)."""
    from cases.clock import CLOCK_SIGNALS, disturbance_points

    ys = tuple(spec.outputs if outputs is None else outputs)
    ds = tuple(spec.disturbances if disturbances is None else disturbances)
    if fan_coil is not None:
        from qpmpc.fancoil import POWER_INPUTS, FanCoil

        if not isinstance(fan_coil, FanCoil):
            raise ProblemError(f"fan_coil: expected a qpmpc.fancoil.FanCoil, got {type(fan_coil).__name__}")
        us = POWER_INPUTS if inputs is None else tuple(inputs)
        if us != POWER_INPUTS:
            raise ProblemError(f"inputs: with a fan_coil expected {list(POWER_INPUTS)} or None, got {list(us)}")
        for n in (fan_coil.supply_input, fan_coil.fan_input):
            if n not in spec.inputs:
                raise ProblemError(f"fan_coil: expected {case}'s inputs, got unknown {n!r}")
        if fan_coil.zone_output not in ys:
            raise ProblemError(f"outputs: expected the fan-coil's zone temperature {fan_coil.zone_output!r} among them")
        in_pool: Any = {n: None for n in POWER_INPUTS}
    else:
        us = tuple(spec.control_inputs if inputs is None else inputs)
        in_pool = spec.inputs
    for label, names, pool, what in (("outputs", ys, spec.measurements, "measurements"),
                                     ("inputs", us, in_pool, "inputs"),
                                     ("disturbances", ds, disturbance_points(spec),
                                      f"forecast points or clock signals {list(CLOCK_SIGNALS)}")):
        bad = [n for n in names if n not in pool]
        if bad:
            raise ProblemError(f"{label}: expected names of {case}'s {what}, got unknown {bad}")
        if len(set(names)) != len(names):
            raise ProblemError(f"{label}: expected distinct names, got {list(names)}")
    if not us:
        raise ProblemError("inputs: expected at least one input, got none")
    missing = [c.measurement for c in spec.comfort if c.measurement not in ys]
    if missing:
        raise ProblemError(f"outputs: expected every zone temperature of {case} among the outputs, missing {missing}")
    return ys, us, ds


def _price_points(spec: Any, electricity_price: str) -> dict[str, str]:
    """Return ``{power signal: price forecast point}`` of the case's power signals under ``electricity_price``."""
    price_of = {}
    for source, sigs in spec.power_signals.items():
        try:
            point = spec.price_point(source, electricity_price)
        except ValueError as exc:
            raise ProblemError(str(exc)) from None
        for sig in sigs:
            price_of[sig] = point
    return price_of


def _soft_bounds(spec: Any, ys: tuple[str, ...], price_of: Mapping[str, str]
                 ) -> tuple[list[SoftBound], tuple[int, ...]]:
    """Return the soft output bounds (comfort, power floors, output bounds) and the priced outputs' indices."""
    soft: list[SoftBound] = []
    for c in spec.comfort:
        soft.append(SoftBound(c.measurement, ys.index(c.measurement), "comfort", c.lower_bound, c.upper_bound))
    power_idx = tuple(i for i, n in enumerate(ys) if n in price_of)
    for i in power_idx:
        soft.append(SoftBound(ys[i], i, "power_floor", 0.0, None))
    for name, (lo, hi) in spec.output_bounds.items():
        if name in ys:
            soft.append(SoftBound(name, ys.index(name), "output_bound", float(lo), float(hi)))
    return soft, power_idx


def _input_bounds(spec: Any, us: tuple[str, ...], fan_coil: Any) -> tuple[np.ndarray, np.ndarray]:
    """Return the input boxes ``(u_min, u_max)``; a fan-coil's are its powers' capacities."""
    if fan_coil is not None:  # capacity at a 17 °C / 29 °C zone; each step tightens it (step_data)
        u_min = np.zeros(2)
        u_max = np.array([fan_coil.capacity_kw(290.15)[0], fan_coil.capacity_kw(302.15)[1]])
    else:
        u_min = np.array([spec.inputs[n].minimum for n in us])
        u_max = np.array([spec.inputs[n].maximum for n in us])
    if not (u_max > u_min).all():
        raise ProblemError(f"inputs: expected inputs with a range (max > min), got bounds {list(zip(u_min, u_max))}")
    return u_min, u_max


def _fixed_inputs(spec: Any, case: str, us: tuple[str, ...], fixed_inputs: Mapping[str, float] | None
                  ) -> tuple[tuple[str, float], ...]:
    """Return the validated constant inputs as sorted ``(name, value)`` pairs."""
    fixed: list[tuple[str, float]] = []
    for name, value in sorted(dict(fixed_inputs or {}).items()):
        if name not in spec.inputs:
            raise ProblemError(f"fixed_inputs: expected names of {case}'s inputs, got unknown {name!r}")
        if name in us:
            raise ProblemError(f"fixed_inputs: {name!r} is also a planned input; expected an input not in inputs")
        lo, hi = spec.inputs[name].minimum, spec.inputs[name].maximum
        v = float(value)
        if not (math.isfinite(v) and lo <= v <= hi):
            raise ProblemError(
                f"fixed_inputs: expected {name} in [{lo}, {hi}] ({spec.inputs[name].unit}), got {value!r}")
        fixed.append((name, v))
    return tuple(fixed)


def _step_times(forecast: Mapping[str, ArrayLike], n: int, step_s: float) -> NDArray[np.float64]:
    """``(n,)`` start times (s) of the forecast's first ``n`` steps (``forecast['time']``)."""
    t = np.asarray(forecast.get("time", []), dtype=np.float64).reshape(-1)
    if t.size < 1 or not math.isfinite(float(t[0])):
        raise ProblemError(f"forecast['time']: expected the step start times (s), got {t[:3].tolist()}")
    if t.size >= n and np.isfinite(t[:n]).all():
        return t[:n]
    return float(t[0]) + step_s * np.arange(n)


def _formulate_actuator(spec: Any, case: str, outputs: Sequence[str] | None, inputs: Sequence[str] | None,
                        disturbances: Sequence[str] | None, horizon: int, step: float, electricity_price: str,
                        w: Weights, actuator: Any) -> CaseFormulation:
    """:func:`formulate` with an actuator map: outputs the zone temperatures, inputs its virtual ones, costs on u."""
    from cases.clock import disturbance_points

    if not isinstance(actuator, ActuatorMap):
        raise ProblemError(f"actuator: expected an ActuatorMap (e.g. qpmpc.vav.VAVMap), got {type(actuator).__name__}")
    us = tuple(actuator.input_names)
    if inputs is not None and tuple(inputs) != us:
        raise ProblemError(f"inputs: with an actuator expected {list(us)} or None, got {list(inputs)}")
    ys = tuple(actuator.zone_outputs if outputs is None else outputs)
    ds = tuple(actuator.disturbances if disturbances is None else disturbances)
    missing = [c.measurement for c in spec.comfort if c.measurement not in ys]
    if missing:
        raise ProblemError(f"outputs: expected every zone temperature of {case} among the outputs, missing {missing}")
    bad = [n for n in ys if n not in spec.measurements]
    if bad:
        raise ProblemError(f"outputs: expected names of {case}'s measurements, got unknown {bad}")
    bad = [n for n in ds if n not in disturbance_points(spec)]
    if bad:
        raise ProblemError(f"disturbances: expected forecast points of {case}, got unknown {bad}")
    bad = [n for n in actuator.case_inputs if n not in spec.inputs]
    if bad:
        raise ProblemError(f"actuator: expected {case}'s inputs, got unknown {bad}")
    soft = [SoftBound(c.measurement, ys.index(c.measurement), "comfort", c.lower_bound, c.upper_bound)
            for c in spec.comfort]
    price = "PriceElectricPower" + _PRICE_SUFFIX[electricity_price]
    points: list[str] = list(ds) + [b for s in soft for b in (s.lower, s.upper) if isinstance(b, str)]
    points += ["TDryBul", price, *actuator.bound_points()]
    u_max = np.asarray(actuator.max_capacity_kw, dtype=np.float64)
    u_max = np.maximum(u_max, 1e-6)
    return CaseFormulation(case, ys, us, ds, horizon, step, electricity_price, w, np.zeros(len(us)), u_max,
                           tuple(soft), (), (), np.ones(len(ys)), tuple(dict.fromkeys(points)), (), None, actuator)
