"""A one-zone emulator of the ``toy_zone`` case of ``test_registry`` that honours the emulator contract.

First-order zone: ``C dT/dt = (T_out - T)/R + P_hvac``, the HVAC a proportional controller towards
the set-point ``oveTSet_u`` (default schedule 21 degC from 7 to 19 h, 16 degC otherwise). Used to
test the registry, :func:`cases.contract.check_emulator` and its broken variants.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from cases.interface import BoptestError

YEAR = 365 * 86400.0


class ToyEmulator:
    """Contract-conforming one-zone emulator (see the module docstring)."""

    last_message = ""

    def __init__(self) -> None:
        self._step = 900.0
        self.time = 0.0
        self.T = 294.15
        self.u: dict[str, float] = {}
        self.end_time = math.inf
        self._log: list[tuple[float, float, float]] = []

    @staticmethod
    def _out(t: float) -> float:
        return 278.15 + 5.0 * math.sin(2 * math.pi * (t / 86400.0 - 0.3))

    @staticmethod
    def _band(t: float) -> tuple[float, float]:
        h = (t % 86400.0) / 3600.0
        return (294.15, 297.15) if 7 <= h < 19 else (288.15, 303.15)

    def _setpoint(self) -> float:
        if self.u.get("oveTSet_activate", 0.0) >= 0.5:
            return self.u["oveTSet_u"]
        return 294.15 if 7 <= (self.time % 86400.0) / 3600.0 < 19 else 289.15

    def _state(self, power: float) -> dict[str, float]:
        s = {"time": self.time, "reaTZon_y": self.T, "reaPEle_y": power}
        s["oveTSet_u"] = self._setpoint()
        s["oveTSet_activate"] = float(self.u.get("oveTSet_activate", 0.0))
        return s

    def _run(self, seconds: float) -> float:
        n = max(1, int(round(seconds / 60.0)))
        dt, energy = seconds / n, 0.0
        for _ in range(n):
            p = max(0.0, 2000.0 * (self._setpoint() - self.T))
            self.T += dt * ((self._out(self.time) - self.T) / (0.01 * 5e5) + p / 5e5)
            self.time += dt
            energy += p * dt / 0.35  # COP 0.35 -> electric
        power = energy / seconds
        self._log.append((self.time, self.T, power))
        return power

    def get_name(self) -> dict[str, str]:
        return {"name": "toy_zone"}

    def get_version(self) -> dict[str, str]:
        return {"version": "toy-1"}

    def get_step(self) -> float:
        return self._step

    def set_step(self, step: float) -> dict[str, float]:
        self._step = float(step)
        return {"step": self._step}

    def initialize(self, start_time: float, warmup_period: float, final_time: float | None = None) -> dict[str, float]:
        self.time, self.T, self.u, self._log = max(0.0, start_time - warmup_period), 292.15, {}, []
        if start_time > self.time:
            self._run(start_time - self.time)
        self._log = []
        self.end_time = float(final_time) if final_time is not None else YEAR
        return self._state(0.0)

    def advance(self, u: Mapping[str, Any] | None = None) -> dict[str, float]:
        for k, v in dict(u or {}).items():
            if k not in ("oveTSet_u", "oveTSet_activate"):
                raise BoptestError(400, f"Unexpected input variable: {k}.")
            self.u[k] = min(max(float(v), 288.15), 300.15) if k == "oveTSet_u" else float(v)
        return self._state(self._run(self._step))

    def get_inputs(self) -> dict[str, dict[str, Any]]:
        from cases.specs import get_spec

        return {k: dict(v) for k, v in get_spec("toy_zone").inputs_payload.items()}

    def get_measurements(self) -> dict[str, dict[str, Any]]:
        return {"reaTZon_y": {"Unit": "K"}, "reaPEle_y": {"Unit": "W"}}

    def get_forecast_points(self) -> dict[str, dict[str, Any]]:
        return {k: {"Unit": u} for k, u in (("TDryBul", "K"), ("HGloHor", "W/m2"), ("LowerSetp[z]", "K"),
                                            ("UpperSetp[z]", "K"),
                                            ("PriceElectricPowerConstant", "EUR/kWh"))}

    def get_forecast(self, point_names: Sequence[str], horizon: float, interval: float) -> dict[str, list[float]]:
        n = int(horizon // interval) + 1
        times = [self.time + i * interval for i in range(n)]
        out: dict[str, list[float]] = {"time": times}
        for name in point_names:
            if name == "TDryBul":
                out[name] = [self._out(t) for t in times]
            elif name == "HGloHor":
                out[name] = [max(0.0, 400.0 * math.sin(2 * math.pi * (t / 86400.0 - 0.25))) for t in times]
            elif name == "LowerSetp[z]":
                out[name] = [self._band(t)[0] for t in times]
            elif name == "UpperSetp[z]":
                out[name] = [self._band(t)[1] for t in times]
            elif name == "PriceElectricPowerConstant":
                out[name] = [0.2] * n
            else:
                raise BoptestError(400, f"Unknown forecast point: {name}.")
        return out

    def get_results(self, point_names: Sequence[str], start_time: float, final_time: float) -> dict[str, list[float]]:
        rows = [r for r in self._log if start_time <= r[0] <= final_time]
        return {"time": [r[0] for r in rows], **{n: [r[1] if n == "reaTZon_y" else r[2] for r in rows]
                                                  for n in point_names}}

    def get_scenario(self) -> dict[str, Any]:
        return {"electricity_price": "constant", "time_period": None}

    def set_scenario(self, scenario: Mapping[str, Any]) -> dict[str, Any]:
        if scenario.get("time_period") is not None:
            raise BoptestError(400, "toy_zone has no time periods.")
        return {"electricity_price": scenario.get("electricity_price", "constant"), "time_period": None}

    def get_kpis(self) -> dict[str, float | None]:
        e = sum(r[2] for r in self._log) * self._step / 3.6e6 / 50.0
        return {"ener_tot": e, "cost_tot": 0.2 * e, "tdis_tot": 0.0, "idis_tot": None}

    def stop(self) -> None:
        self._log = []


def make_toy() -> ToyEmulator:
    """Factory of the ``toy_zone`` case."""
    return ToyEmulator()
