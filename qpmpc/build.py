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

import math
import operator
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from qpmpc.arx import ARXModel
from qpmpc.errors import ProblemError
from qpmpc.prediction import Prediction
from qpmpc.problem import MPCProblem, ResolvedStep, StepData
from qpmpc.qp import QP

__all__ = ["Layout", "QPBuilder", "StepVectors", "build_qp", "prediction_matrix"]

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


_ONE = np.ones(1)


@dataclass(frozen=True, eq=False)
class _FastPlan:
    """The per-step map for one combination of provided step-data fields.

    ``θ`` stacks the provided arrays (``fields``: index in ``QPBuilder._theta_names`` and
    shape) and a final 1 (the constant column). Entries at ``absent`` must equal
    ``absent_values`` (±inf) and stay out of the product, which takes the entries at ``finite``
    (all of ``θ`` when nothing is absent); they must be finite. ``matrix @ θ`` gives
    ``[q; lower; upper]`` (and ``ψ`` in the condensed form) in its first ``n_out`` rows, then
    ``n_lin`` rows of the offset's part linear in θ (condensed form, ``c_y`` not provided:
    ``c_yᵀψ``), ``R·u[-1]`` in ``n_ru`` rows, then ``n_check`` rows that must be ≥ 0
    (``hi - lo`` of provided bounds, provided ``γ``).
    """

    fields: tuple[tuple[int, tuple[int, int]], ...]
    matrix: object
    n_out: int
    n_lin: int
    n_ru: int
    n_check: int
    finite: NDArray[np.int64] | None
    absent: NDArray[np.int64] | None
    absent_values: NDArray[np.float64] | None
    u_prev: slice | None
    c_y: slice | None
    y_ref: slice | None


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
        self._prepare_vectors()
        self._prepare_fast()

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

    def _A_source(self, model: ARXModel | Prediction) -> NDArray[np.float64]:
        N = self.problem.horizon
        if self.form == "sparse":
            if isinstance(model, Prediction):
                raise ProblemError("model: a Prediction (Y = G U + ψ) needs the condensed form; build with form='condensed'")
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
    def _prediction_matrix(self, model: ARXModel | Prediction) -> NDArray[np.float64]:
        """``Φ`` of shape ``(N·ny, N·nu)``: ``∂y[t+1]/∂u[k]`` (zero for ``k > t``)."""
        if isinstance(model, Prediction):
            return model.G
        if model is self._model and hasattr(self, "_Phi"):
            return self._Phi
        return prediction_matrix(model, self.problem.horizon)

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

    def _map_worthwhile(self, model: ARXModel) -> bool:
        """Build the affine map only for a model used a second time in a row (receding horizon);
        a new model at every call (SQP) takes the direct formulas instead of ``K`` probes."""
        cached = self._maps.get(id(model))
        if cached is not None and cached[0] is model:
            return True
        last = getattr(self, "_last_model", None)
        self._last_model = model
        return last is model

    def _history_map(self, model: ARXModel) -> tuple[object, NDArray[np.float64]]:
        """Linear map ``θ = [y_past, u_past, d_past, d] ↦ rhs`` (sparse form) or ``↦ ψ`` (condensed).

        Both are affine in the data for a fixed model, so the per-step work is one mat-vec.
        Built from unit vectors through the direct formulas :meth:`_rhs`/:meth:`_free_response`.
        """
        cached = self._maps.get(id(model))
        if cached is not None and cached[0] is model:
            return cached[1], cached[2]
        pb = self.problem
        N, ny = pb.horizon, pb.ny
        shapes = ((model.p, model.ny), (max(model.q - 1, 1), model.nu), (model.r - 1, model.nd), (N, model.nd))
        sizes = [a * b for a, b in shapes]
        K = sum(sizes)

        def f(theta: NDArray[np.float64]) -> NDArray[np.float64]:
            parts, o = [], 0
            for (a, b), s in zip(shapes, sizes):
                parts.append(theta[o:o + s].reshape(a, b))
                o += s
            st = ResolvedStep(parts[0], parts[1], parts[2], parts[3], pb.c_u, pb.c_y, pb.y_lo, pb.y_hi, pb.u_min,
                              pb.u_max, None, pb.gamma, model)
            rhs = self._rhs(st, N)
            return (rhs if self.form == "sparse" else self._free_response(st, rhs)).ravel()

        base = f(np.zeros(K))
        M = np.empty((N * ny, K))
        unit = np.zeros(K)
        for k in range(K):
            unit[k] = 1.0
            M[:, k] = f(unit) - base
            unit[k] = 0.0
        M[np.abs(M) < 1e-300] = 0.0
        # dense for small maps (scipy's per-call overhead dominates there), CSR for large sparse ones
        op: object = sp.csr_matrix(M) if M.size > 20000 and np.count_nonzero(M) < 0.3 * M.size else M
        self._maps = {id(model): (model, op, base)}  # keep only the current model
        return op, base

    def vectors(self, data: StepData | ResolvedStep) -> StepVectors:
        """``q``, ``lower``, ``upper`` and the objective offset for one step."""
        st = self.resolve(data)
        pb, lay, rows = self.problem, self.layout, self._rows
        N, ny = pb.horizon, pb.ny
        Rm = pb.R
        u_prev = st.u_past[-1]
        if isinstance(st.model, Prediction):
            if self.form != "condensed":
                raise ProblemError("model: a Prediction (Y = G U + ψ) needs the condensed form; build with form='condensed'")
            lin = st.model.psi.ravel()
        elif self._map_worthwhile(st.model):
            op, base = self._history_map(st.model)
            theta = np.concatenate((st.y_past.ravel(), st.u_past.ravel(), st.d_past.ravel(), st.d.ravel()))
            lin = op @ theta + base  # rhs (sparse form) or ψ (condensed), flattened (N·ny,)
        else:  # a model seen once (an SQP linearisation): the direct formulas, no map to build
            rhs = self._rhs(st, N)
            lin = (rhs if self.form == "sparse" else self._free_response(st, rhs)).ravel()
        q = np.empty(lay.n)
        cu = st.c_u.ravel().copy()
        if self._has_R:
            Ru = Rm @ u_prev
            cu[: pb.nu] -= 2.0 * Ru
            offset = float(u_prev @ Ru)
        else:
            offset = 0.0
        cy = st.c_y.ravel()
        if pb.Q is not None:
            ref = st.y_ref
            Qr = np.einsum("tab,tb->ta", pb.Q, ref)  # type: ignore[arg-type]
            cy = cy - 2.0 * Qr.ravel()
            offset += float(ref.ravel() @ Qr.ravel())  # type: ignore[union-attr]
        q[self._s_flat] = st.gamma.ravel()
        lower = self._lower0.copy()
        upper = self._upper0.copy()
        psi = None
        if self.form == "sparse":
            q[self._u_flat] = cu
            q[self._y_flat] = cy
            lower[rows["dynamics"]] = lin
            upper[rows["dynamics"]] = lin
            shift = None
        else:
            psi = lin.reshape(N, ny)
            Phi = self._prediction_matrix(st.model)
            gy = cy
            if pb.Q is not None:
                Qp = np.einsum("tab,tb->ta", pb.Q, psi).ravel()
                gy = cy + 2.0 * Qp
                offset += float(psi.ravel() @ Qp) - 2.0 * float(psi.ravel() @ Qr.ravel())
            offset += float(st.c_y.ravel() @ lin)
            q[self._u_flat] = cu + Phi.T @ gy
            shift = lin
        sel = self._sel
        lower[rows["input_box"]] = st.u_min.ravel()[sel["input_box"]]
        upper[rows["input_box"]] = st.u_max.ravel()[sel["input_box"]]
        if pb.du_min is not None:
            r0 = self._rate_first
            lower[rows["input_rate"]] = self._du_lo
            upper[rows["input_rate"]] = self._du_hi
            lower[r0[0]] += u_prev[r0[1]]
            upper[r0[0]] += u_prev[r0[1]]
        if pb.y_min is not None:
            if shift is None:
                lower[rows["output_hard"]] = self._yh_lo
                upper[rows["output_hard"]] = self._yh_hi
            else:
                lower[rows["output_hard"]] = self._yh_lo - shift[sel["output_hard"]]
                upper[rows["output_hard"]] = self._yh_hi - shift[sel["output_hard"]]
        lo_v = st.y_lo.ravel()[sel["soft_lower"]]
        hi_v = st.y_hi.ravel()[sel["soft_upper"]]
        if shift is not None:
            lo_v = lo_v - shift[self._soft_lin["soft_lower"]]
            hi_v = hi_v - shift[self._soft_lin["soft_upper"]]
        lower[rows["soft_lower"]] = lo_v
        upper[rows["soft_upper"]] = hi_v
        return StepVectors(q, lower, upper, offset, psi)

    # --- fast per-step path ---------------------------------------------------------------
    _THETA = ("y_past", "u_past", "d_past", "d_forecast", "c_u", "c_y", "y_lo", "y_hi", "u_min", "u_max", "gamma", "y_ref")

    def _prepare_fast(self) -> None:
        """Sparse form: ``[q; lower; upper] = M θ + base`` for the model-independent part, where
        ``θ`` stacks every per-step array; the dynamics rows add ``K θ_hist`` (model-dependent).

        The same ``θ`` is validated in a few vectorised checks; anything unusual falls back to
        :meth:`ResolvedStep.from_data`, which raises the precise error.
        """
        pb, lay, rows = self.problem, self.layout, self._rows
        m = pb.model
        N, nu, ny, ns = pb.horizon, pb.nu, pb.ny, pb.ns
        nup = max(m.q - 1, 1)
        shapes = {"y_past": (m.p, ny), "u_past": (nup, nu), "d_past": (m.r - 1, m.nd), "d_forecast": (N, m.nd),
                  "c_u": (N, nu), "c_y": (N, ny), "y_lo": (N, ns), "y_hi": (N, ns), "u_min": (N, nu), "u_max": (N, nu),
                  "gamma": (N, ns), "y_ref": (N, ny)}
        if pb.Q is None:
            del shapes["y_ref"]
        off: dict[str, int] = {}
        o = 0
        for k, s in shapes.items():
            off[k] = o
            o += s[0] * s[1]
        self._theta_shapes, self._theta_off, self._theta_len = shapes, off, o
        if self.form == "sparse":
            n, mm = lay.n, lay.m
            R_: list[np.ndarray] = []
            C_: list[np.ndarray] = []
            V_: list[np.ndarray] = []

            def add(r, c, v) -> None:  # type: ignore[no-untyped-def]
                r, c = np.asarray(r).ravel(), np.asarray(c).ravel()
                R_.append(r)
                C_.append(c)
                v = np.asarray(v, np.float64)
                V_.append(np.broadcast_to(v.ravel() if v.ndim else v, r.shape))

            ar = lambda k, size: off[k] + np.arange(size)  # noqa: E731
            add(self._u_flat, ar("c_u", N * nu), 1.0)
            if self._has_R:
                ii, jj = np.meshgrid(np.arange(nu), np.arange(nu), indexing="ij")
                add(lay.u_idx[0][ii], off["u_past"] + (nup - 1) * nu + jj, -2.0 * pb.R)
            add(self._y_flat, ar("c_y", N * ny), 1.0)
            if pb.Q is not None:
                t, a, b = np.meshgrid(np.arange(N), np.arange(ny), np.arange(ny), indexing="ij")
                add(lay.y_idx[t, a], off["y_ref"] + t * ny + b, -2.0 * pb.Q)  # type: ignore[index]
            add(self._s_flat, ar("gamma", N * ns), 1.0)
            sel = self._sel
            add(n + rows["input_box"], off["u_min"] + sel["input_box"], 1.0)
            add(n + mm + rows["input_box"], off["u_max"] + sel["input_box"], 1.0)
            add(n + rows["soft_lower"], off["y_lo"] + sel["soft_lower"], 1.0)
            add(n + mm + rows["soft_upper"], off["y_hi"] + sel["soft_upper"], 1.0)
            base = np.concatenate((np.zeros(n), self._lower0, self._upper0))
            for r in (n + rows["input_box"], n + mm + rows["input_box"], n + rows["soft_lower"], n + mm + rows["soft_upper"]):
                base[r] = 0.0  # these entries come from θ (±inf where a side is absent)
            if pb.du_min is not None:
                r0, i0 = self._rate_first
                base[n + rows["input_rate"]] = self._du_lo
                base[n + mm + rows["input_rate"]] = self._du_hi
                add(n + r0, off["u_past"] + (nup - 1) * nu + i0, 1.0)
                add(n + mm + r0, off["u_past"] + (nup - 1) * nu + i0, 1.0)
            if pb.y_min is not None:
                base[n + rows["output_hard"]] = self._yh_lo
                base[n + mm + rows["output_hard"]] = self._yh_hi
            r, c, v = np.concatenate(R_), np.concatenate(C_), np.concatenate(V_)
            M0 = sp.coo_matrix((v, (r, c)), shape=(n + 2 * mm, o)).tocsr()
            M0.sum_duplicates()
            coo = M0.tocoo()
            # M θ as a gather-scale-scatter (np.bincount): cheaper than a sparse mat-vec call here
            self._M0_dst, self._M0_src, self._M0_val = coo.row.astype(np.int64), coo.col.astype(np.int64), coo.data
            self._M0_len = n + 2 * mm
            self._base0 = base
            dyn = rows["dynamics"]
            self._dyn_l, self._dyn_u = n + dyn, n + mm + dyn
        self._hist_len = off["c_u"]  # θ[:hist_len] = [y_past, u_past, d_past, d]
        # entries of θ at bounds the problem declares absent (±inf): fixed, checked for equality
        absent = np.zeros(o, bool)
        theta0 = np.zeros(o)
        defaults = {k: getattr(pb, k) for k in ("c_u", "c_y", "y_lo", "y_hi", "u_min", "u_max", "gamma")}
        for k, v in defaults.items():
            theta0[off[k]:off[k] + v.size] = v.ravel()
        for k in ("u_min", "u_max", "y_lo", "y_hi"):
            absent[off[k] + np.flatnonzero(~pb._finite[k].ravel())] = True  # noqa: SLF001
        self._theta0, self._theta_absent = theta0, absent
        self._psi_shape = (N, ny)
        self._theta_names = tuple(shapes)
        self._theta_get = operator.attrgetter(*self._theta_names)
        self._plans: dict[tuple[bool, ...], _FastPlan | None] = {}
        self._fmap: tuple[sp.csr_matrix, NDArray[np.float64]] | None = None
        self._fast = self.form == "sparse"
        if self.form == "condensed" and o <= 3000:
            self._probe_condensed()

    def _probe_condensed(self) -> None:
        """Condensed form: ``[q; lower; upper]`` is affine in θ too (ψ is linear in the history);
        probe :meth:`vectors` once per θ entry to get the map (small problems only)."""
        pb, lay = self.problem, self.layout
        n, mm, o = lay.n, lay.m, self._theta_len
        theta0 = np.where(self._theta_absent, self._theta0, 0.0)

        def f(theta: NDArray[np.float64]) -> NDArray[np.float64]:
            parts, k = {}, 0
            for name, shape in self._theta_shapes.items():
                size = shape[0] * shape[1]
                parts[name] = theta[k:k + size].reshape(shape)
                k += size
            st = ResolvedStep(parts["y_past"], parts["u_past"], parts["d_past"], parts["d_forecast"], parts["c_u"],
                              parts["c_y"], parts["y_lo"], parts["y_hi"], parts["u_min"], parts["u_max"],
                              parts.get("y_ref"), parts["gamma"], pb.model)
            v = self.vectors(st)
            return np.concatenate((v.q, v.lower, v.upper))

        base = f(theta0)
        inf = ~np.isfinite(base)
        M = np.empty((n + 2 * mm, o))
        for k in range(o):
            e = theta0.copy()
            e[k] += 1.0
            with np.errstate(invalid="ignore"):  # ±inf sides: inf - inf, masked next
                col = f(e) - base
            col[inf] = 0.0
            M[:, k] = col
        M[:, self._theta_absent] = 0.0
        self._Mc, self._Mc_base = (sp.csr_matrix(M) if M.size > 200000 else M), base
        self._fast = True

    def _full_map(self) -> tuple[sp.csr_matrix, NDArray[np.float64]]:
        """The whole per-step map of the problem's own model as ``F θ + c``.

        Output rows: ``[q; lower; upper]`` and, in the condensed form, ``ψ`` after them. Columns
        of absent bounds are zero; the ±inf they stand for is in ``c``.
        """
        if self._fmap is not None:
            return self._fmap
        pb, lay = self.problem, self.layout
        n, mm, o, h = lay.n, lay.m, self._theta_len, self._hist_len
        op, kb = self._history_map(pb.model)
        K = sp.coo_matrix(op)
        absent = self._theta_absent
        if self.form == "sparse":
            keep = ~absent[self._M0_src]
            c = self._base0.copy()
            gone = ~keep
            c[self._M0_dst[gone]] = self._M0_val[gone] * self._theta0[self._M0_src[gone]]
            c[self._dyn_l] = kb
            c[self._dyn_u] = kb
            r = np.concatenate((self._M0_dst[keep], self._dyn_l[K.row], self._dyn_u[K.row]))
            cc = np.concatenate((self._M0_src[keep], K.col, K.col))
            v = np.concatenate((self._M0_val[keep], K.data, K.data))
            F = sp.coo_matrix((v, (r, cc)), shape=(n + 2 * mm, o)).tocsr()
        else:
            F = sp.vstack((sp.csr_matrix(self._Mc), sp.hstack((K.tocsr(), sp.csr_matrix((K.shape[0], o - h)))))).tocsr()
            c = np.concatenate((self._Mc_base, kb))
        F.sum_duplicates()
        F.eliminate_zeros()
        self._fmap = (F, c)
        return self._fmap

    def _plan(self, given: tuple[bool, ...]) -> _FastPlan | None:
        """Compile the fast path for one combination of provided step-data fields."""
        plan = self._plans.get(given, False)
        if plan is not False:
            return plan  # type: ignore[return-value]
        plan = None
        pb, lay = self.problem, self.layout
        shapes, off = self._theta_shapes, self._theta_off
        sizes = {k: s[0] * s[1] for k, s in shapes.items()}
        ok = all(g or k not in ("y_past", "u_past", "d_forecast", "y_ref") or sizes[k] == 0 for k, g in zip(self._theta_names, given))
        if ok and self._fast:
            F, c = self._full_map()
            cols = np.concatenate([off[k] + np.arange(sizes[k]) for k, g in zip(self._theta_names, given) if g] or [np.zeros(0, np.int64)])
            pos = np.full(self._theta_len, -1)
            pos[cols] = np.arange(cols.size)  # position in the compact θ of each full-θ entry (-1: default)
            dflt = np.ones(self._theta_len, bool)
            dflt[cols] = False
            theta0 = np.where(self._theta_absent, 0.0, self._theta0)  # absent bounds: already in c
            c = c + F[:, np.flatnonzero(dflt)] @ theta0[dflt]
            Fg = F[:, cols]
            # checks as extra rows: hi - lo ≥ 0 on bounds both finite (when either is provided), γ ≥ 0
            rows, ccols, vals, const = [], [], [], []
            n_chk = 0

            def check_rows(terms: list[tuple[float, NDArray[np.int64]]]) -> None:
                # one row per entry: Σ sign·θ[idx]; a default (not provided) entry is a constant
                nonlocal n_chk
                k = terms[0][1].size
                cst = np.zeros(k)
                for sign, idx in terms:
                    p = pos[idx]
                    rows.append(n_chk + np.arange(k))
                    ccols.append(p)
                    vals.append(np.full(k, sign))
                    cst += np.where(p < 0, sign * theta0[idx], 0.0)
                const.append(cst)
                n_chk += k

            fin = pb._finite  # noqa: SLF001
            named = dict(zip(self._theta_names, given))
            for lo, hi in (("u_min", "u_max"), ("y_lo", "y_hi")):
                both = np.flatnonzero(fin[lo].ravel() & fin[hi].ravel())
                if (named[lo] or named[hi]) and both.size:
                    check_rows([(1.0, off[hi] + both), (-1.0, off[lo] + both)])
            if named["gamma"] and sizes["gamma"]:
                check_rows([(1.0, off["gamma"] + np.arange(sizes["gamma"]))])
            if n_chk:
                r, cc, v = np.concatenate(rows), np.concatenate(ccols), np.concatenate(vals)
                use = cc >= 0  # a default side is a constant
                chk = sp.csr_matrix((v[use], (r[use], cc[use])), shape=(n_chk, cols.size))
                c_chk = np.concatenate(const)
            else:
                chk, c_chk = sp.csr_matrix((0, cols.size)), np.zeros(0)
            u_prev = self._compact_slice(pos, off["u_past"] + (shapes["u_past"][0] - 1) * pb.nu, pb.nu)
            n_ru = pb.nu if self._has_R else 0  # rows R·u[-1], for the offset u[-1]ᵀ R u[-1]
            Ru = sp.csr_matrix((cols.size, 0)).T if not n_ru else sp.hstack((
                sp.csr_matrix((n_ru, u_prev.start)), sp.csr_matrix(pb.R), sp.csr_matrix((n_ru, cols.size - u_prev.stop))))
            n_lin = 0
            if self.form == "condensed" and not named["c_y"]:
                # the offset's c_yᵀψ with the problem's c_y is linear in θ: one more row
                psi_rows = slice(lay.n + 2 * lay.m, F.shape[0])
                cy = pb.c_y.ravel()
                lin_row = sp.csr_matrix(cy @ Fg[psi_rows].toarray())
                c_lin = np.array([cy @ c[psi_rows]])
                n_lin = 1
            else:
                lin_row, c_lin = sp.csr_matrix((0, cols.size)), np.zeros(0)
            Fg = sp.vstack((Fg, lin_row, Ru, chk)).tocsr()
            # the constant as a last column, multiplied by a 1 appended to θ
            Fg = sp.hstack((Fg, sp.csr_matrix(np.concatenate((c, c_lin, np.zeros(n_ru), c_chk))[:, None]))).tocsr()
            absent_g = pos[np.flatnonzero(self._theta_absent & ~dflt)]
            finite_g = np.flatnonzero(~np.isin(np.arange(cols.size + 1), absent_g))
            if absent_g.size:  # the product takes the finite entries only (0·inf is NaN)
                Fg = Fg[:, finite_g]
            dense = Fg.shape[0] * Fg.shape[1] <= 40000
            plan = _FastPlan(
                fields=tuple((i, shapes[k]) for i, (k, g) in enumerate(zip(self._theta_names, given)) if g),
                matrix=Fg.toarray() if dense else Fg,
                n_out=F.shape[0],
                n_lin=n_lin,
                n_ru=n_ru,
                n_check=n_chk,
                finite=finite_g if absent_g.size else None,
                absent=absent_g if absent_g.size else None,
                absent_values=self._theta0[cols[absent_g]] if absent_g.size else None,
                u_prev=u_prev,
                c_y=self._compact_slice(pos, off["c_y"], pb.horizon * pb.ny),
                y_ref=self._compact_slice(pos, off["y_ref"], pb.horizon * pb.ny) if pb.Q is not None else None,
            )
        self._plans[given] = plan
        return plan

    @staticmethod
    def _compact_slice(pos: NDArray[np.int64], start: int, size: int) -> slice | None:
        """Where a run of full-θ entries sits in the compact θ (``None`` when not provided)."""
        p = pos[start:start + size]
        if size == 0 or p[0] < 0:
            return None
        return slice(int(p[0]), int(p[0]) + size)

    def step_vectors(self, data: StepData | ResolvedStep) -> tuple[StepVectors, ARXModel]:
        """Per-step vectors and the model in effect; the fast path for plain arrays.

        Equal to :meth:`vectors` (a test checks it); invalid data raise the same errors.
        """
        if self._fast and type(data) is StepData and (data.model is None or data.model is self.problem.model):
            out = self._fast_vectors(data)
            if out is not None:
                return out, self.problem.model
        st = self.resolve(data)
        return self.vectors(st), st.model

    def _fast_vectors(self, data: StepData) -> StepVectors | None:
        """``[q; lower; upper] = F θ + c`` in one product, with the checks of θ; ``None`` when
        the data need the general path (conversions, or an error to explain)."""
        vals = self._theta_get(data)
        given = tuple([v is not None for v in vals])
        plan = self._plans.get(given, False)
        if plan is False:
            plan = self._plan(given)
        if plan is None:
            return None
        parts = []
        for i, shape in plan.fields:
            v = vals[i]
            if type(v) is not np.ndarray or v.dtype.type is not np.float64 or v.shape != shape:
                return None
            parts.append(v.ravel())
        parts.append(_ONE)
        theta = np.concatenate(parts)
        if plan.absent is None:
            tf = theta
        else:
            if not (theta[plan.absent] == plan.absent_values).all():
                return None
            tf = theta[plan.finite]
        if not math.isfinite(tf.sum()):  # a finite sum means finite entries (overflow: general path)
            return None
        out = plan.matrix @ tf
        n, mm, no = self.layout.n, self.layout.m, plan.n_out
        nl = no + plan.n_lin
        nc = nl + plan.n_ru
        if plan.n_check and out[nc:].min() < 0.0:
            return None
        offset = float(out[no]) if plan.n_lin else 0.0
        if plan.n_ru:
            offset += float(out[nl:nc] @ theta[plan.u_prev])
        psi = None
        if plan.y_ref is not None or self.form == "condensed":
            pb = self.problem
            if self.form == "sparse":
                ref = theta[plan.y_ref].reshape(pb.horizon, pb.ny)
                offset += float(np.einsum("ta,tab,tb->", ref, pb.Q, ref))
            else:
                lin = out[n + 2 * mm:no]
                if plan.c_y is not None:
                    offset += float(theta[plan.c_y] @ lin)
                if plan.y_ref is not None:
                    dev = (lin - theta[plan.y_ref]).reshape(pb.horizon, pb.ny)
                    offset += float(np.einsum("ta,tab,tb->", dev, pb.Q, dev))
                psi = lin.reshape(self._psi_shape)
        return StepVectors(out[:n], out[n:n + mm], out[n + mm:n + 2 * mm], offset, psi)

    def _prepare_vectors(self) -> None:
        """Constant parts of the vectors and flat index maps (called once)."""
        pb, lay, rows = self.problem, self.layout, self._rows
        ny = pb.ny
        self._maps: dict[int, tuple[ARXModel, object, NDArray[np.float64]]] = {}
        self._has_R = bool(np.any(pb.R))
        self._s_flat = lay.s_idx.ravel()
        self._y_flat = lay.y_idx.ravel() if lay.y_idx is not None else None
        self._sel = {f: np.flatnonzero(self._mask[f]) for f in _FAMILIES}
        lower0 = np.full(lay.m, -np.inf)
        upper0 = np.full(lay.m, np.inf)
        lower0[rows["slack"]] = 0.0
        self._lower0, self._upper0 = lower0, upper0
        if pb.du_min is not None:
            sel = self._sel["input_rate"]
            self._du_lo = pb.du_min.ravel()[sel]
            self._du_hi = pb.du_max.ravel()[sel]
            t = sel // pb.nu
            first = np.flatnonzero(t == 0)
            self._rate_first = (rows["input_rate"][first], sel[first] % pb.nu)
        if pb.y_min is not None:
            sel = self._sel["output_hard"]
            self._yh_lo = pb.y_min.ravel()[sel]
            self._yh_hi = pb.y_max.ravel()[sel]
        soft = np.asarray(pb.soft_outputs, np.int64)
        self._soft_lin = {}
        for fam in ("soft_lower", "soft_upper"):
            t, k = np.nonzero(self._mask[fam])
            self._soft_lin[fam] = t * ny + soft[k]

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


def prediction_matrix(model: ARXModel, horizon: int) -> NDArray[np.float64]:
    """``Φ = ∂Y/∂U`` of an ARX model over ``horizon`` steps, ``(N·ny, N·nu)``, causal.

    Examples
    --------
    >>> from qpmpc import ARXModel
    >>> prediction_matrix(ARXModel(A=[[[0.5]]], B=[[[1.0]]], C=[[[0.0]]]), 2).tolist()
    [[1.0, 0.0], [0.5, 1.0]]
    """
    N, nu, ny = horizon, model.nu, model.ny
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
