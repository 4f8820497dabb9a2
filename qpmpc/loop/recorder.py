"""What each closed-loop step records, and the :class:`RunResult` it becomes (docs/design.md §6).

:class:`Recorder` keeps the time, measurements, applied inputs, comfort band, weather and price
of each step and the controller's :class:`~qpmpc.controller.StepReport`; :meth:`Recorder.result`
turns them into a :class:`RunResult`.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpmpc.controller import StepReport
from qpmpc.loop.forecast import PLOT_POINTS
from qpmpc.loop.formulation import CaseFormulation

__all__ = ["Recorder", "RunResult", "measure"]


def measure(state: Mapping[str, Any], names: tuple[str, ...]) -> NDArray[np.float64]:
    """Return the values of ``names`` in an emulator payload (NaN where missing or not a number)."""
    out = np.empty(len(names))
    for i, n in enumerate(names):
        v = state.get(n)
        try:
            out[i] = float(v) if v is not None else math.nan
        except (TypeError, ValueError):
            out[i] = math.nan
    return out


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


class Recorder:
    """Per-step records of a closed-loop run, from the initial payload ``state`` on.

    Parameters
    ----------
    formulation : CaseFormulation
    state : mapping
        The ``/initialize`` (or scenario) payload: the initial time and measurements.
    """

    def __init__(self, formulation: CaseFormulation, state: Mapping[str, Any]) -> None:
        f = formulation
        self._f = f
        self.comfort = tuple(s for s in f.soft if s.kind == "comfort")
        self.time_s = [float(state["time"])]
        self._y = [measure(state, f.outputs)]
        self._u: list[NDArray[np.float64]] = []
        self._lo: list[NDArray[np.float64]] = []
        self._hi: list[NDArray[np.float64]] = []
        self._w: list[NDArray[np.float64]] = []
        self._p: list[NDArray[np.float64]] = []
        self.reports: list[StepReport] = []

    @property
    def y0(self) -> NDArray[np.float64]:
        """The initial measurements."""
        return self._y[0]

    @property
    def t_s(self) -> float:
        """The start time of the current step (s)."""
        return self.time_s[-1]

    def _band(self, fc: Mapping[str, NDArray[np.float64]], k: int) -> tuple[NDArray[np.float64], ...]:
        if not self.comfort:
            return np.zeros(0), np.zeros(0)
        lo = np.array([fc[s.lower][k] if isinstance(s.lower, str) else np.nan for s in self.comfort])
        hi = np.array([fc[s.upper][k] if isinstance(s.upper, str) else np.nan for s in self.comfort])
        return lo, hi

    def forecast(self, fc: Mapping[str, NDArray[np.float64]]) -> None:
        """Record the comfort band, weather and price at the step's start from its forecast ``fc``."""
        lo, hi = self._band(fc, 0)
        self._lo.append(lo)
        self._hi.append(hi)
        self._w.append(np.array([fc[n][0] if n in fc else np.nan for n in PLOT_POINTS]))
        self._p.append(np.array([fc[n][0] for n in self._f.price_points]))

    def step(self, u: NDArray[np.float64], state: Mapping[str, Any], t_next_s: float, report: StepReport) -> None:
        """Record the applied input ``u``, the next payload ``state`` at ``t_next_s`` and the ``report``."""
        self._u.append(u)
        self.time_s.append(t_next_s)
        self._y.append(measure(state, self._f.outputs))
        self.reports.append(report)

    def result(self, *, planner: str, scenario: dict[str, Any], last_forecast: Mapping[str, NDArray[np.float64]]
               | None, kpis: dict[str, float | None], faults: Counter[str], messages: list[str], wall_time_s: float,
               completed: bool) -> RunResult:
        """Return the run's :class:`RunResult` (the final comfort band from ``last_forecast``)."""
        f, comfort, reports = self._f, self.comfort, self.reports
        nz = len(comfort)
        # the comfort band at the final time (for plots) repeats the last forecast's next value
        if last_forecast is not None and nz:
            lo, hi = self._band(last_forecast, 1)
        else:
            lo, hi = np.full(nz, np.nan), np.full(nz, np.nan)
        rec_lo, rec_hi = [*self._lo, lo], [*self._hi, hi]
        T = len(reports)
        return RunResult(
            case=f.case, planner=planner, scenario=scenario,
            outputs=f.outputs, inputs=f.inputs, comfort_outputs=tuple(s.output for s in comfort),
            time_s=np.array(self.time_s), y=np.array(self._y).reshape(T + 1, f.ny),
            u=np.array(self._u).reshape(T, f.nu),
            source=[rp.source for rp in reports], status=[rp.status for rp in reports],
            objective=np.array([rp.objective for rp in reports], dtype=np.float64),
            iterations=np.array([rp.iterations for rp in reports], dtype=np.int64),
            step_time_s=np.array([rp.wall_time_s for rp in reports], dtype=np.float64),
            linearize_time_s=np.array([rp.linearize_time_s for rp in reports], dtype=np.float64),
            solve_time_s=np.array([rp.solve_time_s for rp in reports], dtype=np.float64),
            lower=np.array(rec_lo[: T + 1]).reshape(T + 1, nz), upper=np.array(rec_hi[: T + 1]).reshape(T + 1, nz),
            weather=np.array(self._w[:T]).reshape(T, len(PLOT_POINTS)),
            price=np.array(self._p[:T]).reshape(T, len(f.price_points)),
            kpis=kpis, faults=faults, messages=messages, wall_time_s=wall_time_s, completed=completed)
