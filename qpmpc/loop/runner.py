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
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpmpc.controller import MPCController, StepReport
from qpmpc.errors import ProblemError
from qpmpc.loop.formulation import CaseFormulation

__all__ = ["RunResult", "run_closed_loop", "run_baseline"]

#: Forecast and weather points recorded for the plots (when the case has them).
_PLOT_POINTS = ("TDryBul", "HGloHor")


@dataclass(eq=False)
class RunResult:
    """Trajectories, per-step solver statistics and KPIs of one closed-loop run.

    Arrays are time-major: ``time_s (T+1,)``, ``y (T+1, ny)`` measured outputs at each step's
    start (row 0 the initial state), ``u (T, nu)`` the inputs applied during step ``t``, the
    per-step statistics ``(T,)``, ``lower/upper (T+1, nz)`` comfort band at ``time_s``,
    ``weather (T, 2)`` outdoor dry-bulb temperature (K) and global horizontal radiation (W/m²)
    and ``price (T, len(price_points))`` from the forecast at each step.
    """

    case: str
    planner: str
    scenario: dict[str, Any]
    outputs: tuple[str, ...]
    inputs: tuple[str, ...]
    comfort_outputs: tuple[str, ...]
    time_s: NDArray[np.float64]
    y: NDArray[np.float64]
    u: NDArray[np.float64]
    source: list[str]
    status: list[str]
    objective: NDArray[np.float64]
    iterations: NDArray[np.int64]
    step_time_s: NDArray[np.float64]
    linearize_time_s: NDArray[np.float64]
    solve_time_s: NDArray[np.float64]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    weather: NDArray[np.float64]
    price: NDArray[np.float64]
    kpis: dict[str, float | None]
    faults: Counter[str] = field(default_factory=Counter)
    messages: list[str] = field(default_factory=list)
    wall_time_s: float = 0.0
    completed: bool = True

    @property
    def steps(self) -> int:
        return len(self.source)

    @property
    def fallbacks(self) -> int:
        """Steps whose input did not come from the plan just solved."""
        return sum(1 for s in self.source if s not in ("solution", "baseline"))

    def summary(self) -> dict[str, Any]:
        """KPIs, step-time median/p90 (s), fallbacks and fault counts in one flat dict."""
        planned = self.step_time_s[np.isfinite(self.step_time_s)]
        out: dict[str, Any] = {"case": self.case, "planner": self.planner, "steps": self.steps,
                               "completed": self.completed}
        out.update({k: v for k, v in self.kpis.items()})
        out["step_time_median_s"] = float(np.median(planned)) if planned.size else math.nan
        out["step_time_p90_s"] = float(np.percentile(planned, 90)) if planned.size else math.nan
        obj = self.objective[np.isfinite(self.objective)]
        out["objective_mean"] = float(obj.mean()) if obj.size else math.nan
        out["fallbacks"] = self.fallbacks
        out["sources"] = dict(Counter(self.source))
        out["faults"] = dict(self.faults)
        out["wall_time_s"] = self.wall_time_s
        return out

    def save(self, folder: Any) -> Any:
        """Write ``run.json``, ``steps.csv`` and ``trajectories.csv`` into ``folder``."""
        from qpmpc.loop.artifacts import save_run

        return save_run(self, folder)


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


def _retry(call: Callable[[], Any], faults: Counter[str], key: str, retries: int, wait_s: float) -> Any:
    """Call, retrying on connection errors (``OSError``, incl. requests' and our client's)."""
    for attempt in range(retries + 1):
        try:
            return call()
        except OSError:
            faults[key] += 1
            if attempt == retries:
                raise
            time.sleep(wait_s * 2**attempt)
    raise AssertionError("unreachable")  # pragma: no cover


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


def _measure(state: Mapping[str, Any], names: tuple[str, ...]) -> NDArray[np.float64]:
    out = np.empty(len(names))
    for i, n in enumerate(names):
        v = state.get(n)
        try:
            out[i] = float(v) if v is not None else math.nan
        except (TypeError, ValueError):
            out[i] = math.nan
    return out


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
    if controller is not None:
        pb = controller.solver.problem
        if (pb.ny, pb.nu, pb.nd, pb.horizon) != (f.ny, f.nu, f.nd, f.horizon):
            raise ProblemError(f"controller: expected a problem with (ny, nu, nd, N) = {(f.ny, f.nu, f.nd, f.horizon)} "
                               f"of the formulation, got {(pb.ny, pb.nu, pb.nd, pb.horizon)}")
        if lags is None:
            m = pb.model
            lags = (m.p, m.q, m.r)
    p, q, r = lags if lags is not None else (1, 1, 1)
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1):
        raise ProblemError(f"steps: expected a positive integer, got {steps!r}")
    if not (isinstance(offset_gain, (int, float)) and 0.0 <= offset_gain <= 1.0):
        raise ProblemError(f"offset_gain: expected a number in [0, 1], got {offset_gain!r}")
    if estimator is not None:
        from qpmpc.estimation import OffsetEstimator

        if not isinstance(estimator, OffsetEstimator):
            raise ProblemError(
                f"estimator: expected a qpmpc.estimation.OffsetEstimator, got {type(estimator).__name__}")
        em = estimator.model
        if (em.ny, em.nu, em.nd) != (f.ny, f.nu, f.nd) or (em.p, em.q, em.r) != (p, q, r):
            raise ProblemError(f"estimator: expected a model with (ny, nu, nd) = {(f.ny, f.nu, f.nd)} and lags "
                               f"{(p, q, r)}, got {(em.ny, em.nu, em.nd)} and {(em.p, em.q, em.r)}")
        if offset_gain > 0:
            raise ProblemError("offset_gain: expected 0 with an estimator (the estimator replaces the filtered shift)")
    t_wall = time.perf_counter()
    faults: Counter[str] = Counter()
    messages: list[str] = []
    state, scen = _start(emulator, f, time_period, start_time_s, warmup_s, scenario or {})
    end = getattr(emulator, "end_time", None)
    if steps is None:
        if end is None or not math.isfinite(end):
            if time_period is None:
                raise ProblemError("steps: expected a number of steps for a run without a time_period, got None")
            end = float(state["time"]) + 14 * 86400.0
        steps = int(round((float(end) - float(state["time"])) / f.step_s))
    y0 = _measure(state, f.outputs)
    u0 = np.clip(np.nan_to_num(_measure(state, f.inputs), nan=0.0), f.u_min, f.u_max)
    if f.fan_coil is not None:
        u0 = np.zeros(f.nu)
    clock = ([f.disturbances.index(n) for n in f.clock_disturbances], f.clock_disturbances)
    hist = _History(p, q, r, np.nan_to_num(y0, nan=0.0), u0, f.nd, clock, f.step_s)
    comfort = tuple(s for s in f.soft if s.kind == "comfort")
    nz = len(comfort)
    rec_t = [float(state["time"])]
    rec_y = [y0]
    rec_u: list[NDArray[np.float64]] = []
    rec_lo: list[NDArray[np.float64]] = []
    rec_hi: list[NDArray[np.float64]] = []
    rec_w: list[NDArray[np.float64]] = []
    rec_p: list[NDArray[np.float64]] = []
    reports: list[StepReport] = []
    points = list(f.forecast_points) + [n for n in _PLOT_POINTS if n not in f.forecast_points]
    has_clock = bool(f.clock_disturbances)
    last_fc: dict[str, NDArray[np.float64]] | None = None
    comfort_idx = list(f.comfort_indices)
    bias = np.zeros(len(comfort_idx))
    predicted: NDArray[np.float64] | None = None  # last plan's y[1], physical units
    bar = _progress(steps, name or "baseline", progress)
    completed = True
    try:
        for t in range(steps):
            y_now = _measure(state, f.outputs)
            if not np.isfinite(y_now).all():
                faults["nan_measurement"] += 1
            if t > 0:
                hist.push_y(y_now)
            if estimator is not None and t > 0:
                estimator.update(y_now)
            if offset_gain > 0 and predicted is not None:
                err = predicted[comfort_idx] - y_now[comfort_idx]
                if np.isfinite(err).all():
                    bias = np.clip(bias + offset_gain * (err - bias), -3.0, 3.0)
            try:
                fc_raw = _retry(lambda: emulator.get_forecast(points, f.forecast_horizon_s, f.step_s), faults,
                                "forecast_connection_error", retries, retry_wait_s)
                fc = {k: np.asarray(v, dtype=np.float64) for k, v in fc_raw.items()}
                if has_clock and "time" not in fc:
                    fc["time"] = rec_t[-1] + f.step_s * np.arange(f.horizon + 1)
            except OSError as exc:
                if last_fc is None:
                    raise
                faults["forecast_reused"] += 1
                messages.append(f"step {t}: forecast lost ({exc}); previous forecast shifted")
                # values repeat the last one; the time axis moves on (the clock signals stay exact)
                fc = {k: np.concatenate([v[1:], v[-1:] + f.step_s if k == "time" else v[-1:]])
                      for k, v in last_fc.items()}
            last_fc = fc
            try:
                d0 = f.disturbance_forecast(fc, steps=1)[0] if f.nd else np.zeros(0)
                bad_fc = None
            except ProblemError as exc:  # e.g. a non-finite time: this step falls back
                faults["invalid_forecast"] += 1
                messages.append(f"step {t}: {exc}")
                bad_fc = exc
                d0 = hist.d[-1].copy() if hist.d else np.full(f.nd, np.nan)
            rec_lo.append(np.array([fc[s.lower][0] if isinstance(s.lower, str) else np.nan for s in comfort])
                          if nz else np.zeros(0))
            rec_hi.append(np.array([fc[s.upper][0] if isinstance(s.upper, str) else np.nan for s in comfort])
                          if nz else np.zeros(0))
            rec_w.append(np.array([fc[n][0] if n in fc else np.nan for n in _PLOT_POINTS]))
            rec_p.append(np.array([fc[n][0] for n in f.price_points]))
            if controller is None:
                payload: dict[str, float] = {}
                u_applied = np.full(f.nu, np.nan)
                rep = StepReport(u_applied, "baseline", "baseline", math.nan, 0, math.nan, "")
            else:
                y_arr, u_arr, d_arr = hist.arrays(y_now, d0, r, rec_t[-1])
                data = None
                if bad_fc is None:
                    try:
                        shift = bias if offset_gain > 0 else None
                        if estimator is not None:
                            shift = -estimator.response(f.horizon)[:, comfort_idx]
                        data = f.step_data(y_arr, u_arr, d_arr, fc, shift)
                    except ProblemError as exc:  # a malformed forecast: the controller falls back
                        faults["invalid_forecast"] += 1
                        messages.append(f"step {t}: {exc}")
                rep = controller.step(data) if data is not None else controller.fallback("invalid forecast")
                if rep.source != "solution":
                    solver_side = data is not None and np.isfinite(y_now).all()
                    faults["solver_fallback" if solver_side else "data_fallback"] += 1
                    if rep.message:
                        messages.append(f"step {t}: {rep.source}: {rep.message}")
                predicted = None if rep.y_next is None else rep.y_next / f.output_scale
                try:
                    if rep.source == "safe":
                        payload = f.release_payload()
                    else:
                        payload = f.advance_payload(rep.u, y_now, predicted)
                except ProblemError as exc:  # e.g. no zone temperature to map the powers with
                    faults["data_fallback"] += 1
                    messages.append(f"step {t}: {exc}")
                    rep = controller.fallback(str(exc))
                    rep = StepReport(f.u_min.copy(), "safe", rep.status, rep.objective, 0, rep.wall_time_s, str(exc))
                    payload = f.release_payload()
                u_applied = rep.u
            try:
                state = _retry(partial(emulator.advance, payload), faults, "advance_connection_error", retries,
                               retry_wait_s)
            except OSError as exc:
                messages.append(f"step {t}: advance failed after {retries} retries ({exc}); run ended")
                completed = False
                break
            expected = rec_t[-1] + f.step_s
            if abs(float(state.get("time", expected)) - expected) > 1e-6 * f.step_s:
                faults["time_skew"] += 1
                messages.append(f"step {t}: emulator time {state.get('time')} s, expected {expected} s")
            if rep.source in ("baseline", "safe"):
                # the case's controller acted: its input is not measured; BOPTEST echoes the
                # inactive override values, which stand in for the lag history
                echoed = _measure(state, f.case_inputs)
                if f.fan_coil is not None and np.isfinite(echoed).all():
                    echoed = f.inputs_from_signals(echoed, y_now, _measure(state, f.outputs))
                elif f.fan_coil is not None:
                    echoed = np.full(f.nu, np.nan)
                u_hist = np.where(np.isfinite(echoed), echoed, hist.u[-1])
                u_rec = np.full(f.nu, np.nan)
            else:
                u_hist = u_rec = np.asarray(u_applied, dtype=np.float64)
            if estimator is not None:
                y_e, u_e, d_e = hist.arrays(y_now, d0, r, rec_t[-1])
                estimator.predict(y_e, u_e, d_e, np.clip(u_hist, f.u_min, f.u_max), d0)
            hist.push_ud(np.clip(u_hist, f.u_min, f.u_max), d0, rec_t[-1])
            rec_u.append(u_rec)
            rec_t.append(float(state.get("time", expected)))
            rec_y.append(_measure(state, f.outputs))
            reports.append(rep)
            bar(t + 1)
            if end is not None and math.isfinite(end) and rec_t[-1] >= float(end) - 1e-6:
                break
    finally:
        bar(None)
    try:
        kpis = dict(_retry(emulator.get_kpis, faults, "kpi_connection_error", retries, retry_wait_s))
    except OSError as exc:
        messages.append(f"kpi: {exc}")
        kpis = {}
    # the comfort band at the final time (for plots) repeats the last forecast's next value
    if last_fc is not None and nz:
        rec_lo.append(np.array([last_fc[s.lower][1] if isinstance(s.lower, str) else np.nan for s in comfort]))
        rec_hi.append(np.array([last_fc[s.upper][1] if isinstance(s.upper, str) else np.nan for s in comfort]))
    else:
        rec_lo.append(np.full(nz, np.nan))
        rec_hi.append(np.full(nz, np.nan))
    T = len(reports)
    return RunResult(
        case=f.case, planner=name or ("baseline" if controller is None else "mpc"), scenario=scen,
        outputs=f.outputs, inputs=f.inputs, comfort_outputs=tuple(s.output for s in comfort),
        time_s=np.array(rec_t), y=np.array(rec_y).reshape(T + 1, f.ny), u=np.array(rec_u).reshape(T, f.nu),
        source=[rp.source for rp in reports], status=[rp.status for rp in reports],
        objective=np.array([rp.objective for rp in reports], dtype=np.float64),
        iterations=np.array([rp.iterations for rp in reports], dtype=np.int64),
        step_time_s=np.array([rp.wall_time_s for rp in reports], dtype=np.float64),
        linearize_time_s=np.array([rp.linearize_time_s for rp in reports], dtype=np.float64),
        solve_time_s=np.array([rp.solve_time_s for rp in reports], dtype=np.float64),
        lower=np.array(rec_lo[: T + 1]).reshape(T + 1, nz), upper=np.array(rec_hi[: T + 1]).reshape(T + 1, nz),
        weather=np.array(rec_w[:T]).reshape(T, len(_PLOT_POINTS)),
        price=np.array(rec_p[:T]).reshape(T, len(f.price_points)),
        kpis=kpis, faults=faults, messages=messages, wall_time_s=time.perf_counter() - t_wall, completed=completed)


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
