"""Embedded BOPTEST emulator: BOPTEST's test-case semantics around a pluggable physics model.

:class:`EmbeddedEmulator` implements :class:`cases.interface.Emulator` with the semantics of
BOPTEST's ``testcase.py`` (docs/boptest.md §1.5): select state, ``initialize`` with warmup under
baseline control, step, ``advance`` with validation / clipping / sticky overrides, 30-s result
storage, ``results`` windows, forecasts, scenarios, KPIs. Everything that is physics (zone
temperatures, powers, the baseline controller) lives in a :class:`CasePhysics` plug-in.

Writing a physics plug-in
-------------------------
A physics object is any object with these members (see :class:`CasePhysics`)::

    class MyPhysics:
        spec: CaseSpec                       # cases.specs.get_spec("<case>")

        def reset(self, start_time_s: float, boundary: BoundaryData) -> dict[str, float]:
            '''Reset the model state to the start of a (warmup) simulation at start_time_s
            (baseline control, no override). Return the state at start_time_s: a float for
            EVERY measurement in spec.measurements and EVERY "<stem>_u" in spec.inputs (the
            value in effect: the baseline controller's signal).'''

        def simulate(self, t0_s: float, t1_s: float, overrides: Mapping[str, float],
                     boundary: BoundaryData) -> dict[str, np.ndarray]:
            '''Advance the internal state from t0_s (= end of the previous call, or the reset
            time) to t1_s > t0_s.
            overrides: {"<stem>_u": value} only for inputs whose "<stem>_activate" is 1, values
              already validated and clipped to [Minimum, Maximum]; held constant over the call.
              Inputs not in overrides follow the baseline controller.
            Return {"time": sample times, name: array shaped like "time"} for EVERY measurement
            and EVERY "<stem>_u" (value in effect: the override when overridden, else the
            baseline signal). Sample times: ascending, > t0_s, last exactly t1_s; BOPTEST stores
            int((t1-t0)/30) equal intervals (t0 + k (t1-t0)/n, k = 1..n; only t1 for spans
            < 30 s), see sample_times(); when "time" is omitted, sample_times(t0_s, t1_s) is
            assumed. Raise any exception on a simulation failure (the emulator turns it into
            BoptestError(500, "Failed to advance simulation: ...")).'''

Rules for the plug-in: no knowledge of REST, scenarios, KPIs or storage; deterministic given
(reset time, sequence of simulate calls); weather-station measurements should use
``boundary.weather_measured(point, times)`` and gains/occupancy ``boundary.lookup_zoh``; calls are
always chronological (``t0_s`` = end of the previous call, or the ``reset`` time).

Example
-------
>>> import numpy as np
>>> from cases.emulators.base import EmbeddedEmulator
>>> from cases.specs import get_spec
>>> class Still:  # a toy physics: everything constant
...     spec = get_spec("bestest_air")
...     def _state(self):
...         s = {m: 0.0 for m in self.spec.measurements}
...         s.update({u: i.minimum for u, i in self.spec.inputs.items()})
...         return s
...     def reset(self, start_time_s, boundary):
...         return self._state()
...     def simulate(self, t0_s, t1_s, overrides, boundary):
...         times = np.arange(t0_s + 30.0, t1_s + 1e-9, 30.0)
...         s = self._state(); s.update(overrides)
...         return {"time": times, **{k: np.full(len(times), v) for k, v in s.items()}}
>>> emu = EmbeddedEmulator(Still())
>>> emu.initialize(0, 0)["time"], emu.set_step(900)["step"]
(0.0, 900.0)
>>> emu.advance({"fcu_oveFan_u": 0.5, "fcu_oveFan_activate": 1})["fcu_oveFan_u"]
0.5
>>> len(emu.get_results(["fcu_oveFan_u"], 0, 900)["time"])
31
"""

from __future__ import annotations

import math
import time as _time
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol, cast, runtime_checkable

import numpy as np

from cases.boundary import BoundaryData, temperature_error, uncertain_forecast
from cases.interface import BoptestError, BoptestWarning
from cases.kpi import PRICE_SCENARIOS, KpiReport, compute_kpis
from cases.specs import CaseSpec

__all__ = ["BOPTEST_VERSION", "SAMPLE_S", "CasePhysics", "EmbeddedEmulator", "sample_times"]

_VERSION_FILE = Path(__file__).resolve().parents[1] / "data" / "version.txt"


def _read_version() -> str:
    """BOPTEST's version file as vendored in ``cases/data`` (``scripts/vendor_boptest.py``), byte for byte."""
    try:
        return _VERSION_FILE.read_bytes().decode("utf-8")
    except OSError:  # pragma: no cover - a package without its data
        return "1.0.0-dev\n"


#: What ``get_version``, ``GET /version`` and the submit payload report: the content of BOPTEST's
#: version file, trailing newline included (BOPTEST's web server sends the file as read, untrimmed).
BOPTEST_VERSION = _read_version()
#: Result storage interval (s).
SAMPLE_S = 30.0
_WARMUP_S = 7 * 86400.0
_TEST_S = 14 * 86400.0
_UNCERTAINTY_LEVELS = ("none", "low", "medium", "high")
_FLOAT_MSG = "Value must be a float, integer, or string able to be converted to a float, but is"


@runtime_checkable
class CasePhysics(Protocol):
    """Physics plug-in of an embedded emulator (see the module docstring for the contract)."""

    spec: CaseSpec

    def reset(self, start_time_s: float, boundary: BoundaryData) -> dict[str, float]: ...

    def simulate(
        self, t0_s: float, t1_s: float, overrides: Mapping[str, float], boundary: BoundaryData
    ) -> dict[str, np.ndarray]: ...


def _to_float(value: Any) -> float:
    """``float(value)`` as BOPTEST does; raises ``ValueError``/``TypeError``."""
    return float(value)


def sample_times(t0_s: float, t1_s: float) -> np.ndarray:
    """BOPTEST's stored sample times of a simulation from ``t0_s`` to ``t1_s``.

    ``n = int((t1 - t0) / 30)`` equal intervals (``t0 + k (t1 - t0)/n``, k = 1..n), or only
    ``t1`` when the span is shorter than 30 s; empty when ``t1 <= t0``.
    """
    span = t1_s - t0_s
    if span <= 0:
        return np.empty(0)
    n = int(span / SAMPLE_S)
    if n < 1:
        return np.array([float(t1_s)])
    out = t0_s + span * np.arange(1, n + 1) / n
    out[-1] = t1_s
    return out


class EmbeddedEmulator:
    """A BOPTEST test case run in-process, with BOPTEST's REST semantics.

    Parameters
    ----------
    physics : CasePhysics
        The physics plug-in; ``physics.spec`` names the case.
    boundary : BoundaryData, optional
        Boundary data; default the shared instance of the case.
    clock : callable, optional
        Wall clock (s) for ``time_rat``; default :func:`time.time`.

    Notes
    -----
    After construction the emulator is in BOPTEST's post-``select`` state: step =
    ``config.json`` step (3600 s), ``initialize(0, 0)`` done, scenario
    ``{"electricity_price": "constant", "time_period": None, "temperature_uncertainty": None,
    "solar_uncertainty": None, "seed": None}``. Every method returns BOPTEST's ``payload``;
    the ``message`` is in :attr:`last_message`; errors raise :class:`BoptestError`.

    Deviation from BOPTEST: an input activated (``_activate`` = 1) without any ``_u`` value ever
    sent since the last initialisation keeps its baseline signal (BOPTEST would use the FMU's
    default input value).
    """

    # the time-major result store (``time`` then every stored signal) and its filled row count,
    # set by every initialisation
    _buf: np.ndarray
    _n: int

    def __init__(
        self,
        physics: CasePhysics,
        boundary: BoundaryData | None = None,
        clock: Callable[[], float] | None = None,
    ) -> None:
        self.physics = physics
        self.spec: CaseSpec = physics.spec
        self.boundary = boundary if boundary is not None else BoundaryData.for_case(
            self.spec.name)
        self._clock = clock if clock is not None else _time.time
        self.last_message = ""
        self._stopped = False
        self._measurements = tuple(self.spec.measurements)
        self._u_names = tuple(self.spec.inputs)
        self._input_names = tuple(self.spec.inputs_payload)
        self._step = float(self.spec.step_s)
        self.scenario: dict[str, Any] = {
            "electricity_price": "constant", "time_period": None,
            "temperature_uncertainty": None, "solar_uncertainty": None, "seed": None}
        self._forecaster_state: dict[str, Any] = {}
        self._rng = np.random.RandomState()
        self._initialize(float(self.spec.start_time_s), float(self.spec.warmup_period_s), None)
        self.last_message = ""

    # ------------------------------------------------------------------------------ helpers
    def _check_alive(self) -> None:
        if self._stopped:
            raise BoptestError(400, f"Invalid testid: test of {self.spec.name} was stopped.")

    def _fail(self, status: int, message: str, payload: Any = None) -> BoptestError:
        self.last_message = message
        return BoptestError(status, message, payload)

    def _state_payload(self) -> dict[str, float]:
        out: dict[str, float] = {"time": float(self._time)}
        for m in self._measurements:
            out[m] = float(self._state[m])
        for name in self._input_names:
            out[name] = float(self._state[name])
        return out

    def _store(self, times: np.ndarray, values: Mapping[str, np.ndarray]) -> None:
        """Append samples to the growable, time-major result store (amortised O(1))."""
        m = len(times)
        need = self._n + m
        if need > self._buf.shape[0]:
            cap = max(need, 2 * self._buf.shape[0], 1024)
            buf = np.empty((cap, self._buf.shape[1]))
            buf[: self._n] = self._buf[: self._n]
            self._buf = buf
        self._buf[self._n:need, 0] = times
        for j, k in enumerate(self._store_keys, start=1):
            self._buf[self._n:need, j] = values[k]
        self._n = need

    def _stored(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Return the stored ``time`` and signals (read-only views of the first ``n`` rows)."""
        view = self._buf[: self._n]
        t = view[:, 0]
        return t, {k: view[:, j] for j, k in enumerate(self._store_keys, start=1)}

    def _activate_values(self) -> dict[str, float]:
        # the ``_activate`` entries are never None (0.0 from every initialisation, then 0.0 or 1.0)
        return {u[:-2] + "_activate": float(cast(float, self._fmu[u[:-2] + "_activate"])) for u in self._u_names}

    def _overrides(self) -> dict[str, float]:
        out = {}
        for u in self._u_names:
            value = self._fmu[u]
            if self._fmu[u[:-2] + "_activate"] == 1.0 and value is not None:
                out[u] = float(value)
        return out

    def _run(self, t0: float, t1: float, overrides: Mapping[str, float]) -> None:
        if not t1 > t0:
            return
        res = self.physics.simulate(t0, t1, dict(overrides), self.boundary)
        times = (np.asarray(res["time"], dtype=float) if "time" in res
                 else sample_times(t0, t1))
        if times.ndim != 1 or times.size == 0 or abs(times[-1] - t1) > 1e-6 or times[0] <= t0:
            raise RuntimeError(f"physics.simulate returned sample times {times!r}; expected "
                               f"ascending times in ({t0}, {t1}] ending at {t1}")
        acts = self._activate_values()
        values: dict[str, np.ndarray] = {}
        for k in self._measurements + self._u_names:
            if k not in res:
                raise RuntimeError(f"physics.simulate did not return {k!r}")
            v = np.asarray(res[k], dtype=float)
            if v.shape != times.shape:
                raise RuntimeError(f"physics.simulate returned shape {v.shape} for {k!r}, "
                                   f"expected {times.shape}")
            values[k] = v
        for k, a in acts.items():
            values[k] = np.full(times.shape, a)
        self._store(times, values)
        self._time = float(times[-1])
        self._state = {k: float(v[-1]) for k, v in values.items()}

    def _initialize(self, start: float, warmup: float, final: float | None) -> dict[str, float]:
        self._fmu: dict[str, float | None] = {n: (0.0 if n.endswith("_activate") else None)
                                              for n in self._input_names}
        self._store_keys = self._measurements + self._input_names
        self._buf = np.empty((0, 1 + len(self._store_keys)))
        self._n = 0
        self._elapsed_ratios: list[float] = []
        self._tic: float | None = None
        t_w = max(start - warmup, 0.0)
        init = self.physics.reset(t_w, self.boundary)
        state = {k: float(init[k]) for k in self._measurements + self._u_names}
        state.update(self._activate_values())
        self._store(np.array([t_w]), {k: np.array([v]) for k, v in state.items()})
        self._time, self._state = t_w, state
        self._run(t_w, start, {})
        self._start_time = float(start)
        self._end_time = math.inf if final is None else float(final)
        self.scenario_end = False
        return self._state_payload()

    # ------------------------------------------------------------------------------ API
    def get_name(self) -> dict[str, str]:
        """``{"name": <test case>}``."""
        self._check_alive()
        self.last_message = "Queried the name of the test case successfully."
        return {"name": self.spec.name}

    def get_version(self) -> dict[str, str]:
        r"""``{"version": BOPTEST_VERSION}``: BOPTEST's version file, untrimmed (``"1.0.0-dev\n"``)."""
        self.last_message = "Queried the version number successfully."
        return {"version": BOPTEST_VERSION}

    def get_step(self) -> float:
        """Control step (s)."""
        self._check_alive()
        self.last_message = "Queried the control step successfully."
        return float(self._step)

    def set_step(self, step: float) -> dict[str, float]:
        """Set the control step (s); non-numeric or negative -> 400; 0 accepted."""
        self._check_alive()
        try:
            value = _to_float(step)
        except (TypeError, ValueError):
            raise self._fail(400, f"Invalid value {step} for parameter step. {_FLOAT_MSG} "
                                  f"{type(step)}.") from None
        if value < 0 or math.isnan(value):
            raise self._fail(400, f"Invalid value {value} for parameter step. Value must not "
                                  "be negative.")
        self._step = value
        self.last_message = "Control step set successfully."
        return {"step": value}

    def get_inputs(self) -> dict[str, dict[str, Any]]:
        """BOPTEST's ``/inputs`` payload."""
        self._check_alive()
        self.last_message = "Queried the inputs successfully."
        return {k: dict(v) for k, v in self.spec.inputs_payload.items()}

    def get_measurements(self) -> dict[str, dict[str, Any]]:
        """BOPTEST's ``/measurements`` payload."""
        self._check_alive()
        self.last_message = "Queried the measurements successfully."
        return {k: dict(v) for k, v in self.spec.measurements_payload.items()}

    def get_forecast_points(self) -> dict[str, dict[str, Any]]:
        """BOPTEST's ``/forecast_points`` payload."""
        self._check_alive()
        self.last_message = "Queried the forecast points and their meta-data successfully."
        return {k: dict(v) for k, v in self.spec.forecast_points_payload.items()}

    def initialize(
        self, start_time: float, warmup_period: float, final_time: float | None = None
    ) -> dict[str, float]:
        """Reset and simulate a baseline warmup from ``max(start - warmup, 0)`` to ``start``.

        The warmup is stored (``get_results``) but KPIs start at ``start_time``. Every override
        is cleared; the test ends at ``final_time`` (default: never).
        """
        self._check_alive()
        vals = []
        for key, v in (("start_time", start_time), ("warmup_period", warmup_period)):
            try:
                vals.append(_to_float(v))
            except (TypeError, ValueError):
                raise self._fail(400, f"Invalid value {v} for parameter {key}. {_FLOAT_MSG} "
                                      f"{type(v)}.") from None
        for key, f in zip(("start_time", "warmup_period"), vals):
            if f < 0 or math.isnan(f):
                raise self._fail(400, f"Invalid value {f} for parameter {key}. Value must not "
                                      "be negative.")
        final = None
        if final_time is not None:
            try:
                final = _to_float(final_time)
            except (TypeError, ValueError):
                raise self._fail(400, f"Invalid value {final_time} for parameter final_time. "
                                      f"{_FLOAT_MSG} {type(final_time)}.") from None
        try:
            if not (math.isfinite(vals[0]) and math.isfinite(vals[1])):
                raise ValueError("start_time and warmup_period must be finite")
            payload = self._initialize(vals[0], vals[1], final)
        except BoptestError:
            raise
        except Exception as exc:  # simulation failure
            raise self._fail(500, f"Failed to initialize test simulation: {exc}.") from exc
        self.last_message = (f"Test simulation initialized successfully to {vals[0]}s with "
                             f"warmup period of {vals[1]}s.")
        return payload

    def _parse_advance(self, u: Mapping[str, Any]) -> tuple[dict[str, float], list[str]]:
        parsed: dict[str, float] = {}
        warns: list[str] = []
        for key, value in u.items():
            if key not in self.spec.inputs_payload:
                raise self._fail(400, f"Unexpected input variable: {key}.")
            if value is None:
                continue
            if key.endswith("_activate"):
                if isinstance(value, str) and value in ("True", "true", "False", "false"):
                    parsed[key] = 1.0 if value in ("True", "true") else 0.0
                    continue
                try:
                    f = _to_float(value)
                except (TypeError, ValueError):
                    f = math.nan
                if f not in (0.0, 1.0):
                    raise self._fail(400, f"Invalid value {value} and/or type {type(value)} for "
                                          f"input {key}. Input must be a boolean, float, integer,"
                                          " string, or unicode able to be converted to a 1 or 0 "
                                          "(or 'T[t]rue' or 'F[f]alse').")
                parsed[key] = f
                continue
            try:
                f = _to_float(value)
            except (TypeError, ValueError):
                f = math.nan
            if math.isnan(f):  # BOPTEST would hand NaN to the model and fail with a 500
                raise self._fail(400, f"Invalid value {value} for input {key}. {_FLOAT_MSG} "
                                      f"{type(value)}.")
            spec = self.spec.inputs[key]
            meta = self.spec.inputs_payload[key]
            msg = None
            if f > spec.maximum:
                msg = (f"WARNING: value of {f} for {key} is above maximum of {meta['Maximum']}.  "
                       f"Using {meta['Maximum']}. ")
                f = spec.maximum
            elif f < spec.minimum:
                msg = (f"WARNING: value of {f} for {key} is below minimum of {meta['Minimum']}.  "
                       f"Using {meta['Minimum']}. ")
                f = spec.minimum
            if msg is not None:
                warns.insert(0, msg + ";")  # BOPTEST: alert = message + ';' + alert
            parsed[key] = f
        return parsed, warns

    def advance(self, u: Mapping[str, Any] | None = None) -> dict[str, float]:
        """Simulate one control step with the given overrides (docs/boptest.md §1.5.5).

        Parameters
        ----------
        u : mapping, optional
            Any subset of ``<stem>_u`` / ``<stem>_activate``. Unknown keys -> 400
            ``"Unexpected input variable: <key>."``; ``None`` values are skipped; ``_u`` values
            outside their bounds are clipped (message and :class:`BoptestWarning`); values are
            sticky until changed or re-initialised; an override acts only while its
            ``_activate`` is 1.

        Returns
        -------
        dict
            Full state at the end of the step (``time``, every measurement, every input), or
            ``{}`` when the scenario end was already reached.
        """
        self._check_alive()
        now = self._clock()
        if self._tic is not None:
            self._elapsed_ratios.append((now - self._tic) / self._step if self._step > 0
                                        else math.inf)
        u = {} if u is None else u
        if not isinstance(u, Mapping):
            raise self._fail(400, f"Invalid control input: expected a mapping, received "
                                  f"{type(u)}.")
        parsed, warns = self._parse_advance(u)
        if self._time >= self._end_time:
            self.scenario_end = True
            self.last_message = "End of test case scenario time period reached."
            return {}
        for k, v in parsed.items():
            self._fmu[k] = v
        t0 = self._time
        t1 = min(t0 + self._step, self._end_time)
        try:
            if not math.isfinite(t1):
                raise ValueError(f"cannot simulate to t = {t1} (step {self._step}, end time "
                                 f"{self._end_time})")
            self._run(t0, t1, self._overrides())
        except Exception as exc:
            import traceback
            raise self._fail(500, f"Failed to advance simulation: {exc}.",
                             traceback.format_exc()) from exc
        self._time = t1
        if self._time >= self._end_time:
            self.scenario_end = True
        if warns:
            self.last_message = "".join(warns)
            warnings.warn(self.last_message, BoptestWarning, stacklevel=2)
        else:
            self.last_message = f"Advanced simulation successfully from {t0}s to {t1}s."
        self._tic = self._clock()
        return self._state_payload()

    def get_results(
        self, point_names: Sequence[str] | str, start_time: float, final_time: float
    ) -> dict[str, list[float]]:
        """Return the stored 30-s trajectories of measurements/inputs within ``[start_time, final_time]``."""
        self._check_alive()
        names = [point_names] if isinstance(point_names, str) else list(point_names)
        bounds = []
        for key, v in (("start_time", start_time), ("final_time", final_time)):
            try:
                bounds.append(_to_float(v))
            except (TypeError, ValueError):
                raise self._fail(400, f"Invalid value {v} for parameter {key}. {_FLOAT_MSG} "
                                      f"{type(v)}.") from None
        for p in names:
            if p != "time" and p not in self._store_keys:
                raise self._fail(400, f"Invalid point name {p} in parameter point_names.  Check "
                                      "lists of available inputs and measurements.")
        out: dict[str, list[float]] = {}
        if names:
            t, d = self._stored()
            lo, hi = bounds
            if (t[0] < lo and not np.any(t >= lo)) or (t[-1] > hi and not np.any(t <= hi)):
                # BOPTEST indexes the first sample >= start / last <= final: IndexError -> 500
                raise self._fail(500, "Failed to query simulation results: no stored sample in "
                                      f"the window [{lo}, {hi}] (stored {t[0]} to {t[-1]}).")
            m = (t >= lo) & (t <= hi)
            for p in names:
                out[p] = [float(x) for x in (t if p == "time" else d[p])[m]]
            out["time"] = [float(x) for x in t[m]]
        self.last_message = f"Queried results data successfully for point names {names}."
        return out

    def get_forecast(
        self, point_names: Sequence[str] | str, horizon: float, interval: float
    ) -> dict[str, list[float]]:
        """Forecast of boundary points from the current time (docs/boptest.md §1.5.7)."""
        self._check_alive()
        names = [point_names] if isinstance(point_names, str) else list(point_names)
        try:
            h = _to_float(horizon)
        except (TypeError, ValueError):
            raise self._fail(400, f"Invalid value {horizon} for parameter horizon. {_FLOAT_MSG} "
                                  f"{type(horizon)}.") from None
        if h < 0 or math.isnan(h):
            raise self._fail(400, f"Invalid value {h} for parameter horizon. Value must "
                                  "not be negative.")
        try:
            dt = _to_float(interval)
        except (TypeError, ValueError):
            raise self._fail(400, f"Invalid value {interval} for parameter interval. "
                                  f"{_FLOAT_MSG} {type(interval)}.") from None
        if not dt > 0:
            raise self._fail(400, f"Invalid value {dt} for parameter interval. Value must "
                                  "be positive.")
        invalid = [str(p) for p in names if p not in self.spec.forecast_points]
        if invalid:
            raise self._fail(400, f"Invalid point name(s) {invalid} in parameter point_names.  "
                                  "Check list of available forecast points.")
        message = "Queried the forecast data successfully."
        unc = {"TDryBul": self.scenario["temperature_uncertainty"],
               "HGloHor": self.scenario["solar_uncertainty"]}
        for p, level in unc.items():
            if level is not None and p in names:
                kind = "temperature" if p == "TDryBul" else "solar"
                if h > 48 * 3600.0:
                    raise self._fail(400, f"Invalid value {h} for parameter horizon. Value "
                                          f"must <= 48 hours in a {kind}_uncertainty scenario.")
                if dt != 3600.0:
                    message = (f"Value {dt} for parameter interval. Note that error model for "
                               f"{kind}_uncertainty scenario validated at hourly intervals.")
        try:
            if not math.isfinite(h) or h / dt > 1e7:
                raise ValueError(f"forecast of {h} s at {dt} s intervals is too long")
            out = self.boundary.forecast(names, self._time, h, dt)
            self._apply_uncertainty(names, h, out)
        except Exception as exc:
            raise self._fail(500, f"Failed to query the test case forecast data: {exc}") from exc
        self.last_message = message
        return out

    def _apply_uncertainty(self, names: Sequence[str], horizon: float,
                           out: dict[str, Any]) -> None:
        """BOPTEST's ``Forecaster`` uncertainty logic, including its persistent state.

        The hourly error is regenerated only when the hour-floored time or the horizon changes
        (a state shared by both variables and kept across ``initialize``/``scenario`` calls, as
        BOPTEST's forecaster object is); the seed applied is ``int(seed + current time)``.
        """
        temp = self.scenario["temperature_uncertainty"]
        sol = self.scenario["solar_uncertainty"]
        if temp is None and sol is None:
            return
        st = self._forecaster_state
        start = self._time - (self._time % 3600.0)
        stop = start + horizon
        index = np.arange(start, stop + 0.1 + 3600.0, 3600.0).astype(int)
        if "start" not in st:
            st["start"], st["stop"] = start, stop
        update = (start != st["start"]) or (stop != st["stop"])
        if update:
            st["start"], st["stop"] = start, stop
        seed = self.scenario["seed"]
        applied = None if seed is None else int(seed + self._time)
        n = int((horizon + 3600.0) / 3600.0 + 1)
        times = np.asarray(out["time"], dtype=float)
        if "TDryBul" in names and temp is not None:
            if "temp_error" not in st or update:
                rng = self._rng if applied is None else np.random.RandomState(applied)
                st["temp_error"] = temperature_error(temp, n, rng)
            det = self.boundary.lookup("TDryBul", index.astype(float))
            out["TDryBul"] = np.interp(times, index, det - st["temp_error"]).tolist()
        if "HGloHor" in names and sol is not None:
            if "solar" not in st or update:
                det = self.boundary.lookup("HGloHor", index.astype(float))
                st["solar"] = uncertain_forecast("HGloHor", sol, det, horizon, applied,
                                                 rng=self._rng)
            out["HGloHor"] = np.interp(times, index, st["solar"]).tolist()

    def get_scenario(self) -> dict[str, Any]:
        """Return the current scenario dict (``time_period`` is the period name or ``None``)."""
        self._check_alive()
        self.last_message = "Queried current test case for scenario successfully."
        return dict(self.scenario)

    def set_scenario(self, scenario: Mapping[str, Any]) -> dict[str, Any]:
        """Set the scenario with BOPTEST's validation order and reset rules (section 1.5.8).

        Keys are handled in order (price, time period, temperature and solar uncertainty, seed);
        a 400 on a later key leaves earlier keys applied. An omitted price or period is kept,
        omitted uncertainties and seed are reset to ``None``; seed 0 counts as omitted. A given
        ``time_period`` initialises a 7-day warmup + 14-day test around the scenario day. The
        payload echoes the values set by this call (``None`` for the others) with
        ``time_period`` = the initialisation state.
        """
        self._check_alive()
        if not isinstance(scenario, Mapping):
            raise self._fail(400, f"Invalid scenario: expected a mapping, received "
                                  f"{type(scenario)}.")
        sc = {k: scenario.get(k) for k in ("electricity_price", "time_period",
                                           "temperature_uncertainty", "solar_uncertainty",
                                           "seed")}
        payload: dict[str, Any] = {k: None for k in sc}
        missing = [f"{p} for {kind} uncertainty"
                   for key, p, kind in (("temperature_uncertainty", "TDryBul", "temperature"),
                                        ("solar_uncertainty", "HGloHor", "solar"))
                   if sc[key] and p not in self.spec.forecast_points]
        if missing:
            raise self._fail(400, "Scenario parameters are set for uncertainty, but the forecast "
                                  f"variables do not include: {', '.join(missing)}.")
        price = sc["electricity_price"]
        if price:
            if price not in PRICE_SCENARIOS:
                raise self._fail(400, f"Scenario parameter electricy_price is {price}, but "
                                      "should be 'constant', 'dynamic', or 'highly_dynamic'.")
            self.scenario["electricity_price"] = price
            payload["electricity_price"] = price
        period = sc["time_period"]
        if period:
            if period not in self.spec.days:
                raise self._fail(400, f"Scenario parameter time_period is {period}, but should "
                                      f"be one of the following: {list(self.spec.days)}.")
            self.scenario["time_period"] = period
        for key in ("temperature_uncertainty", "solar_uncertainty"):
            level = sc[key]
            if level:
                if level not in _UNCERTAINTY_LEVELS:
                    raise self._fail(400, f"Scenario parameter {key} is {level}, but should be "
                                          "'none', 'low', 'medium', or 'high'.")
                self.scenario[key] = None if level == "none" else level
                payload[key] = self.scenario[key]
            else:
                self.scenario[key] = None
        seed = sc["seed"]
        if seed:
            if not (isinstance(seed, int) and seed >= 0):
                raise self._fail(400, f"Scenario parameter seed is {seed}, but should be a "
                                      "non-negative integer.")
            self.scenario["seed"] = seed
            payload["seed"] = seed
        else:
            self.scenario["seed"] = None
        if period:
            start = self.spec.days[period] * 86400.0 - _WARMUP_S
            try:
                payload["time_period"] = self._initialize(start, _WARMUP_S, start + _TEST_S)
            except Exception as exc:
                raise self._fail(500, f"Failed to initialize test simulation: {exc}.") from exc
        self.last_message = "Test case scenario was set successfully."
        return payload

    def kpi_report(self) -> KpiReport:
        """KPIs with their per-element breakdowns (``kpi_disaggregated``)."""
        t, d = self._stored()
        m = t >= self._start_time
        return compute_kpis(t[m], {k: v[m] for k, v in d.items()}, self.spec.kpi_signals,
                            self.boundary, self.spec.area_m2,
                            self.scenario["electricity_price"], self._elapsed_ratios)

    def get_kpis(self) -> dict[str, float | None]:
        """Core KPIs from the test start (``GET /kpi``)."""
        self._check_alive()
        try:
            totals = self.kpi_report().totals
        except Exception as exc:
            raise self._fail(500, f"Failed to query KPIs: {exc}") from exc
        self.last_message = "Queried KPIs successfully."
        return totals

    def get_kpis_disaggregated(self) -> dict[str, dict[str, float] | None]:
        """Per-element KPI dicts (not a BOPTEST route at 1.0.0-dev; see docs/boptest.md §1.5.12)."""
        self._check_alive()
        self.last_message = "Queried disaggregated KPIs successfully."
        return self.kpi_report().disaggregated()

    @property
    def time(self) -> float:
        """Current simulation time (s)."""
        return float(self._time)

    @property
    def start_time(self) -> float:
        """Test start time of the last initialisation (s)."""
        return self._start_time

    @property
    def end_time(self) -> float:
        """Test end time (s; ``inf`` if open-ended)."""
        return self._end_time

    def stop(self) -> None:
        """Stop the test; later calls raise ``BoptestError(400)`` (as an expired testid)."""
        self._stopped = True
        self._buf = np.empty((0, 1 + len(self._store_keys)))
        self._n = 0
        self.last_message = "Test stopped."
