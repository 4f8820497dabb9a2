"""Solver outcome: a canonical status and the solution of one MPC (or QP) solve."""

from __future__ import annotations

import enum
from dataclasses import MISSING, dataclass, field, fields
from typing import TYPE_CHECKING, TypeVar

import numpy as np
from numpy.typing import NDArray

from qpmpc.plan import Timings

__all__ = ["QPResult", "Solution", "Status"]

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

_T = TypeVar("_T", bound="DataclassInstance")


class Status(enum.Enum):
    """Canonical status of a solve, mapped from every backend's own codes."""

    SOLVED = "solved"
    INACCURATE = "inaccurate"
    INFEASIBLE = "infeasible"
    MAX_ITERATIONS = "max_iterations"
    TIME_LIMIT = "time_limit"
    ERROR = "error"

    @property
    def ok(self) -> bool:
        """True only for :attr:`SOLVED`."""
        return self is Status.SOLVED

    @property
    def has_solution(self) -> bool:
        """True when the primal vector is meaningful (solved or inaccurate)."""
        return self in (Status.SOLVED, Status.INACCURATE)


@dataclass(frozen=True, eq=False)
class QPResult:
    """What a backend returns for one QP solve (vectors in the QP's own variable order).

    ``x`` and ``y`` are NaN-filled when the status carries no solution, never stale values.
    ``y`` follows OSQP's sign convention for ``l ≤ Az ≤ u``.
    """

    status: Status
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    objective: float
    iterations: int
    solve_time_s: float
    primal_residual: float = float("nan")
    dual_residual: float = float("nan")
    message: str = ""

    @classmethod
    def of(cls, *values: object) -> QPResult:
        """Build from every field in order, positionally; the same object as ``QPResult(*values)``.

        Built without the frozen dataclass's per-field ``object.__setattr__`` (a per-step hot path).
        """
        return _of(cls, values)


@dataclass(frozen=True, eq=False)
class Solution:
    """Solution of one MPC problem.

    Attributes
    ----------
    status : Status
        Canonical status; arrays are NaN when ``not status.has_solution``.
    objective : float
        MPC objective (including constants) at the returned point.
    u : ndarray
        ``(N, nu)`` planned inputs.
    y : ndarray
        ``(N, ny)`` predicted outputs ``y[1..N]``.
    slack : ndarray
        ``(N, ns)`` comfort slacks of the soft-bounded outputs.
    iterations : int
        Solver iterations.
    setup_time_s, update_time_s, solve_time_s : float
        Wall times of the (first) setup, the value update of this step and the solve.
    primal_residual, dual_residual : float
        KKT residuals reported by (or computed for) the backend.
    backend : str
        Backend name.
    z, dual : ndarray
        Raw QP primal and dual vectors (for warm starts and embedding).
    message : str
        The backend's own status text (and, for an answer the certificate rejected, why).
    duality_gap : float
        Duality gap of ``(z, dual)`` computed from our QP data by :mod:`qpmpc.certificate`
        (NaN when not certified). ``primal_residual``/``dual_residual`` are then the
        certificate's too (largest bound violation, ``‖Pz + q + Aᵀy‖∞``).
    """

    status: Status
    objective: float
    u: NDArray[np.float64]
    y: NDArray[np.float64]
    slack: NDArray[np.float64]
    iterations: int
    setup_time_s: float
    update_time_s: float
    solve_time_s: float
    primal_residual: float
    dual_residual: float
    backend: str
    z: NDArray[np.float64] = field(repr=False)
    dual: NDArray[np.float64] = field(repr=False)
    message: str = ""
    duality_gap: float = float("nan")

    @classmethod
    def of(cls, *values: object) -> Solution:
        """Build from the fields in order, positionally (trailing fields with defaults may be left out).

        The same object as ``Solution(*values)``, built without the frozen dataclass's per-field
        ``object.__setattr__`` (a per-step hot path).
        """
        return _of(cls, values)

    @property
    def first_input(self) -> NDArray[np.float64]:
        """``u[0]``, the input to apply now."""
        return self.u[0]

    @property
    def timings(self) -> Timings:
        """The planner contract's :class:`~qpmpc.plan.Timings` (no linearisation; QP = update + solve)."""
        qp = self.update_time_s + self.solve_time_s
        return Timings(linearize_s=0.0, qp_s=qp, total_s=qp)


def _of(cls: type[_T], values: tuple[object, ...]) -> _T:
    spec = _FIELDS.get(cls)
    if spec is None:
        fs = fields(cls)
        required = sum(1 for f in fs if f.default is MISSING and f.default_factory is MISSING)
        tail = {f.name: f.default for f in fs if f.default is not MISSING}
        spec = _FIELDS[cls] = (tuple(f.name for f in fs), required, tail)
    names, required, tail = spec
    if not required <= len(values) <= len(names):
        raise TypeError(f"{cls.__name__}.of: expected {required} to {len(names)} values ({', '.join(names)}), "
                        f"got {len(values)}")
    obj = object.__new__(cls)
    d = obj.__dict__
    if len(values) < len(names):
        d.update({k: tail[k] for k in names[len(values):]})
    d.update(zip(names, values))
    return obj


_FIELDS: dict[type, tuple[tuple[str, ...], int, dict[str, object]]] = {}
