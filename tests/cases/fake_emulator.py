"""A tiny deterministic :class:`cases.interface.Emulator` for testing the HTTP layer.

One zone, one heater input ``oveHea_u`` in [0, 1] with its ``oveHea_activate`` flag; a
first-order temperature response.  It reproduces BOPTEST's *interface* semantics (messages,
validation errors, clipping warnings, sticky overrides, ``{}`` at the scenario end, results
and forecast grids) without any physics worth the name.
"""

from __future__ import annotations

import math
import threading
import time
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

from cases.interface import BoptestError, BoptestWarning

__all__ = ["FakeEmulator"]

_INPUTS: dict[str, dict[str, Any]] = {
    "oveHea_activate": {
        "Unit": None,
        "Description": "Activation for Heater power fraction",
        "Minimum": None,
        "Maximum": None,
    },
    "oveHea_u": {"Unit": "1", "Description": "Heater power fraction", "Minimum": 0, "Maximum": 1},
}
_MEASUREMENTS: dict[str, dict[str, Any]] = {
    "zon_T_y": {"Unit": "K", "Description": "Zone temperature", "Minimum": None, "Maximum": None},
    "hea_P_y": {"Unit": "W", "Description": "Heater power", "Minimum": None, "Maximum": None},
}
_FORECAST: dict[str, dict[str, Any]] = {
    "TDryBul": {"Description": "Dry bulb temperature at ground level", "Unit": "K"},
    "LowerSetp[zon]": {"Description": "Lower temperature set point", "Unit": "K"},
}
_P_MAX_W = 2000.0
_DAYS = {"peak_heat_day": 10, "typical_heat_day": 40}


def _float(name: str, value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise BoptestError(
            400,
            f"Invalid value {value} for parameter {name}. Value must be a float, integer, or "
            f"string able to be converted to a float, but is {type(value)}.",
        ) from None


class FakeEmulator:
    """Deterministic single-zone test double implementing :class:`cases.interface.Emulator`.

    Parameters
    ----------
    name
        Test-case name reported by ``get_name``.
    advance_delay_s
        Wall time each ``advance`` sleeps (to observe locking and concurrency).
    """

    def __init__(self, name: str = "fake_zone", *, advance_delay_s: float = 0.0) -> None:
        self.name = name
        self.advance_delay_s = advance_delay_s
        self.last_message = ""
        self.stopped = False
        self.in_advance = 0  # concurrent advance() calls on this object (must stay <= 1)
        self.max_in_advance = 0
        self._count_lock = threading.Lock()
        self._step = 3600.0
        self._scenario: dict[str, Any] = {
            "electricity_price": "constant",
            "time_period": None,
            "temperature_uncertainty": None,
            "solar_uncertainty": None,
            "seed": None,
        }
        self.initialize(0, 0)
        self.last_message = ""

    # -- helpers
    def _outdoor(self, t: float) -> float:
        return 273.15 + 5.0 * math.sin(2 * math.pi * t / 86400.0)

    def _lower(self, t: float) -> float:
        hour = (t % 86400.0) / 3600.0
        return 294.15 if 7 <= hour < 19 else 288.15

    def _state(self) -> dict[str, float]:
        return {
            "time": self._t,
            "zon_T_y": self._T,
            "hea_P_y": self._u * _P_MAX_W,
            "oveHea_u": self._u,
            "oveHea_activate": float(self._activate),
        }

    def _record(self) -> None:
        for key, value in self._state().items():
            self._hist.setdefault(key, []).append(value)

    # -- Emulator protocol
    def get_name(self) -> dict[str, str]:
        self.last_message = "Queried the name of the test case successfully."
        return {"name": self.name}

    def get_version(self) -> dict[str, str]:
        self.last_message = "Queried the version number successfully."
        return {"version": "1.0.0-dev\n"}

    def get_step(self) -> float:
        self.last_message = "Queried the control step successfully."
        return self._step

    def set_step(self, step: float) -> dict[str, float]:
        value = _float("step", step)
        if value < 0:
            raise BoptestError(
                400, f"Invalid value {step} for parameter step. Value must not be negative."
            )
        self._step = value
        self.last_message = "Control step set successfully."
        return {"step": value}

    def initialize(
        self, start_time: float, warmup_period: float, final_time: float | None = None
    ) -> dict[str, float]:
        start = _float("start_time", start_time)
        warm = _float("warmup_period", warmup_period)
        checks = (("start_time", start, start_time), ("warmup_period", warm, warmup_period))
        for label, v, raw in checks:
            if v < 0:
                raise BoptestError(
                    400, f"Invalid value {raw} for parameter {label}. Value must not be negative."
                )
        self._end = math.inf if final_time is None else _float("final_time", final_time)
        self._t = max(start - warm, 0.0)
        self._T = 293.15
        self._u = 0.0
        self._activate = False
        self._hist: dict[str, list[float]] = {}
        self._record()
        while self._t < start:  # warmup under "baseline control": heater at 0.5
            self._simulate(min(3600.0, start - self._t), 0.5)
        self._u = 0.5 if start > 0 else 0.0
        self.last_message = (
            f"Test simulation initialized successfully to {start}s with warmup period of {warm}s."
        )
        return self._state()

    def _simulate(self, dt: float, u: float) -> None:
        self._u = u
        self._T += dt / 36000.0 * ((self._outdoor(self._t) - self._T) + 30.0 * u)
        self._t += dt
        self._record()

    def advance(self, u: Mapping[str, Any] | None = None) -> dict[str, float]:
        with self._count_lock:
            self.in_advance += 1
            self.max_in_advance = max(self.max_in_advance, self.in_advance)
        try:
            return self._advance(dict(u or {}))
        finally:
            with self._count_lock:
                self.in_advance -= 1

    def _advance(self, u: dict[str, Any]) -> dict[str, float]:
        warnings_text = ""
        value = self._u_override if hasattr(self, "_u_override") else 0.0
        activate = self._activate
        for key, raw in u.items():
            if key not in _INPUTS:
                raise BoptestError(400, f"Unexpected input variable: {key}.")
            if raw is None:
                continue
            if key.endswith("_activate"):
                if raw in ("True", "true"):
                    activate = True
                elif raw in ("False", "false"):
                    activate = False
                else:
                    try:
                        flag = float(raw)
                    except (TypeError, ValueError):
                        flag = -1.0
                    if flag not in (0.0, 1.0):
                        raise BoptestError(
                            400, f"Invalid value {raw} and/or type {type(raw)} for input {key}."
                        )
                    activate = flag == 1.0
            else:
                value = _float(key, raw)
                if value > 1:
                    warnings_text += (
                        f"WARNING: value of {value} for {key} is above maximum of 1.  Using 1. ;"
                    )
                    value = 1.0
                elif value < 0:
                    warnings_text += (
                        f"WARNING: value of {value} for {key} is below minimum of 0.  Using 0. ;"
                    )
                    value = 0.0
        if self._t >= self._end:
            self.last_message = "End of test case scenario time period reached."
            return {}
        if self.advance_delay_s:
            time.sleep(self.advance_delay_s)
        self._activate = activate
        self._u_override = value
        t0 = self._t
        self._simulate(min(self._step, self._end - self._t), value if activate else 0.5)
        if warnings_text:
            self.last_message = warnings_text
            warnings.warn(warnings_text, BoptestWarning, stacklevel=2)
        else:
            self.last_message = f"Advanced simulation successfully from {t0}s to {self._t}s."
        return self._state()

    def get_inputs(self) -> dict[str, dict[str, Any]]:
        self.last_message = "Queried the inputs successfully."
        return {k: dict(v) for k, v in _INPUTS.items()}

    def get_measurements(self) -> dict[str, dict[str, Any]]:
        self.last_message = "Queried the measurements successfully."
        return {k: dict(v) for k, v in _MEASUREMENTS.items()}

    def get_forecast_points(self) -> dict[str, dict[str, Any]]:
        self.last_message = "Queried the forecast points and their meta-data successfully."
        return {k: dict(v) for k, v in _FORECAST.items()}

    def get_forecast(
        self, point_names: Sequence[str], horizon: float, interval: float
    ) -> dict[str, list[float]]:
        names = [point_names] if isinstance(point_names, str) else list(point_names)
        bad = [n for n in names if n not in _FORECAST]
        if bad:
            raise BoptestError(
                400,
                f"Invalid point name(s) {bad} in parameter point_names.  Check list of "
                "available forecast points.",
            )
        h = _float("horizon", horizon)
        dt = _float("interval", interval)
        if h < 0:
            raise BoptestError(
                400, f"Invalid value {horizon} for parameter horizon. Value must not be negative."
            )
        if dt <= 0:
            raise BoptestError(
                400, f"Invalid value {interval} for parameter interval. Value must be positive."
            )
        times = [int(self._t + k * dt) for k in range(int(math.floor(h / dt)) + 1)]
        out: dict[str, list[float]] = {"time": [float(t) for t in times]}
        for n in names:
            f = self._outdoor if n == "TDryBul" else self._lower
            out[n] = [f(t) for t in times]
        self.last_message = "Queried the forecast data successfully."
        return out

    def get_results(
        self, point_names: Sequence[str], start_time: float, final_time: float
    ) -> dict[str, list[float]]:
        names = [point_names] if isinstance(point_names, str) else list(point_names)
        t0 = _float("start_time", start_time)
        t1 = _float("final_time", final_time)
        for n in names:
            if n not in self._hist:
                raise BoptestError(
                    400,
                    f"Invalid point name {n} in parameter point_names.  Check lists of "
                    "available inputs and measurements.",
                )
        keep = [i for i, t in enumerate(self._hist["time"]) if t0 <= t <= t1]
        out = {n: [self._hist[n][i] for i in keep] for n in ["time", *names]} if names else {}
        self.last_message = f"Queried results data successfully for point names {names}."
        return out

    def get_scenario(self) -> dict[str, Any]:
        self.last_message = "Queried the scenario successfully."
        return dict(self._scenario)

    def set_scenario(self, scenario: Mapping[str, Any]) -> dict[str, Any]:
        scenario = dict(scenario)
        out: dict[str, Any] = {}
        price = scenario.get("electricity_price")
        if price is not None:
            if price not in ("constant", "dynamic", "highly_dynamic"):
                raise BoptestError(
                    400,
                    f"Scenario parameter electricy_price is {price}, but must be constant, "
                    "dynamic, or highly_dynamic.",
                )
            self._scenario["electricity_price"] = price
        out["electricity_price"] = self._scenario["electricity_price"]
        period = scenario.get("time_period")
        out["time_period"] = None
        if period is not None:
            if period not in _DAYS:
                raise BoptestError(
                    400,
                    f"Scenario parameter time_period is {period}, but must be one of "
                    f"{list(_DAYS)}.",
                )
            self._scenario["time_period"] = period
            start = _DAYS[period] * 86400.0 - 7 * 86400.0
            out["time_period"] = self.initialize(start, 7 * 86400.0, start + 14 * 86400.0)
        for key in ("temperature_uncertainty", "solar_uncertainty", "seed"):
            self._scenario[key] = scenario.get(key)
            out[key] = self._scenario[key]
        self.last_message = "Test case scenario was set successfully."
        return out

    def get_kpis(self) -> dict[str, float | None]:
        energy_kwh = sum(self._hist["hea_P_y"][1:]) * self._step / 3.6e6 / 48.0
        self.last_message = "Queried KPIs successfully."
        return {
            "tdis_tot": 0.0,
            "idis_tot": 0.0,
            "ener_tot": energy_kwh,
            "cost_tot": energy_kwh * 0.0535,
            "emis_tot": energy_kwh * 0.5,
            "pele_tot": None,
            "pgas_tot": None,
            "pdih_tot": None,
            "time_rat": None,
        }

    def stop(self) -> None:
        self.stopped = True
        self.last_message = ""
