"""Receding-horizon demo on a built-in building ARX model (the embedded default main job)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from qpmpc.controller import MPCController
from qpmpc.examples import STEP_S, building_problem
from qpmpc.options import SolverOptions
from qpmpc.problem import StepData
from qpmpc.solver import MPCSolver

__all__ = ["DemoResult", "run_demo"]


@dataclass(frozen=True)
class DemoResult:
    """Closed-loop outcome of :func:`run_demo`."""

    steps: int
    comfort_violation_kh: float  # Σ max(y_lo - y, y - y_hi, 0) · Δt, per zone, K·h
    energy_cost: float  # Σ price · power · Δt, $
    solve_ms_median: float
    solve_ms_p90: float
    fallbacks: int
    statuses: dict[str, int]


def run_demo(*, zones: int = 1, inputs: int = 2, horizon: int = 24, steps: int = 96, backend: str = "osqp",
             seed: int = 0, verbose: bool = True) -> DemoResult:
    """Run MPC in closed loop on a synthetic building and report comfort, cost and solve time.

    A failed solve never stops the loop (:class:`~qpmpc.controller.MPCController`): the previous
    plan shifted by one step is applied, else the lower input bound; each fallback is counted.

    Examples
    --------
    >>> r = run_demo(steps=8, horizon=6, verbose=False)
    >>> r.steps, r.fallbacks
    (8, 0)
    """
    sc = building_problem(zones, inputs, horizon, seed=seed)
    pb = sc.problem
    solver = MPCSolver(
        pb, backend, options=SolverOptions(eps_abs=1e-4, eps_rel=1e-4, backend_options=_settings(backend))
    )
    ctl = MPCController(solver, safe_input=pb.u_min[0])
    times: list[float] = []
    statuses: dict[str, int] = {}
    viol = 0.0
    cost = 0.0

    def policy(data: StepData) -> NDArray[np.float64]:
        rep = ctl.step(data)
        times.append(rep.wall_time_s * 1e3)
        statuses[rep.status] = statuses.get(rep.status, 0) + 1
        return rep.u

    dt_h = STEP_S / 3600.0
    for k, (data, u0) in enumerate(sc.closed_loop(steps, policy)):
        y0 = np.asarray(data.y_past)[-1]
        lo, hi = np.asarray(data.y_lo)[0], np.asarray(data.y_hi)[0]
        viol += float(np.sum(np.maximum(lo - y0, 0) + np.maximum(y0 - hi, 0))) * dt_h / pb.ny
        cost += float(np.asarray(data.c_u)[0] @ u0)
        if verbose and k % max(1, steps // 12) == 0:
            hour = (k * STEP_S / 3600.0) % 24
            print(
                f"  {hour:5.2f} h  T = {np.array2string(y0, precision=2)} °C  band [{lo[0]:.0f}, {hi[0]:.0f}]  "
                f"u = {np.array2string(u0, precision=2)}"
            )
    t = np.asarray(times)
    res = DemoResult(steps, viol, cost, float(np.median(t)), float(np.percentile(t, 90)), ctl.fallbacks, statuses)
    if verbose:
        print(
            f"steps {res.steps}, comfort violation {res.comfort_violation_kh:.3f} K·h/zone, "
            f"energy cost ${res.energy_cost:.2f}, "
            f"solve median {res.solve_ms_median:.3f} ms (p90 {res.solve_ms_p90:.3f} ms), fallbacks {res.fallbacks}, "
            f"statuses {res.statuses}"
        )
    return res


def _settings(backend: str) -> dict[str, object]:
    if backend == "osqp":
        from qpmpc.bench import OSQP_TUNED

        return dict(OSQP_TUNED)
    return {}
