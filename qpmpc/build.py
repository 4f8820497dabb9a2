r"""MPC problem → QP with a fixed sparsity pattern, and the per-step value updates.

Sparse form (default): variables stage by stage ``z = [u_0, y_1, s_0, u_1, y_2, s_1, …]``; the
ARX dynamics are equality rows. Condensed form: outputs eliminated through the prediction
``Y = Φ U + ψ`` (``Φ`` from the model, ``ψ`` the free response from the lag history and the
disturbance forecast), variables ``z = [u_0, s_0, u_1, s_1, …]``.

Rows are grouped stage by stage: dynamics (sparse form), input box, input rate, hard output
bounds, soft lower side ``y + s ≥ y_lo``, soft upper side ``y - s ≤ y_hi``, slack ``s ≥ 0``.
Rows exist only for bounds the :class:`~qpmpc.problem.MPCProblem` declares finite.

A receding-horizon step changes only ``q``, ``lower``, ``upper`` (and the objective offset);
a new model of the same shape (LTV, SQP) changes only the values of ``A`` (and of ``P`` in the
condensed form with tracking).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from qpmpc.arx import ARXModel
from qpmpc.errors import ProblemError
from qpmpc.problem import MPCProblem, ResolvedStep, StepData
from qpmpc.qp import QP

__all__ = ["Layout", "QPBuilder", "StepVectors", "build_qp"]

Form = Literal["sparse", "condensed"]
_FAMILIES = ("dynamics", "input_box", "input_rate", "output_hard", "soft_lower", "soft_upper", "slack")


@dataclass(frozen=True, eq=False)
class Layout:
    """Where each MPC quantity lives in the QP.

    Attributes
    ----------
    form : {"sparse", "condensed"}
    u_idx, y_idx, s_idx : ndarray of int
        ``(N, nu)``, ``(N, ny)`` (``None`` in the condensed form) and ``(N, ns)`` indices into ``z``.
    rows : Mapping[str, ndarray]
        Row indices of each constraint family (``dynamics``, ``input_box``, ``input_rate``,
        ``output_hard``, ``soft_lower``, ``soft_upper``, ``slack``), in time-major order.
    n, m : int
        Numbers of variables and rows.
    """

    form: Form
    u_idx: NDArray[np.int64]
    y_idx: NDArray[np.int64] | None
    s_idx: NDArray[np.int64]
    rows: Mapping[str, NDArray[np.int64]]
    n: int
    m: int


@dataclass(frozen=True, eq=False)
class StepVectors:
    """The per-step values written into a set-up solver."""

    q: NDArray[np.float64]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    offset: float
    psi: NDArray[np.float64] | None = field(default=None, repr=False)  # (N, ny) free response, condensed form


class QPBuilder:
    """Turns an :class:`MPCProblem` into QPs with one sparsity pattern.

    Parameters
    ----------
    problem : MPCProblem
    form : {"sparse", "condensed"}
        Keep outputs as variables (banded, scales with ``N``) or eliminate them (dense in ``U``).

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

    def __init__(self, problem: MPCProblem, form: Form = "sparse") -> None:
        if not isinstance(problem, MPCProblem):
            raise ProblemError(f"problem: expected an MPCProblem, got {type(problem).__name__}")
        if form not in ("sparse", "condensed"):
            raise ProblemError(f"form: expected 'sparse' or 'condensed', got {form!r}")
        self.problem = problem
        self.form: Form = form
        pb = problem
        N, nu, ny, ns = pb.horizon, pb.nu, pb.ny, pb.ns
        self._model = pb.model
        # columns ---------------------------------------------------------------------------
        if form == "sparse":
            w = nu + ny + ns
            base = np.arange(N)[:, None] * w
            u_idx = base + np.arange(nu)
            y_idx: NDArray[np.int64] | None = base + nu + np.arange(ny)
            s_idx = base + nu + ny + np.arange(ns)
        else:
            w = nu + ns
            base = np.arange(N)[:, None] * w
            u_idx = base + np.arange(nu)
            y_idx = None
            s_idx = base + nu + np.arange(ns)
        n = N * w
        self._u_flat = u_idx.ravel()
        # masks of existing rows ------------------------------------------------------------
        fin = np.isfinite
        self._mask = {
            "input_box": fin(pb.u_min) | fin(pb.u_max),
            "input_rate": (fin(pb.du_min) | fin(pb.du_max)) if pb.du_min is not None else np.zeros((N, nu), bool),
            "output_hard": (fin(pb.y_min) | fin(pb.y_max)) if pb.y_min is not None else np.zeros((N, ny), bool),
            "soft_lower": fin(pb.y_lo),
            "soft_upper": fin(pb.y_hi),
            "slack": np.ones((N, ns), bool),
            "dynamics": np.full((N, ny), form == "sparse"),
        }
        # rows, stage by stage --------------------------------------------------------------
        rows: dict[str, list[int]] = {f: [] for f in _FAMILIES}
        r = 0
        for t in range(N):
            for f in _FAMILIES:
                k = int(self._mask[f][t].sum())
                rows[f].extend(range(r, r + k))
                r += k
        m = r
        self._rows = {f: np.asarray(v, dtype=np.int64) for f, v in rows.items()}
        self.layout = Layout(form, u_idx, y_idx, s_idx, MappingProxyType(self._rows), n, m)
        if form == "condensed":
            self._Phi = self._prediction_matrix(self._model)
        # A: COO entries, each value gathered from a source vector V(model) ----------------
        self._build_A_structure()
        self._build_P_structure()
        self._equality = np.zeros(m, bool)
        self._equality[self._rows["dynamics"]] = True

    # --- structure -------------------------------------------------------------------------
    def _coeff_masks(self) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        m = self._model
        if self.problem.dense_coefficients:
            return np.ones(m.A.shape[-3:], bool), np.ones(m.B.shape[-3:], bool)
        A = np.abs(m.A).max(axis=0) if m.time_varying else np.abs(m.A)
        B = np.abs(m.B).max(axis=0) if m.time_varying else np.abs(m.B)
        return A != 0, B != 0

    def _build_A_structure(self) -> None:
        pb, lay = self.problem, self.layout
        N, nu, ny = pb.horizon, pb.nu, pb.ny
        p, q = pb.model.p, pb.model.q
        R_: list[NDArray[np.int64]] = []
        C_: list[NDArray[np.int64]] = []
        S_: list[NDArray[np.int64]] = []  # index into the value source vector
        # source layout: [1, -1, -A(N,p,ny,ny), -B(N,q,ny,nu)] (sparse) or [1, -1, Phi] (condensed)
        ONE, MINUS = 0, 1
        offA = 2
        offB = offA + N * p * ny * ny
        self._src_len = offB + N * q * ny * nu if self.form == "sparse" else 2 + N * ny * N * nu

        def add(rows: NDArray[np.int64], cols: NDArray[np.int64], src: NDArray[np.int64] | int) -> None:
            rows, cols = np.asarray(rows, np.int64).ravel(), np.asarray(cols, np.int64).ravel()
            R_.append(rows)
            C_.append(cols)
            S_.append(np.broadcast_to(np.asarray(src, np.int64), rows.shape).ravel())

        def output_entries(rows: NDArray[np.int64], t: NDArray[np.int64], j: NDArray[np.int64]) -> None:
            """Coefficients of y[t+1, j] in rows: a column (sparse) or a causal row of Φ (condensed)."""
            if self.form == "sparse":
                add(rows, lay.y_idx[t, j], ONE)  # type: ignore[index]
                return
            for row, tt, jj in zip(rows, t, j):
                k = np.arange((tt + 1) * nu)  # inputs u_0..u_t
                add(np.full(k.shape, row), self._u_flat[k], 2 + (tt * ny + jj) * (N * nu) + k)

        rows = self._rows
        if self.form == "sparse":
            Am, Bm = self._coeff_masks()
            dyn = rows["dynamics"].reshape(N, ny)
            add(dyn, lay.y_idx, ONE)  # type: ignore[arg-type]
            for t in range(N):
                for i in range(p):
                    if t - i >= 1:
                        a, b = np.nonzero(Am[i])
                        add(dyn[t, a], lay.y_idx[t - i - 1, b], offA + ((t * p + i) * ny + a) * ny + b)  # type: ignore[index]
                for j in range(q):
                    if t - j >= 0:
                        a, b = np.nonzero(Bm[j])
                        add(dyn[t, a], lay.u_idx[t - j, b], offB + ((t * q + j) * ny + a) * nu + b)
        t, i = np.nonzero(self._mask["input_box"])
        add(rows["input_box"], lay.u_idx[t, i], ONE)
        t, i = np.nonzero(self._mask["input_rate"])
        add(rows["input_rate"], lay.u_idx[t, i], ONE)
        later = t >= 1
        add(rows["input_rate"][later], lay.u_idx[t[later] - 1, i[later]], MINUS)
        t, j = np.nonzero(self._mask["output_hard"])
        output_entries(rows["output_hard"], t, j)
        soft = np.asarray(pb.soft_outputs, np.int64)
        for fam, sign in (("soft_lower", ONE), ("soft_upper", MINUS)):
            t, k = np.nonzero(self._mask[fam])
            output_entries(rows[fam], t, soft[k])
            add(rows[fam], lay.s_idx[t, k], sign)
        t, k = np.nonzero(self._mask["slack"])
        add(rows["slack"], lay.s_idx[t, k], ONE)

        Rr, Cc, Ss = np.concatenate(R_), np.concatenate(C_), np.concatenate(S_)
        order = np.arange(Rr.size) + 1.0
        coo = sp.coo_matrix((order, (Rr, Cc)), shape=(lay.m, lay.n))
        A = coo.tocsc()
        A.sort_indices()
        if A.nnz != Rr.size:
            raise ProblemError("internal: duplicate entries in the constraint pattern")  # pragma: no cover
        self._A_src = Ss[A.data.astype(np.int64) - 1]
        self._A_pattern = A

    def _A_source(self, model: ARXModel) -> NDArray[np.float64]:
        N = self.problem.horizon
        if self.form == "sparse":
            ltv = model.as_ltv(N)
            return np.concatenate(([1.0, -1.0], -ltv.A.ravel(), -ltv.B.ravel()))
        return np.concatenate(([1.0, -1.0], self._prediction_matrix(model).ravel()))

    def _P_entries(self, model: ARXModel) -> sp.csc_matrix:
        """Upper triangle of P = move block + tracking + slack curvature, as CSC (zeros kept)."""
        pb, lay = self.problem, self.layout
        N, n = pb.horizon, lay.n
        R2 = 2.0 * np.asarray(pb.R)
        rr: list[NDArray[np.int64]] = []
        cc: list[NDArray[np.int64]] = []
        vv: list[NDArray[np.float64]] = []

        def add(rows: NDArray[np.int64], cols: NDArray[np.int64], block: NDArray[np.float64]) -> None:
            r, c = np.meshgrid(rows, cols, indexing="ij")
            rr.append(r.ravel())
            cc.append(c.ravel())
            vv.append(np.asarray(block, dtype=np.float64).ravel())

        # Σ (u_t - u_{t-1})ᵀ R (u_t - u_{t-1}): 2R on u_t (twice for t < N-1), -2R between u_t, u_{t+1}
        if np.any(R2):
            for t in range(N):
                add(lay.u_idx[t], lay.u_idx[t], R2 * (2.0 if t + 1 < N else 1.0))
                if t + 1 < N:
                    add(lay.u_idx[t], lay.u_idx[t + 1], -R2)
                    add(lay.u_idx[t + 1], lay.u_idx[t], -R2)
        if pb.Q is not None:
            if self.form == "sparse":
                for t in range(N):
                    add(lay.y_idx[t], lay.y_idx[t], 2.0 * pb.Q[t])  # type: ignore[index]
            else:
                Phi = self._prediction_matrix(model).reshape(N, pb.ny, -1)
                H = 2.0 * np.einsum("tai,tab,tbj->ij", Phi, pb.Q, Phi)
                add(self._u_flat, self._u_flat, H)
        s = lay.s_idx.ravel()
        rr.append(s)
        cc.append(s)
        vv.append(pb.rho.ravel())
        r, c, v = np.concatenate(rr), np.concatenate(cc), np.concatenate(vv)
        up = r <= c
        P = sp.coo_matrix((v[up], (r[up], c[up])), shape=(n, n)).tocsc()
        P.sum_duplicates()
        P.sort_indices()
        return P

    def _build_P_structure(self) -> None:
        self._P_pattern = self._P_entries(self._model)

    def _P_values(self, model: ARXModel) -> NDArray[np.float64]:
        if model is self._model:
            return self._P_pattern.data.copy()
        P = self._P_entries(model)
        if not (np.array_equal(P.indptr, self._P_pattern.indptr) and np.array_equal(P.indices, self._P_pattern.indices)):
            raise ProblemError("internal: P pattern changed with the model")  # pragma: no cover
        return P.data

    # --- model-dependent pieces ---------------------------------------------------------------
    def _prediction_matrix(self, model: ARXModel) -> NDArray[np.float64]:
        """``Φ`` of shape ``(N·ny, N·nu)``: ``∂y[t+1]/∂u[k]`` (zero for ``k > t``)."""
        if model is self._model and hasattr(self, "_Phi"):
            return self._Phi
        pb = self.problem
        N, nu, ny = pb.horizon, pb.nu, pb.ny
        G = np.zeros((N, ny, N * nu))
        for t in range(N):
            A, B, _, _ = model.at(t)
            for i in range(model.p):
                if t - i >= 1:
                    G[t] += A[i] @ G[t - i - 1]
            for j in range(model.q):
                if t - j >= 0:
                    G[t][:, (t - j) * nu:(t - j + 1) * nu] += B[j]
        return G.reshape(N * ny, N * nu)

    @staticmethod
    def _rhs(step: ResolvedStep, N: int) -> NDArray[np.float64]:
        """Known part of each dynamics row: offset, history terms and disturbances, ``(N, ny)``."""
        m = step.model
        ltv = m.time_varying
        rhs = np.array(np.broadcast_to(m.e, (N, m.ny)), dtype=np.float64)
        dd = np.concatenate((step.d_past, step.d), axis=0)
        for k in range(m.r):
            dk = dd[m.r - 1 - k: m.r - 1 - k + N]
            rhs += np.einsum("tab,tb->ta", m.C[:, k], dk) if ltv else dk @ m.C[k].T
        nup = step.u_past.shape[0]
        for t in range(min(m.p, N)):
            A = m.A[t] if ltv else m.A
            for i in range(t, m.p):
                rhs[t] += A[i] @ step.y_past[m.p - 1 + t - i]
        for t in range(min(m.q - 1, N)):
            B = m.B[t] if ltv else m.B
            for j in range(t + 1, m.q):
                rhs[t] += B[j] @ step.u_past[nup + t - j]
        return rhs

    @staticmethod
    def _free_response(step: ResolvedStep, rhs: NDArray[np.float64]) -> NDArray[np.float64]:
        m = step.model
        N = rhs.shape[0]
        psi = rhs.copy()
        for t in range(N):
            A = m.A[t] if m.time_varying else m.A
            for i in range(m.p):
                if t - i >= 1:
                    psi[t] += A[i] @ psi[t - i - 1]
        return psi

    # --- public ------------------------------------------------------------------------------
    def resolve(self, data: StepData | ResolvedStep) -> ResolvedStep:
        """Validate step data against the problem (idempotent)."""
        return data if isinstance(data, ResolvedStep) else ResolvedStep.from_data(self.problem, data)

    def vectors(self, data: StepData | ResolvedStep) -> StepVectors:
        """``q``, ``lower``, ``upper`` and the objective offset for one step."""
        st = self.resolve(data)
        pb, lay, rows = self.problem, self.layout, self._rows
        N, ny = pb.horizon, pb.ny
        Rm = np.asarray(pb.R)
        u_prev = st.u_prev
        q = np.zeros(lay.n)
        cu = st.c_u.copy()
        cu[0] -= 2.0 * Rm @ u_prev
        offset = float(u_prev @ Rm @ u_prev)
        cy = st.c_y.copy()
        if pb.Q is not None:
            ref = st.y_ref  # validated non-None
            cy -= 2.0 * np.einsum("tab,tb->ta", pb.Q, ref)
            offset += float(np.einsum("ta,tab,tb->", ref, pb.Q, ref))
        q[lay.s_idx] = st.gamma
        lower = np.empty(lay.m)
        upper = np.empty(lay.m)
        rhs = self._rhs(st, N)
        psi = None
        if self.form == "sparse":
            q[lay.u_idx] = cu
            q[lay.y_idx] = cy  # type: ignore[index]
            lower[rows["dynamics"]] = rhs.ravel()
            upper[rows["dynamics"]] = rhs.ravel()
            shift = np.zeros((N, ny))
        else:
            psi = self._free_response(st, rhs)
            Phi = self._prediction_matrix(st.model)
            gy = cy.ravel()
            offset += float(st.c_y.ravel() @ psi.ravel())
            if pb.Q is not None:
                dev = (psi - st.y_ref).ravel()  # type: ignore[operator]
                Qbar = sp.block_diag(list(pb.Q)).tocsr()
                gy = st.c_y.ravel() + 2.0 * (Qbar @ dev)
                offset = float(u_prev @ Rm @ u_prev + st.c_y.ravel() @ psi.ravel() + dev @ (Qbar @ dev))
            q[self._u_flat] = cu.ravel() + Phi.T @ gy
            shift = psi
        mk = self._mask
        lower[rows["input_box"]] = st.u_min[mk["input_box"]]
        upper[rows["input_box"]] = st.u_max[mk["input_box"]]
        if pb.du_min is not None:
            mr = mk["input_rate"]
            dlo, dhi = pb.du_min.copy(), pb.du_max.copy()
            dlo[0] += u_prev
            dhi[0] += u_prev
            lower[rows["input_rate"]] = dlo[mr]
            upper[rows["input_rate"]] = dhi[mr]
        if pb.y_min is not None:
            mh = mk["output_hard"]
            lower[rows["output_hard"]] = (pb.y_min - shift)[mh]
            upper[rows["output_hard"]] = (pb.y_max - shift)[mh]
        soft = list(pb.soft_outputs)
        sh = shift[:, soft]
        lower[rows["soft_lower"]] = (st.y_lo - sh)[mk["soft_lower"]]
        upper[rows["soft_lower"]] = np.inf
        lower[rows["soft_upper"]] = -np.inf
        upper[rows["soft_upper"]] = (st.y_hi - sh)[mk["soft_upper"]]
        lower[rows["slack"]] = 0.0
        upper[rows["slack"]] = np.inf
        return StepVectors(q, lower, upper, offset, psi)

    def A_values(self, model: ARXModel | None = None) -> NDArray[np.float64]:
        """Values of ``A`` on the fixed pattern (CSC data order) for ``model``."""
        return self._A_source(self._model if model is None else model)[self._A_src]

    def P_values(self, model: ARXModel | None = None) -> NDArray[np.float64]:
        """Values of the upper triangle of ``P`` on the fixed pattern (CSC data order)."""
        return self._P_values(self._model if model is None else model)

    @property
    def P_depends_on_model(self) -> bool:
        """True when ``P`` changes with the model (condensed form with tracking)."""
        return self.form == "condensed" and self.problem.Q is not None

    def build(self, data: StepData | ResolvedStep) -> QP:
        """A fresh QP for ``data`` (same pattern as every other step)."""
        st = self.resolve(data)
        v = self.vectors(st)
        A = sp.csc_matrix((self.A_values(st.model), self._A_pattern.indices, self._A_pattern.indptr), shape=self._A_pattern.shape)
        P = sp.csc_matrix((self.P_values(st.model), self._P_pattern.indices, self._P_pattern.indptr), shape=self._P_pattern.shape)
        return QP(P, v.q, A, v.lower, v.upper, self._equality.copy(), v.offset)

    def split(
        self, z: NDArray[np.float64], vectors: StepVectors, model: ARXModel | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(u (N, nu), y (N, ny), s (N, ns))`` from a QP solution ``z``."""
        lay = self.layout
        u = z[lay.u_idx]
        s = z[lay.s_idx]
        if self.form == "sparse":
            y = z[lay.y_idx]  # type: ignore[index]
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
