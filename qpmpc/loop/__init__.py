"""Closed-loop MPC on BOPTEST cases: formulation from the case spec, planners, runner, artefacts.

Importing :mod:`qpmpc.loop` loads neither torch nor requests; the cases package is read lazily.
The loop imports the qpmpc core and :mod:`cases`, never :mod:`surrogates`: a model reaches it as a
:class:`PlanningModel` (``surrogates.pipeline.planning_model`` wraps a trained surrogate as one).
"""

from __future__ import annotations

from qpmpc.loop.artifacts import load_run, plot_run, save_run
from qpmpc.loop.formulation import CaseFormulation, SoftBound, Weights, formulate
from qpmpc.loop.pipeline import PlanningModel, build_controller, formulation_for
from qpmpc.loop.planners import PAPER_SOLVERS, QP_SOLVERS, SQP_SOLVERS, make_planner
from qpmpc.loop.runner import RunResult, run_baseline, run_closed_loop

__all__ = [
    "PAPER_SOLVERS",
    "QP_SOLVERS",
    "SQP_SOLVERS",
    "CaseFormulation",
    "PlanningModel",
    "RunResult",
    "SoftBound",
    "Weights",
    "build_controller",
    "formulate",
    "formulation_for",
    "load_run",
    "make_planner",
    "plot_run",
    "run_baseline",
    "run_closed_loop",
    "save_run",
]
