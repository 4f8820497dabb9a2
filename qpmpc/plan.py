"""The planner contract: ``solve(data, u_init=None) -> Plan`` (DESIGN §4–§6).

Every planner of the package — :class:`~qpmpc.solver.MPCSolver` (one convex QP),
:class:`~qpmpc.sqp.SQPSolver` (full SQP and its real-time-iteration mode,
:func:`qpmpc.sqp.rti_options`), :class:`~qpmpc.baselines.GDMSolver` and
:class:`~qpmpc.baselines.SLSQPSolver` — has ``problem`` and ``solve(data, u_init=None)``, and its
result satisfies :class:`Plan`: a canonical ``status``, the planned inputs ``u (N, nu)``, the
predicted outputs ``y (N, ny)``, the ``objective``, the ``iterations``, a ``message`` and named
:class:`Timings`. :class:`~qpmpc.solution.Solution` (the QP's result) satisfies it as it is;
the nonlinear planners return a :class:`PlanResult`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:  # qpmpc.solution imports Timings from here
    from qpmpc.problem import MPCProblem, StepData
    from qpmpc.solution import Status

__all__ = ["Plan", "PlanResult", "Planner", "Timings"]


@dataclass(frozen=True, kw_only=True)
class Timings:
    """Where the time of one planner call went (wall seconds).

    Attributes
    ----------
    linearize_s : float
        Model linearisations and gradients (0 for a linear QP; the gradient evaluations of
        GDM and SLSQP).
    qp_s : float
        QP value updates and solves (0 for GDM and SLSQP, whose inner problem is no QP).
    total_s : float
        The whole call, including rollouts, line searches and bookkeeping.
    """

    linearize_s: float
    qp_s: float
    total_s: float


@runtime_checkable
class Plan(Protocol):
    """What every planner returns (see the module docstring)."""

    @property
    def status(self) -> Status: ...

    @property
    def u(self) -> NDArray[np.float64]: ...

    @property
    def y(self) -> NDArray[np.float64]: ...

    @property
    def objective(self) -> float: ...

    @property
    def iterations(self) -> int: ...

    @property
    def message(self) -> str: ...

    @property
    def timings(self) -> Timings: ...


class Planner(Protocol):
    """Anything with ``problem`` and ``solve(data, u_init=None) -> Plan``.

    ``u_init (N, nu)`` is the initial plan of an iterative planner (default: the previous plan
    shifted by one step); a convex QP's solution does not depend on it.
    """

    problem: MPCProblem

    def solve(self, data: StepData, u_init: NDArray[np.float64] | None = None) -> Plan: ...


@dataclass(frozen=True, eq=False, kw_only=True)
class PlanResult:
    """A nonlinear planner's :class:`Plan` (SQP, RTI, GDM, SLSQP), built by keyword.

    Attributes
    ----------
    status : Status
        Canonical status.
    u : ndarray
        ``(N, nu)`` planned inputs (inside the input box).
    y : ndarray
        ``(N, ny)`` the nonlinear model's rollout of ``u``.
    objective : float
        The true MPC objective at ``(u, y)`` (:func:`qpmpc.sqp.mpc_objective`).
    iterations : int
        Outer iterations (SQP: linearisations; GDM: Adam updates; SLSQP: its iterations).
    timings : Timings
    message : str
    objectives : tuple of float
        The objective at the start and after every accepted iterate (GDM: at every update).
    """

    status: Status
    u: NDArray[np.float64]
    y: NDArray[np.float64]
    objective: float
    iterations: int
    timings: Timings
    message: str = ""
    objectives: tuple[float, ...] = ()

    @property
    def first_input(self) -> NDArray[np.float64]:
        """``u[0]``, the input to apply now."""
        return self.u[0]
