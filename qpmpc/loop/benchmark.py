r"""The closed-loop comparison of planners: every planner of a model on a case, and side by side.

For one case and each planning model (Linear, MLP, LSTM surrogate) and each planner of that
model (Linear: GDM, SLSQP, QP-OSQP, QP-Clarabel; MLP/LSTM: GDM, SLSQP, SQP-OSQP, SQP-Clarabel),
plus the case's own baseline controller, :func:`run_case` runs

* **closed loop**: the planner drives the embedded emulator over the scenario; the row reports
  BOPTEST's KPIs (power ``ener_tot`` kWh/m², thermal discomfort ``tdis_tot`` Kh/zone, cost
  ``cost_tot`` /m²), the median and p90 wall time per MPC step and the mean objective;
* **side by side** (:class:`SideBySide`): in one further closed loop per model (driven by its
  first QP/SQP planner), at every step *every* planner of the model solves the same step data
  from the same warm start (the driver's shifted plan); each plan is scored with the same
  objective on the nonlinear model (:func:`qpmpc.sqp.mpc_objective`). Reported: the share of
  steps where a planner's objective is within 1e-6 (relative) of the best planner's, the share
  where it is ≤ the better paper baseline's (within 1e-9 relative), and the median/p90 step
  time measured there, in the same process, on the same data. The side by side also runs each
  kind's default planner (:data:`DEFAULT_PLANNER`: the exact QP of a linear model, two real-time
  iterations otherwise, both on PIQP). :func:`speedup_min` is computed from these side-by-side times: the
  smallest ratio, over cases and kinds, of the better paper baseline's median step time to the
  default planner's.

The models come in as :class:`~qpmpc.loop.pipeline.PlanningModel` (``qpmpc bench closed-loop``
trains surrogates for them); the command and its report are :mod:`qpmpc.cli.closed_loop`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpmpc.controller import MPCController
from qpmpc.loop.artifacts import plot_run
from qpmpc.loop.formulation import CaseFormulation
from qpmpc.loop.pipeline import PlanningModel, build_controller, formulation_for
from qpmpc.loop.runner import RunResult, run_baseline, run_closed_loop
from qpmpc.plan import Plan
from qpmpc.problem import ResolvedStep, StepData
from qpmpc.sqp import Linearizable, SQPOptions, mpc_objective

__all__ = ["DEFAULT_PLANNER", "LABEL", "PAPER", "PLANNERS", "SideBySide", "run_case", "speedup_min"]

#: Planners of each model kind, in table order.
PLANNERS = {"linear": ("gdm", "slsqp", "qp-osqp", "qp-clarabel"),
            "mlp": ("gdm", "slsqp", "sqp-osqp", "sqp-clarabel"),
            "lstm": ("gdm", "slsqp", "sqp-osqp", "sqp-clarabel")}
#: The paper's planners (the baselines ours are compared with).
PAPER = ("gdm", "slsqp")
#: Our default planner of each model kind, the one :func:`speedup_min` times: the exact QP of a linear
#: model, two real-time iterations (:func:`qpmpc.sqp.rti_options`) of a nonlinear one.
DEFAULT_PLANNER = {"linear": "qp-piqp", "mlp": "rti2-piqp", "lstm": "rti2-piqp"}
#: Display name of each planner.
LABEL = {"gdm": "GDM", "slsqp": "SLSQP", "qp-osqp": "QP-OSQP", "qp-clarabel": "QP-Clarabel",
         "sqp-osqp": "SQP-OSQP", "sqp-clarabel": "SQP-Clarabel", "qp-piqp": "QP-PIQP", "rti2-piqp": "RTI2-PIQP"}


@dataclass
class SideBySide:
    """A planner that, at every step, runs every planner of a model on the same data and warm start.

    It returns the driver's result (so it can drive an :class:`~qpmpc.MPCController`) and keeps,
    per planner, the objective of its plan on the nonlinear ``model`` and its wall time.
    """

    planners: dict[str, Any]  # planners by name (problem, solve(data[, u_init]))
    driver: str
    model: Linearizable
    objectives: dict[str, list[float]] = field(default_factory=dict)
    times: dict[str, list[float]] = field(default_factory=dict)
    _last: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.problem = self.planners[self.driver].problem
        for name in self.planners:
            self.objectives[name] = []
            self.times[name] = []

    def solve(self, data: StepData, u_init: NDArray[np.float64] | None = None) -> Plan:
        """Run every planner on ``data``; return the driver's plan.

        ``u_init`` is the iterative planners' initial plan (default: the driver's previous plan shifted by one
        step); the QP planners do not use it.
        """
        pb = self.problem
        st = ResolvedStep.from_data(pb, data)
        if u_init is not None:
            warm: NDArray[np.float64] | None = np.asarray(u_init, dtype=np.float64)
        else:
            warm = None if self._last is None else np.vstack([self._last[1:], self._last[-1:]])
        out = None
        for name, planner in self.planners.items():
            t0 = time.perf_counter()
            try:
                res = planner.solve(data) if name.startswith("qp-") else planner.solve(data, u_init=warm)
            except Exception as exc:  # noqa: BLE001 - a planner's failure is recorded, never fatal
                res, msg = None, str(exc)
            dt = time.perf_counter() - t0
            J = math.nan
            if res is not None and res.status.has_solution:
                u = np.clip(res.u, st.u_min, st.u_max)
                y = self.model.rollout(st.y_past, st.u_past, st.d_past, u, st.d)
                J = mpc_objective(pb, st, u, y)
            self.objectives[name].append(J)
            self.times[name].append(dt)
            if name == self.driver:
                out = res
                if res is None:
                    raise RuntimeError(f"driver {name} raised: {msg}")
        if out is None:  # not reached: __post_init__ found the driver among the planners
            raise RuntimeError(f"driver {self.driver!r}: expected one of the planners {list(self.planners)}")
        if out.status.has_solution:
            self._last = np.asarray(out.u)
        return out

    def shares(self) -> dict[str, dict[str, float]]:
        """Per planner: share of steps within 1e-6 of the best, and ≤ the better paper baseline."""
        names = list(self.planners)
        J = np.array([self.objectives[n] for n in names], dtype=np.float64)  # (planners, steps)
        Jf = np.where(np.isfinite(J), J, np.inf)
        best = Jf.min(axis=0)
        paper = [i for i, n in enumerate(names) if n in PAPER]
        base = Jf[paper].min(axis=0) if paper else np.full(J.shape[1], np.inf)
        out = {}
        for i, n in enumerate(names):
            within = Jf[i] <= best + 1e-6 * np.abs(best) + 1e-12
            le_base = Jf[i] <= base + 1e-9 * np.abs(base) + 1e-12
            t = np.array(self.times[n])
            finite = J[i][np.isfinite(J[i])]
            out[n] = {"within_1e-6_of_best": float(within.mean()) if J.shape[1] else math.nan,
                      "le_best_paper": float(le_base.mean()) if J.shape[1] else math.nan,
                      "time_median_s": float(np.median(t)) if t.size else math.nan,
                      "time_p90_s": float(np.percentile(t, 90)) if t.size else math.nan,
                      "objective_mean": float(np.mean(finite)) if finite.size else math.nan,
                      "failed_steps": int((~np.isfinite(J[i])).sum())}
        return out


def _row(res: RunResult) -> dict[str, Any]:
    s = res.summary()
    return {k: s.get(k) for k in ("ener_tot", "tdis_tot", "cost_tot", "idis_tot", "step_time_median_s",
                                  "step_time_p90_s", "objective_mean", "fallbacks", "steps", "completed")}


def run_case(case: str, models: Mapping[str, PlanningModel], *, period: str, steps: int, price: str,
             out_dir: str | Path, offset_gain: float = 0.3, sqp: SQPOptions | None = None,
             progress: bool = True) -> dict[str, Any]:
    """Every row of one case's table; also writes the runs and the control figure.

    Parameters
    ----------
    case : str
        BOPTEST test case (embedded emulator).
    models : mapping of str to PlanningModel
        One model per kind (``"linear"``, ``"mlp"``, ``"lstm"``), in table order.
    period : str
        BOPTEST time period.
    steps : int
        Control steps of 900 s in every loop.
    price : str
        BOPTEST electricity price scenario.
    out_dir : path
        Folder of ``runs/<case>/<kind>-<planner>`` and ``<case>-control.png``.
    offset_gain : float
        Offset-free comfort filter gain of every loop.
    sqp : SQPOptions, optional
        Options of the SQP planners (default: the planners' own).
    progress : bool
        Progress bars on stderr.

    Returns
    -------
    dict
        ``case``, ``period``, ``steps``, ``price``, ``rows`` (one dict per planner and model, then
        the baseline), ``side_by_side`` (kind -> :meth:`SideBySide.shares`) and ``plot``.
    """
    from cases.emulators import make_emulator

    out = Path(out_dir)
    result: dict[str, Any] = {"case": case, "period": period, "steps": steps, "price": price, "rows": [],
                              "side_by_side": {}}
    f0: CaseFormulation | None = None
    runs_for_plot: list[RunResult] = []
    for kind, model in models.items():
        f = formulation_for(model, case, electricity_price=price)
        f0 = f0 or f
        for planner in PLANNERS[kind]:
            ctl = build_controller(planner, f, model, sqp=sqp)
            res = run_closed_loop(make_emulator(case), f, ctl, time_period=period, steps=steps,
                                  name=f"{kind} {LABEL[planner]}", progress=progress, offset_gain=offset_gain)
            res.save(out / "runs" / case / f"{kind}-{planner}")
            result["rows"].append({"model": kind, "solver": planner, **_row(res)})
            if planner in ("qp-clarabel", "sqp-clarabel"):
                runs_for_plot.append(res)
        # side by side on the same data and warm start, driven by the model's first QP/SQP planner
        ours = [p for p in PLANNERS[kind] if p not in PAPER]
        names = dict.fromkeys((*PLANNERS[kind], DEFAULT_PLANNER[kind]))
        planners = {p: build_controller(p, f, model, sqp=sqp).solver for p in names}
        sbs = SideBySide(planners, driver=ours[-1], model=f.scaled(model.predictor()))
        ctl = MPCController(sbs, safe_input=f.u_min)
        run_closed_loop(make_emulator(case), f, ctl, time_period=period, steps=steps,
                        name=f"{kind} side by side", progress=progress, offset_gain=offset_gain)
        result["side_by_side"][kind] = sbs.shares()
    if f0 is None:
        raise ValueError("models: expected at least one planning model, got none")
    base = run_baseline(make_emulator(case), f0, time_period=period, steps=steps, progress=progress)
    base.save(out / "runs" / case / "baseline")
    result["rows"].append({"model": "—", "solver": "baseline", **_row(base)})
    png = plot_run([base, *runs_for_plot], out / f"{case}-control.png")
    result["plot"] = str(png)
    return result


def speedup_min(results: Sequence[dict[str, Any]]) -> float:
    """Return ``qp_speedup_vs_paper_solvers_min`` of side-by-side results (:func:`run_case`).

    Per case and model kind, the ratio of the *better* paper baseline's median step time to that of
    the kind's default planner (:data:`DEFAULT_PLANNER`), not the slowest of our backends; the
    better baseline is the paper solver whose objective is the lowest of the paper solvers' on the
    most steps (``le_best_paper``), ties to the lower mean objective. The smallest ratio over cases
    and kinds; NaN when no kind has both its default planner and a paper solver.
    """
    ratios = []
    for r in results:
        for kind, shares in r["side_by_side"].items():
            ours = shares.get(DEFAULT_PLANNER.get(kind, ""))
            paper = [shares[p] for p in PAPER if p in shares]
            if ours is None or not paper:
                continue
            def rank(v: dict[str, float]) -> tuple[float, float]:
                J = v["objective_mean"]
                return (v["le_best_paper"], -J if math.isfinite(J) else -math.inf)

            better = max(paper, key=rank)
            ratios.append(better["time_median_s"] / ours["time_median_s"])
    return float(min(ratios)) if ratios else math.nan


