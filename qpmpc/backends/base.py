"""The backend seam: every solver receives the one QP form and is set up once, then updated."""

from __future__ import annotations

import abc
import importlib
import importlib.util
import math
from types import ModuleType
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from qpmpc.errors import BackendNotFound, ProblemError
from qpmpc.options import SolverOptions
from qpmpc.qp import QP
from qpmpc.solution import QPResult, Status

__all__ = ["Backend", "all_finite", "import_optional", "nan_result"]


def import_optional(module: str, extra: str) -> ModuleType:
    """Import an optional solver module or raise :class:`BackendNotFound` naming the extra."""
    if importlib.util.find_spec(module) is None:
        raise BackendNotFound(
            f"backend module {module!r} is not installed; install it with: pip install \"qpmpc-buildings[{extra}]\""
        )
    return importlib.import_module(module)


def all_finite(x: NDArray[np.float64]) -> bool:
    """Tell whether all entries are finite.

    A finite sum says so in one reduction; otherwise the entries are checked one by one (a sum
    of finite entries can overflow).
    """
    return math.isfinite(x.sum()) or bool(np.isfinite(x).all())


def nan_result(
    status: Status, n: int, m: int, *, iterations: int = 0, solve_time_s: float = 0.0, message: str = ""
) -> QPResult:
    """Return a result without a solution: NaN vectors, never stale values."""
    return QPResult(
        status, np.full(n, np.nan), np.full(m, np.nan), float("nan"), iterations, solve_time_s, message=message
    )


class Backend(abc.ABC):
    """A persistent QP solver for ``min ½zᵀPz + qᵀz s.t. l ≤ Az ≤ u``.

    Lifecycle: :meth:`setup` once (fixes the sparsity), then repeatedly :meth:`update` values,
    optionally :meth:`warm_start`, and :meth:`solve`. ``solve`` never raises on a solver
    failure: it returns a :class:`QPResult` whose status says what happened.
    """

    name: ClassVar[str]
    #: can this backend use a primal/dual warm start?
    supports_warm_start: ClassVar[bool] = False

    def __init__(self, options: SolverOptions | None = None) -> None:
        self.options = SolverOptions() if options is None else options
        if not isinstance(self.options, SolverOptions):
            raise ProblemError(f"options: expected a SolverOptions, got {type(self.options).__name__}")
        self._qp: QP | None = None

    @property
    def qp(self) -> QP:
        """The QP as currently loaded (after updates)."""
        if self._qp is None:
            raise ProblemError("backend: call setup(qp) before update/solve")
        return self._qp

    def bind(self, layout: Any) -> None:  # noqa: B027 - optional hook, nothing to do by default
        """Receive the builder's variable and row layout (``qpmpc.build.Layout``) before setup.

        A structure-exploiting backend (``hpipm``: the stage-wise form) reads the stages from it;
        the others need only the QP itself and ignore it. :class:`~qpmpc.solver.MPCSolver` calls it.
        """

    def setup(self, qp: QP) -> None:
        """Load ``qp`` (pattern and values)."""
        if not isinstance(qp, QP):
            raise ProblemError(f"qp: expected a QP, got {type(qp).__name__}")
        self._qp = qp
        self._setup(qp)

    def update(
        self,
        *,
        q: NDArray[np.float64] | None = None,
        lower: NDArray[np.float64] | None = None,
        upper: NDArray[np.float64] | None = None,
        A_values: NDArray[np.float64] | None = None,
        P_values: NDArray[np.float64] | None = None,
        offset: float | None = None,
    ) -> None:
        """Change values only: vectors, and the non-zeros of ``A``/``P`` on the fixed pattern."""
        qp = self.qp
        n, m = qp.q.shape[0], qp.lower.shape[0]
        if (q is not None and np.shape(q) != (n,)) or (lower is not None and np.shape(lower) != (m,)) or (
                upper is not None and np.shape(upper) != (m,)) or A_values is not None or P_values is not None:
            for name, v, size in (("q", q, n), ("lower", lower, m), ("upper", upper, m),
                                  ("A_values", A_values, qp.A.nnz), ("P_values", P_values, qp.P.nnz)):
                if v is not None and np.shape(v) != (size,):
                    raise ProblemError(f"{name}: expected shape ({size},), got {np.shape(v)}")
        new = qp.with_vectors(q=q, lower=lower, upper=upper, A_values=A_values, offset=offset)
        if P_values is not None:
            import scipy.sparse as sp

            P = sp.csc_matrix((P_values, qp.P.indices, qp.P.indptr), shape=qp.P.shape)
            new = QP.unchecked(P, new.q, new.A, new.lower, new.upper, new.equality, new.offset)
        self._update(new, q=q, lower=lower, upper=upper, A_values=A_values, P_values=P_values)
        self._qp = new

    def warm_start(  # noqa: B027 - an optional hook: the no-op default is meant for backends without warm starts
        self, x: NDArray[np.float64], y: NDArray[np.float64] | None = None
    ) -> None:
        """Offer a primal (and dual) guess; ignored by backends that cannot use one."""

    def refine(self) -> QPResult | None:
        """Solve again from the current iterate at tighter tolerances.

        For an answer whose certificate failed; ``None`` where the backend has no such continuation.
        """
        return None

    @abc.abstractmethod
    def _setup(self, qp: QP) -> None: ...

    @abc.abstractmethod
    def _update(
        self,
        new: QP,
        *,
        q: NDArray[np.float64] | None,
        lower: NDArray[np.float64] | None,
        upper: NDArray[np.float64] | None,
        A_values: NDArray[np.float64] | None,
        P_values: NDArray[np.float64] | None,
    ) -> None: ...

    @abc.abstractmethod
    def solve(self) -> QPResult:
        """Solve the loaded QP."""
