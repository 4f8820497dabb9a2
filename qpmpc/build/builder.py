"""QPBuilder: an MPC problem turned into QPs with one sparsity pattern, step after step."""

from __future__ import annotations

from typing import Literal, Protocol

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from qpmpc.arx import ARXModel
from qpmpc.build.fastpath import AffineStepMap
from qpmpc.build.layout import Form, Layout, make_layout, row_masks
from qpmpc.build.pattern import A_source, APattern, P_upper, prediction_matrix
from qpmpc.build.vectors import StepVectors, VectorFormulas
from qpmpc.errors import ProblemError
from qpmpc.prediction import Prediction
from qpmpc.problem import MPCProblem, ResolvedStep, StepData
from qpmpc.qp import QP

__all__ = ["FastPath", "QPBuilder", "StepPath", "build_qp"]

FastPath = Literal["affine", "none"]


class StepPath(Protocol):
    """A faster way to the per-step vectors of plain step data (``None``: take the formulas)."""

    def vectors(self, data: StepData) -> StepVectors | None: ...


class _NoFastPath:
    """Every step through the direct formulas."""

    def vectors(self, data: StepData) -> StepVectors | None:  # noqa: ARG002 - the protocol's signature
        return None


class QPBuilder:
    """Turns an :class:`MPCProblem` into QPs with one sparsity pattern.

    Parameters
    ----------
    problem : MPCProblem
    form : {"sparse", "condensed"}
        Keep outputs as variables (banded, scales with ``N``) or eliminate them (dense in ``U``).
    fast_path : {"affine", "none"}
        How :meth:`step_vectors` computes the vectors of plain float step data for the problem's
        own model: the compiled affine map (:class:`~qpmpc.build.fastpath.AffineStepMap`, the
        default) or the direct formulas of :meth:`vectors` every time. Both give the same vectors.

    Examples
    --------
    >>> import numpy as np
    >>> from qpmpc import ARXModel, MPCProblem, StepData, QPBuilder
    >>> m = ARXModel(A=[[[0.9]]], B=[[[0.1, -0.2]]], C=[[[0.05]]])
    >>> pb = MPCProblem(m, horizon=4, soft_outputs=(0,), c_u=[1.0, 3.0], u_min=0.0, u_max=1.0,
    ...                 y_lo=21.0, y_hi=24.0)
    >>> b = QPBuilder(pb)
    >>> data = StepData(y_past=[[20.0]], u_past=[[0.0, 0.0]], d_forecast=np.zeros((4, 1)))
    >>> qp = b.build(data)
    >>> (qp.n, qp.m) == (b.layout.n, b.layout.m)
    True
    """

    def __init__(self, problem: MPCProblem, form: Form = "sparse", fast_path: FastPath = "affine") -> None:
        if not isinstance(problem, MPCProblem):
            raise ProblemError(f"problem: expected an MPCProblem, got {type(problem).__name__}")
        if form not in ("sparse", "condensed"):
            raise ProblemError(f"form: expected 'sparse' or 'condensed', got {form!r}")
        if fast_path not in ("affine", "none"):
            raise ProblemError(f"fast_path: expected 'affine' or 'none', got {fast_path!r}")
        self.problem = problem
        self.form: Form = form
        self._model = problem.model
        self._mask = row_masks(problem, form)
        self.layout: Layout = make_layout(problem, form, self._mask)
        if form == "condensed":
            self._Phi = prediction_matrix(self._model, problem.horizon)
        self._A = APattern.of(problem, self.layout, self._mask)
        self._P_pattern = P_upper(problem, self.layout, self._Phi if self.P_depends_on_model else None)
        self._equality = np.zeros(self.layout.m, bool)
        self._equality[self.layout.rows["dynamics"]] = True
        self.formulas = VectorFormulas(problem, self.layout, self._mask, self._prediction_matrix)
        self.fast: StepPath = AffineStepMap(self.formulas) if fast_path == "affine" else _NoFastPath()

    # --- model-dependent pieces ---------------------------------------------------------------
    def _prediction_matrix(self, model: ARXModel | Prediction) -> NDArray[np.float64]:
        """``Φ`` of shape ``(N·ny, N·nu)``: ``∂y[t+1]/∂u[k]`` (zero for ``k > t``)."""
        if isinstance(model, Prediction):
            return model.G
        if model is self._model and hasattr(self, "_Phi"):
            return self._Phi
        return prediction_matrix(model, self.problem.horizon)

    @property
    def _maps(self) -> dict[int, tuple[ARXModel, NDArray[np.float64] | sp.csr_matrix, NDArray[np.float64]]]:
        """The cached history map (model id → (model, K, base)); at most one model."""
        return self.formulas.history.maps

    # --- public ------------------------------------------------------------------------------
    def resolve(self, data: StepData | ResolvedStep) -> ResolvedStep:
        """Validate step data against the problem (idempotent)."""
        return data if isinstance(data, ResolvedStep) else ResolvedStep.from_data(self.problem, data)

    def vectors(self, data: StepData | ResolvedStep) -> StepVectors:
        """``q``, ``lower``, ``upper`` and the objective offset for one step (the direct formulas)."""
        return self.formulas.vectors(self.resolve(data))

    def _fast_vectors(self, data: StepData) -> StepVectors | None:
        """Return the fast path alone (``None`` where it does not apply)."""
        return self.fast.vectors(data)

    def step_vectors(self, data: StepData | ResolvedStep) -> tuple[StepVectors, ARXModel | Prediction]:
        """Per-step vectors and the model in effect; the fast path for plain arrays.

        Equal to :meth:`vectors` (a test checks it); invalid data raise the same errors.
        """
        if type(data) is StepData and (data.model is None or data.model is self.problem.model):
            out = self.fast.vectors(data)
            if out is not None:
                return out, self.problem.model
        st = self.resolve(data)
        return self.formulas.vectors(st), st.model

    def A_values(self, model: ARXModel | Prediction | None = None) -> NDArray[np.float64]:
        """Values of ``A`` on the fixed pattern (CSC data order) for ``model``."""
        m = self._model if model is None else model
        return A_source(self.problem, self.form, m, self._prediction_matrix)[self._A.source]

    def P_values(self, model: ARXModel | Prediction | None = None) -> NDArray[np.float64]:
        """Values of the upper triangle of ``P`` on the fixed pattern (CSC data order)."""
        m = self._model if model is None else model
        if m is self._model or not self.P_depends_on_model:
            return self._P_pattern.data.copy()
        P = P_upper(self.problem, self.layout, self._prediction_matrix(m))
        same = np.array_equal(P.indptr, self._P_pattern.indptr) and np.array_equal(P.indices, self._P_pattern.indices)
        if not same:
            raise ProblemError("internal: P pattern changed with the model")  # pragma: no cover
        return P.data

    @property
    def P_depends_on_model(self) -> bool:
        """True when ``P`` changes with the model (condensed form with tracking)."""
        return self.form == "condensed" and self.problem.Q is not None

    def build(self, data: StepData | ResolvedStep) -> QP:
        """Build a fresh QP for ``data`` (same pattern as every other step)."""
        st = self.resolve(data)
        v = self.formulas.vectors(st)
        Ap, Pp = self._A.pattern, self._P_pattern
        A = sp.csc_matrix((self.A_values(st.model), Ap.indices, Ap.indptr), shape=Ap.shape)
        P = sp.csc_matrix((self.P_values(st.model), Pp.indices, Pp.indptr), shape=Pp.shape)
        return QP(P, v.q, A, v.lower, v.upper, self._equality.copy(), v.offset)

    def split(
        self, z: NDArray[np.float64], vectors: StepVectors, model: ARXModel | Prediction | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(u (N, nu), y (N, ny), s (N, ns))`` from a QP solution ``z``."""
        lay = self.layout
        u = z[lay.u_idx]
        s = z[lay.s_idx]
        if lay.y_idx is not None:
            y = z[lay.y_idx]
        else:
            pb = self.problem
            Phi = self._prediction_matrix(self._model if model is None else model)
            y = (Phi @ u.ravel()).reshape(pb.horizon, pb.ny) + vectors.psi  # type: ignore[operator]
        return u, y, s


def build_qp(problem: MPCProblem, data: StepData, form: Form = "sparse") -> tuple[QP, Layout]:
    """Build the QP of one MPC step.

    Examples
    --------
    >>> import numpy as np
    >>> from qpmpc import ARXModel, MPCProblem, StepData, build_qp
    >>> m = ARXModel(A=[[[0.9]]], B=[[[0.1]]], C=[[[0.0]]])
    >>> qp, layout = build_qp(MPCProblem(m, horizon=3, u_min=0, u_max=1),
    ...                       StepData([[20.0]], [[0.0]], np.zeros((3, 1))))
    >>> layout.u_idx.shape
    (3, 1)
    """
    b = QPBuilder(problem, form)
    return b.build(data), b.layout
