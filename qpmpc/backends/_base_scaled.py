"""A backend behind the seam's units: it solves the scaled QP; the caller sees the user's QP.

:class:`ScaledBackend` wraps any :class:`~qpmpc.backends.base.Backend` with a
:class:`~qpmpc.build.scaling.SeamScaling` fixed at setup: ``qp`` is the user's QP (what the
certificate checks), updates are mapped elementwise, answers and warm starts are mapped back.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpmpc.backends.base import Backend
from qpmpc.build.scaling import SeamScaling
from qpmpc.errors import ProblemError
from qpmpc.qp import QP
from qpmpc.solution import QPResult

__all__ = ["SCALED_BY_DEFAULT", "ScaledBackend", "scaled_seam"]

#: backends handed the scaled QP unless ``scale=False`` (their convergence depends on the units)
SCALED_BY_DEFAULT = frozenset({"osqp"})


def scaled_seam(backend: Backend, name: str | None, scale: bool | None) -> Backend:
    """``backend`` behind the seam's scaling where ``scale`` asks for it (``None``: the default for ``name``).

    Parameters
    ----------
    backend : Backend
        The solver.
    name : str or None
        The name it was made from (``None`` for an instance the caller made: not scaled by default).
    scale : bool or None
        Scale, do not, or the default (:data:`SCALED_BY_DEFAULT`).

    Returns
    -------
    Backend
    """
    if scale is not None and not isinstance(scale, bool):
        raise ProblemError(f"scale: expected True, False or None, got {scale!r}")
    on = (name in SCALED_BY_DEFAULT) if scale is None else scale
    if not on or isinstance(backend, ScaledBackend):
        return backend
    if backend.name == "hpipm":
        raise ProblemError("scale: expected False or None for 'hpipm' (it solves the stage-wise problem it builds "
                           "from the layout, unscaled), got True")
    return ScaledBackend(backend)


class ScaledBackend(Backend):
    """Run ``inner`` on the QP in the seam's units (:mod:`qpmpc.build.scaling`).

    Parameters
    ----------
    inner : Backend
        The solver; its options (tolerances included) apply to the scaled QP, the certificate
        judges the answer on the user's QP. The residuals a result carries are the solver's, on
        the scaled QP (``MPCSolver`` replaces them by the certificate's unless ``certify=False``).

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> from qpmpc import QP
    >>> from qpmpc.backends import make_backend
    >>> qp = QP(sp.csc_matrix(np.eye(1)), np.array([-600.0]), sp.csc_matrix(np.eye(1) * 1e3),
    ...         np.array([290e3]), np.array([295e3]))
    >>> b = ScaledBackend(make_backend("clarabel")); b.setup(qp)
    >>> r = b.solve(); (r.status.value, round(float(r.x[0]), 2))
    ('solved', 295.0)
    """

    name = "scaled"

    def __init__(self, inner: Backend) -> None:
        if not isinstance(inner, Backend):
            raise ProblemError(f"inner: expected a Backend, got {type(inner).__name__}")
        super().__init__(inner.options)
        self.inner = inner
        self.supports_warm_start = inner.supports_warm_start  # type: ignore[misc]
        self.scaling: SeamScaling | None = None

    def bind(self, layout: Any) -> None:
        self.inner.bind(layout)

    def _setup(self, qp: QP) -> None:
        self.scaling = s = SeamScaling.of(qp)
        self.inner.setup(s.qp(qp))

    def _update(
        self,
        new: QP,
        *,
        q: NDArray[np.float64] | None,
        lower: NDArray[np.float64] | None,
        upper: NDArray[np.float64] | None,
        A_values: NDArray[np.float64] | None,
        P_values: NDArray[np.float64] | None,
    ) -> None:
        s = self._scale()
        self.inner.update(
            q=None if q is None else s.q(q),
            lower=None if lower is None else s.bound(lower),
            upper=None if upper is None else s.bound(upper),
            A_values=None if A_values is None else s.A_values(A_values),
            P_values=None if P_values is None else s.P_values(P_values),
            offset=new.offset,
        )

    def warm_start(self, x: NDArray[np.float64], y: NDArray[np.float64] | None = None) -> None:
        s = self._scale()
        self.inner.warm_start(s.x_in(x), None if y is None else s.y_in(y))

    def solve(self) -> QPResult:
        return self._out(self.inner.solve())

    def refine(self) -> QPResult | None:
        r = self.inner.refine()
        return None if r is None else self._out(r)

    def _scale(self) -> SeamScaling:
        if self.scaling is None:
            raise ProblemError("backend: call setup(qp) before update/solve")
        return self.scaling

    def _out(self, r: QPResult) -> QPResult:
        """Return the answer in the user's units (NaN results stay NaN; the objective is unscaled already)."""
        if not r.status.has_solution:
            return r
        s = self._scale()
        return QPResult(r.status, s.x_out(r.x), s.y_out(r.y), r.objective, r.iterations, r.solve_time_s,
                        r.primal_residual, r.dual_residual, r.message)
