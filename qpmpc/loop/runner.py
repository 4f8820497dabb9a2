r"""Closed-loop runs on any BOPTEST emulator (embedded, our server, or the real service) (docs/design.md §6).

Each control step at time ``τ``:

1. the last ``/advance`` (or ``/initialize``) payload gives ``y[0]``; it enters the lag history
   (a NaN entry keeps the previous value in the history, and this step falls back);
2. ``/forecast`` of the formulation's points for ``N·Δt`` at ``Δt`` (a failed request reuses the
   previous forecast shifted by one step); derived clock disturbances (``tod_sin``, ``tod_cos``)
   come from the forecast's ``time`` (BOPTEST's step start times; ``τ + kΔt`` if absent);
3. the controller plans (a failure falls back: shifted plan, then the case's own controller);
4. ``/advance`` with the first input and ``_activate = 1`` (or every ``_activate = 0`` on the
   safe fallback); a lost connection is retried with backoff;
5. the applied input and ``d[0]`` enter the histories.

Every fault and fallback is counted in :attr:`RunResult.faults` and the per-step ``source``.

The parts: :class:`~qpmpc.loop.forecast.ForecastSource` (step 2: the request and its bridge),
:class:`~qpmpc.loop.estimate.BandShift` (the offset-free comfort-band shift of ``offset_gain`` or an
``estimator``), :class:`~qpmpc.loop.recorder.Recorder` (what each step records into the
:class:`RunResult`) and :class:`LoopOptions` (the tuning and robustness knobs). The loop body of
:func:`run_closed_loop` reads as design §6: read the measurements, update the estimate, get the
forecasts, solve, apply the first input and advance; the controller shifts its plan as the next
step's warm start.
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpmpc.controller import MPCController, StepReport
from qpmpc.errors import ProblemError
from qpmpc.loop.estimate import BandShift
from qpmpc.loop.forecast import ForecastSource, retry
from qpmpc.loop.formulation import CaseFormulation
from qpmpc.loop.recorder import Recorder, RunResult, measure

__all__ = ["LoopOptions", "RunResult", "run_closed_loop", "run_baseline"]

@dataclass(frozen=True)
class LoopOptions:
    """Tuning and robustness knobs of a closed-loop run (see :func:`run_closed_loop`).

    Parameters
    ----------
    progress : bool
        Show a progress bar (tqdm) on stderr.
    retries, retry_wait_s : int, float
        Retries (exponential backoff from ``retry_wait_s``) of a request lost to a connection error.
    offset_gain : float
        Gain in [0, 1] of the filtered comfort-band shift (0 = off).

    Raises
    ------
    ProblemError
        ``offset_gain`` is not a number in [0, 1].
    """

    progress: bool = False
    retries: int = 3
    retry_wait_s: float = 0.5
    offset_gain: float = 0.0

    def __post_init__(self) -> None:
        g = self.offset_gain
        if not (isinstance(g, (int, float)) and 0.0 <= g <= 1.0):
            raise ProblemError(f"offset_gain: expected a number in [0, 1], got {g!r}")


class _History:
    """Lag buffers of measured outputs, applied inputs and past disturbances."""

    def __init__(self, p: int, q: int, r: int, y0: NDArray[np.float64], u0: NDArray[np.float64], nd: int,
                 clock: tuple[list[int], tuple[str, ...]] = ([], ()), step_s: float = 0.0) -> None:
        self.y = deque([y0.copy()] * p, maxlen=p)
        self.u = deque([u0.copy()] * max(q - 1, 1), maxlen=max(q - 1, 1))
        self.d: deque[NDArray[np.float64]] | None = deque(maxlen=r - 1) if r > 1 else None
        self.nd = nd
        self.clock_idx, self.clock_names = clock
        self.step_s = step_s

    def _repeat(self, d0: NDArray[np.float64], n: int, t_last_s: float) -> NDArray[np.float64]:
        """Return ``n`` rows of ``d0`` standing for the steps that start at ``t_last_s - (n-1..0) step_s``.

        Rows are oldest first: the first-step stand-in for unknown past disturbances, except the clock columns,
        whose past values are known exactly.
        """
        rows = np.tile(d0, (n, 1))
        if self.clock_idx:
            from cases.clock import clock_values

            rows[:, self.clock_idx] = clock_values(self.clock_names, t_last_s - self.step_s * np.arange(n - 1, -1, -1))
        return rows

    def push_y(self, y: NDArray[np.float64]) -> None:
        last = self.y[-1]
        self.y.append(np.where(np.isfinite(y), y, last))

    def push_ud(self, u: NDArray[np.float64], d0: NDArray[np.float64], t0_s: float) -> None:
        """Append the applied input and the disturbance ``d0`` of the step that started at ``t0_s``."""
        self.u.append(u.copy())
        if self.d is not None:
            if not self.d:  # first step: fill with the first forecast (none yet after a bad one)
                n = self.d.maxlen
                if n is None:  # not reached: __init__ bounds the deque at r - 1
                    raise RuntimeError("_History.d: expected a deque bounded at r - 1, got an unbounded one")
                if np.isfinite(d0).all():
                    self.d.extend(list(self._repeat(d0, n, t0_s)))
            else:
                self.d.append(d0.copy())

    def arrays(self, y_now: NDArray[np.float64], d0: NDArray[np.float64], r: int, t0_s: float
               ) -> tuple[NDArray[np.float64], ...]:
        """Lag arrays for the step starting at ``t0_s`` (``d0``: its disturbance)."""
        y = np.array(self.y)
        y[-1] = y_now  # the raw measurement (NaN makes this step fall back)
        u = np.array(self.u)
        if r == 1:
            d = np.zeros((0, self.nd))
        elif not self.d:
            d = self._repeat(d0, r - 1, t0_s - self.step_s)
        else:
            d = np.array(self.d)
        return y, u, d


def _start(emulator: Any, formulation: CaseFormulation, time_period: str | None, start_time_s: float | None,
           warmup_s: float, scenario_extra: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    emulator.set_step(formulation.step_s)
    scenario: dict[str, Any] = {"electricity_price": formulation.electricity_price, **dict(scenario_extra)}
    if time_period is not None:
        scenario["time_period"] = time_period
        payload = emulator.set_scenario(scenario)
        state = payload.get("time_period") if isinstance(payload, Mapping) else None
        if not isinstance(state, Mapping):
            raise RuntimeError("set_scenario: expected the initial measurements in payload['time_period'], "
                               f"got {type(state).__name__}")
    else:
        emulator.set_scenario(scenario)
        if start_time_s is None:
            raise ProblemError(
                "start_time_s: expected a start time (s of the year) when no time_period is given, got None")
        state = emulator.initialize(float(start_time_s), float(warmup_s))
        scenario["start_time_s"], scenario["warmup_s"] = float(start_time_s), float(warmup_s)
    return dict(state), scenario


def _resolve_lags(formulation: CaseFormulation, controller: MPCController | None,
                  lags: tuple[int, int, int] | None) -> tuple[int, int, int]:
    """Check the controller against the formulation; return the lags (default: its model's)."""
    f = formulation
    if controller is not None:
        pb = controller.solver.problem
        if (pb.ny, pb.nu, pb.nd, pb.horizon) != (f.ny, f.nu, f.nd, f.horizon):
            raise ProblemError(f"controller: expected a problem with (ny, nu, nd, N) = {(f.ny, f.nu, f.nd, f.horizon)} "
                               f"of the formulation, got {(pb.ny, pb.nu, pb.nd, pb.horizon)}")
        if lags is None:
            m = pb.model
            lags = (m.p, m.q, m.r)
    p, q, r = lags if lags is not None else (1, 1, 1)
    return p, q, r


def _options(options: LoopOptions | None, **knobs: Any) -> LoopOptions:
    """Return ``options``, or the options of the keyword ``knobs`` (not both)."""
    if options is None:
        return LoopOptions(**knobs)
    if not isinstance(options, LoopOptions):
        raise ProblemError(f"options: expected a LoopOptions, got {type(options).__name__}")
    defaults = {fl.name: fl.default for fl in fields(LoopOptions)}
    given = sorted(k for k, v in knobs.items() if v != defaults[k])
    if given:
        raise ProblemError(f"options: expected either options or the keywords {given}, got both")
    return options


def _initial_input(formulation: CaseFormulation, state: Mapping[str, Any]) -> NDArray[np.float64]:
    """Return the input history's stand-in before the first step (the measured inputs, clipped)."""
    f = formulation
    if f.actuator is not None:
        return np.nan_to_num(f.actuator.delivered_kw(state), nan=0.0)
    if f.fan_coil is not None:
        return np.zeros(f.nu)
    return np.clip(np.nan_to_num(measure(state, f.inputs), nan=0.0), f.u_min, f.u_max)


class _Log:
    """The run's fault counts and messages."""

    def __init__(self) -> None:
        self.faults: Counter[str] = Counter()
        self.messages: list[str] = []

    def add(self, fault: str | None, message: str) -> None:
        if fault is not None:
            self.faults[fault] += 1
        self.messages.append(message)


def _disturbance(f: CaseFormulation, fc: Mapping[str, NDArray[np.float64]], hist: _History, log: _Log,
                 t: int) -> tuple[NDArray[np.float64], bool]:
    """Return ``d[0]`` of the forecast and whether the forecast is valid (else the last ``d``)."""
    try:
        return (f.disturbance_forecast(fc, steps=1)[0] if f.nd else np.zeros(0)), True
    except ProblemError as exc:  # e.g. a non-finite time: this step falls back
        log.add("invalid_forecast", f"step {t}: {exc}")
        return (hist.d[-1].copy() if hist.d else np.full(f.nd, np.nan)), False


def _plan(controller: MPCController, f: CaseFormulation, band: BandShift, lags: tuple[NDArray[np.float64], ...],
          fc: Mapping[str, NDArray[np.float64]], valid: bool, y_now: NDArray[np.float64], log: _Log, t: int,
          state: Mapping[str, Any] | None = None) -> tuple[StepReport, dict[str, float]]:
    """Solve step ``t`` (or fall back) and return its report and the ``/advance`` payload.

    The controller shifts its plan as the next step's warm start (and fallback).
    """
    data = None
    if valid:
        try:
            y_arr, u_arr, d_arr = lags
            data = f.step_data(y_arr, u_arr, d_arr, fc, band.shift())
        except ProblemError as exc:  # a malformed forecast: the controller falls back
            log.add("invalid_forecast", f"step {t}: {exc}")
    rep = controller.step(data) if data is not None else controller.fallback("invalid forecast")
    if rep.source != "solution":
        solver_side = data is not None and np.isfinite(y_now).all()
        log.faults["solver_fallback" if solver_side else "data_fallback"] += 1
        if rep.message:
            log.messages.append(f"step {t}: {rep.source}: {rep.message}")
    band.predicted = None if rep.y_next is None else rep.y_next / f.output_scale
    try:
        if rep.source == "safe":
            return rep, f.release_payload()
        return rep, f.advance_payload(rep.u, y_now, band.predicted, forecast=fc, measurements=state)
    except ProblemError as exc:  # e.g. no zone temperature to map the powers with
        log.add("data_fallback", f"step {t}: {exc}")
        rep = controller.fallback(str(exc))
        rep = StepReport(f.u_min.copy(), "safe", rep.status, rep.objective, 0, rep.wall_time_s, str(exc))
        return rep, f.release_payload()


def _applied_input(f: CaseFormulation, rep: StepReport, state: Mapping[str, Any], y_now: NDArray[np.float64],
                   u_last: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return the input for the lag history and the one recorded (NaN: the case's controller acted).

    With an actuator map the history holds the inputs it measures (what the plant received), whoever acted.
    """
    if f.actuator is not None:
        measured = f.actuator.delivered_kw(state)
        u_hist = np.where(np.isfinite(measured), measured, u_last)
        if rep.source in ("baseline", "safe"):
            return u_hist, np.full(f.nu, np.nan)
        return u_hist, np.asarray(rep.u, dtype=np.float64)
    if rep.source in ("baseline", "safe"):
        # the case's controller acted: its input is not measured; BOPTEST echoes the
        # inactive override values, which stand in for the lag history
        echoed = measure(state, f.case_inputs)
        if f.fan_coil is not None and np.isfinite(echoed).all():
            echoed = f.inputs_from_signals(echoed, y_now, measure(state, f.outputs))
        elif f.fan_coil is not None:
            echoed = np.full(f.nu, np.nan)
        return np.where(np.isfinite(echoed), echoed, u_last), np.full(f.nu, np.nan)
    u = np.asarray(rep.u, dtype=np.float64)
    return u, u


def run_closed_loop(
    emulator: Any,
    formulation: CaseFormulation,
    controller: MPCController | None,
    *,
    lags: tuple[int, int, int] | None = None,
    time_period: str | None = None,
    start_time_s: float | None = None,
    warmup_s: float = 7 * 86400.0,
    steps: int | None = None,
    scenario: Mapping[str, Any] | None = None,
    name: str = "",
    progress: bool = False,
    retries: int = 3,
    retry_wait_s: float = 0.5,
    offset_gain: float = 0.0,
    estimator: Any = None,
    options: LoopOptions | None = None,
) -> RunResult:
    """Run MPC in closed loop on ``emulator`` and return trajectories, statistics and KPIs.

    Parameters
    ----------
    emulator : cases.Emulator
        Embedded emulator, :class:`cases.client.BoptestClient`, or anything with the interface.
    formulation : CaseFormulation
    controller : MPCController or None
        ``None`` runs the case's own (baseline) controller: no overrides.
    lags : (p, q, r), optional
        Lags of the prediction model; default the controller's problem model's.
    time_period : str, optional
        BOPTEST scenario period (``peak_heat_day``, ``typical_cool_day`` …): 7-day warmup and a
        14-day test. Without it, ``start_time_s`` and ``warmup_s`` initialise the test.
    steps : int, optional
        Control steps to run (default: to the end of the scenario, 14 days).
    scenario : mapping, optional
        Further scenario keys (``temperature_uncertainty``, ``seed`` …).
    name : str
        Planner label for the report.
    progress : bool
        Show a progress bar (tqdm) on stderr.
    retries, retry_wait_s : int, float
        Retries (exponential backoff from ``retry_wait_s``) of a request lost to a connection error.
    offset_gain : float
        Offset-free comfort: each step, the zone temperatures the last plan predicted minus the
        measured ones, filtered with this gain (``b ← b + g·(error − b)``, 0 = off, clipped to
        ±3 K), shift the comfort band the model must respect
        (:meth:`~qpmpc.loop.formulation.CaseFormulation.step_data`). Superseded by ``estimator``.
    options : LoopOptions, optional
        The tuning and robustness knobs (``progress``, ``retries``, ``retry_wait_s``,
        ``offset_gain``) in one object; not combined with those keywords.
    estimator : qpmpc.estimation.OffsetEstimator, optional
        Offset-free estimation on a physical-units ARX model of the formulation's signals: each
        step it filters the residual of the last one-step prediction (from the applied input,
        whoever chose it) and the comfort band moves by minus its horizon response (exact for a
        constant disturbance; :mod:`qpmpc.estimation`). Not combined with ``offset_gain``.

    Examples
    --------
    >>> from cases.emulators import make_emulator
    >>> from qpmpc.loop import formulate, run_baseline
    >>> f = formulate("bestest_air", disturbances=("TDryBul",))
    >>> res = run_baseline(make_emulator("bestest_air"), f, time_period="peak_heat_day", steps=4)
    >>> res.steps, res.source[0], sorted(res.kpis)[:3]
    (4, 'baseline', ['cost_tot', 'emis_tot', 'ener_tot'])
    """
    f = formulation
    p, q, r = _resolve_lags(f, controller, lags)
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1):
        raise ProblemError(f"steps: expected a positive integer, got {steps!r}")
    opt = _options(options, progress=progress, retries=retries, retry_wait_s=retry_wait_s, offset_gain=offset_gain)
    band = BandShift(f, (p, q, r), opt.offset_gain, estimator)
    t_wall = time.perf_counter()
    log = _Log()
    state, scen = _start(emulator, f, time_period, start_time_s, warmup_s, scenario or {})
    end = getattr(emulator, "end_time", None)
    if steps is None:
        if end is None or not math.isfinite(end):
            if time_period is None:
                raise ProblemError("steps: expected a number of steps for a run without a time_period, got None")
            end = float(state["time"]) + 14 * 86400.0
        steps = int(round((float(end) - float(state["time"])) / f.step_s))
    rec = Recorder(f, state)
    clock = ([f.disturbances.index(n) for n in f.clock_disturbances], f.clock_disturbances)
    hist = _History(p, q, r, np.nan_to_num(rec.y0, nan=0.0), _initial_input(f, state), f.nd, clock, f.step_s)
    forecasts = ForecastSource(emulator, f, log.faults, log.messages, opt.retries, opt.retry_wait_s)
    bar = _progress(steps, name or "baseline", opt.progress)
    completed = True
    try:
        for t in range(steps):
            # 1. read the measurements
            y_now = measure(state, f.outputs)
            if not np.isfinite(y_now).all():
                log.faults["nan_measurement"] += 1
            if t > 0:
                hist.push_y(y_now)
            # 2. update the estimate
            band.update(t, y_now)
            # 3. get the forecasts
            fc = forecasts.get(t, rec.t_s)
            d0, valid = _disturbance(f, fc, hist, log, t)
            rec.forecast(fc)
            # 4. solve (the controller shifts its plan as the next warm start)
            if controller is None:
                payload: dict[str, float] = {}
                rep = StepReport(np.full(f.nu, np.nan), "baseline", "baseline", math.nan, 0, math.nan, "")
            else:
                rep, payload = _plan(controller, f, band, hist.arrays(y_now, d0, r, rec.t_s), fc, valid, y_now, log, t,
                                     state)
            # 5. apply the first input and advance
            try:
                state = retry(partial(emulator.advance, payload), log.faults, "advance_connection_error",
                              opt.retries, opt.retry_wait_s)
            except OSError as exc:
                log.messages.append(f"step {t}: advance failed after {opt.retries} retries ({exc}); run ended")
                completed = False
                break
            expected = rec.t_s + f.step_s
            if abs(float(state.get("time", expected)) - expected) > 1e-6 * f.step_s:
                log.add("time_skew", f"step {t}: emulator time {state.get('time')} s, expected {expected} s")
            u_hist, u_rec = _applied_input(f, rep, state, y_now, hist.u[-1])
            u_hist = np.clip(u_hist, f.u_min, f.u_max)
            if band.has_estimator:
                band.predict(hist.arrays(y_now, d0, r, rec.t_s), u_hist, d0)
            hist.push_ud(u_hist, d0, rec.t_s)
            rec.step(u_rec, state, float(state.get("time", expected)), rep)
            bar(t + 1)
            if end is not None and math.isfinite(end) and rec.t_s >= float(end) - 1e-6:
                break
    finally:
        bar(None)
    try:
        kpis = dict(retry(emulator.get_kpis, log.faults, "kpi_connection_error", opt.retries, opt.retry_wait_s))
    except OSError as exc:
        log.messages.append(f"kpi: {exc}")
        kpis = {}
    return rec.result(planner=name or ("baseline" if controller is None else "mpc"), scenario=scen,
                      last_forecast=forecasts.last, kpis=kpis, faults=log.faults, messages=log.messages,
                      wall_time_s=time.perf_counter() - t_wall, completed=completed)


def run_baseline(emulator: Any, formulation: CaseFormulation, **kwargs: Any) -> RunResult:
    """:func:`run_closed_loop` with the case's own controller (no overrides)."""
    kwargs.setdefault("name", "baseline")
    return run_closed_loop(emulator, formulation, None, **kwargs)


def _progress(total: int, label: str, show: bool) -> Callable[[int | None], None]:
    if not show:
        return lambda n: None
    from tqdm import tqdm

    bar = tqdm(total=total, desc=label, unit="step", leave=False, mininterval=0.5)
    done = [0]

    def update(n: int | None) -> None:
        if n is None:
            bar.close()
            return
        bar.update(n - done[0])
        done[0] = n

    return update
