"""qpmpc: fast convex-QP model predictive control for buildings.

Import cost: numpy, scipy and this package only; solver backends load lazily.
"""

from __future__ import annotations

from qpmpc.arx import ARXModel
from qpmpc.build import Layout, QPBuilder, StepVectors, build_qp
from qpmpc.controller import MPCController, StepReport
from qpmpc.errors import BackendNotFound, ProblemError, QPMPCError, SolveFailed
from qpmpc.options import TOLERANCE_TABLE, SolverOptions
from qpmpc.plan import Plan, PlanResult, Timings
from qpmpc.prediction import Prediction
from qpmpc.problem import MPCProblem, StepData
from qpmpc.qp import QP, kkt_residuals
from qpmpc.solution import QPResult, Solution, Status
from qpmpc.solver import MPCSolver
from qpmpc.sqp import ARXLinearizable, Linearizable, SQPOptions, SQPSolver, rti_options

__version__ = "0.1.0"

__all__ = [
    "ARXLinearizable",
    "ARXModel",
    "BackendNotFound",
    "Layout",
    "Linearizable",
    "MPCController",
    "MPCProblem",
    "MPCSolver",
    "Plan",
    "PlanResult",
    "Prediction",
    "ProblemError",
    "QP",
    "QPBuilder",
    "QPMPCError",
    "QPResult",
    "SQPOptions",
    "SQPSolver",
    "Solution",
    "SolveFailed",
    "SolverOptions",
    "Status",
    "StepData",
    "StepReport",
    "StepVectors",
    "TOLERANCE_TABLE",
    "Timings",
    "build_qp",
    "kkt_residuals",
    "rti_options",
]
