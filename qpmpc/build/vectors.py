"""The per-step vectors ``q``, ``lower``, ``upper`` and the objective offset, by the direct formulas.

This is the definition every faster path is tested against. The part that depends on the lag
history and the disturbance forecast (``lin``: the dynamics right-hand side in the sparse form,
the free response ``ψ`` in the condensed form) is linear in those data for a fixed model;
:class:`HistoryMap` caches that linear map for a model used twice in a row.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from qpmpc.arx import ARXModel
from qpmpc.build.layout import FAMILIES, Form, Layout
from qpmpc.errors import ProblemError
from qpmpc.prediction import Prediction
from qpmpc.problem import MPCProblem, ResolvedStep

__all__ = ["HistoryMap", "StepVectors", "VectorFormulas", "dynamics_rhs", "free_response"]


@dataclass(frozen=True, eq=False)
class StepVectors:
    """The per-step values written into a set-up solver."""

    q: NDArray[np.float64]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    offset: float
    psi: NDArray[np.float64] | None = field(default=None, repr=False)  # (N, ny) free response, condensed form


def _arx(step: ResolvedStep) -> ARXModel:
    """Return the step's model, which must be an ARX model (a Prediction has no dynamics rows)."""
    m = step.model
    if isinstance(m, Prediction):
        raise ProblemError("model: a Prediction (Y = G U + ψ) has no ARX dynamics; "
                           "it gives the free response ψ itself (condensed form)")
    return m


def dynamics_rhs(step: ResolvedStep, N: int) -> NDArray[np.float64]:
    """Known part of each dynamics row: offset, history terms and disturbances, ``(N, ny)``."""
    m = _arx(step)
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


def free_response(step: ResolvedStep, rhs: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the outputs under zero inputs, ``ψ`` ``(N, ny)``, from the dynamics right-hand side."""
    m = _arx(step)
    N = rhs.shape[0]
    psi = rhs.copy()
    for t in range(N):
        A = m.A[t] if m.time_varying else m.A
        for i in range(m.p):
            if t - i >= 1:
                psi[t] += A[i] @ psi[t - i - 1]
    return psi


def direct_lin(form: Form, step: ResolvedStep, N: int) -> NDArray[np.float64]:
    """``lin`` of one step by the direct formulas, flattened ``(N·ny,)``."""
    rhs = dynamics_rhs(step, N)
    return (rhs if form == "sparse" else free_response(step, rhs)).ravel()


class HistoryMap:
    """The linear map ``θ = [y_past, u_past, d_past, d] ↦ lin`` of one model, built on demand.

    Built from unit vectors through :func:`direct_lin` (affine for a fixed model), so that the
    per-step work is one mat-vec. It keeps the map of one model only, and builds it only for a
    model used a second time in a row (receding horizon); a new model at every call (SQP) takes
    the direct formulas instead of probes.
    """

    def __init__(self, problem: MPCProblem, form: Form) -> None:
        self.problem, self.form = problem, form
        self.maps: dict[int, tuple[ARXModel, NDArray[np.float64] | sp.csr_matrix, NDArray[np.float64]]] = {}
        self._last_model: ARXModel | None = None

    def worthwhile(self, model: ARXModel) -> bool:
        """Return True when ``model`` has its map already or was used by the previous call too."""
        cached = self.maps.get(id(model))
        if cached is not None and cached[0] is model:
            return True
        last = self._last_model
        self._last_model = model
        return last is model

    def get(self, model: ARXModel) -> tuple[NDArray[np.float64] | sp.csr_matrix, NDArray[np.float64]]:
        """``(K, base)`` with ``lin = K θ + base`` (``K`` dense, or CSR when large and sparse)."""
        cached = self.maps.get(id(model))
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
            return direct_lin(self.form, st, N)

        base = f(np.zeros(K))
        M = np.empty((N * ny, K))
        unit = np.zeros(K)
        for k in range(K):
            unit[k] = 1.0
            M[:, k] = f(unit) - base
            unit[k] = 0.0
        M[np.abs(M) < 1e-300] = 0.0
        # dense for small maps (scipy's per-call overhead dominates there), CSR for large sparse ones
        sparse = M.size > 20000 and np.count_nonzero(M) < 0.3 * M.size
        op: NDArray[np.float64] | sp.csr_matrix = sp.csr_matrix(M) if sparse else M
        self.maps = {id(model): (model, op, base)}  # keep only the current model
        return op, base

    def lin(self, step: ResolvedStep) -> NDArray[np.float64]:
        """``lin`` of one step: through the map when worthwhile, else by the direct formulas."""
        model = _arx(step)
        if not self.worthwhile(model):
            return direct_lin(self.form, step, self.problem.horizon)
        op, base = self.get(model)
        theta = np.concatenate((step.y_past.ravel(), step.u_past.ravel(), step.d_past.ravel(), step.d.ravel()))
        return op @ theta + base


class VectorFormulas:
    """The constant parts of the vectors and the formulas for one step (see the module doc).

    Parameters
    ----------
    problem : MPCProblem
    layout : Layout
    masks : Mapping[str, ndarray]
        The rows that exist (:func:`~qpmpc.build.layout.row_masks`).
    phi : callable
        ``Φ`` of a model (condensed form).
    """

    def __init__(self, problem: MPCProblem, layout: Layout, masks: Mapping[str, NDArray[np.bool_]],
                 phi: Callable[[ARXModel | Prediction], NDArray[np.float64]]) -> None:
        pb, lay, rows = problem, layout, layout.rows
        self.problem, self.layout, self.form, self._phi = pb, lay, lay.form, phi
        self.history = HistoryMap(pb, lay.form)
        self.has_R = bool(np.any(pb.R))
        self.u_flat = lay.u_idx.ravel()
        self.s_flat = lay.s_idx.ravel()
        self.y_flat = lay.y_idx.ravel() if lay.y_idx is not None else None
        self.sel = {f: np.flatnonzero(masks[f]) for f in FAMILIES}
        self.lower0 = np.full(lay.m, -np.inf)
        self.upper0 = np.full(lay.m, np.inf)
        self.lower0[rows["slack"]] = 0.0
        if pb.du_min is not None:
            sel = self.sel["input_rate"]
            self.du_lo = pb.du_min.ravel()[sel]
            self.du_hi = pb.du_max.ravel()[sel]  # type: ignore[union-attr]
            first = np.flatnonzero(sel // pb.nu == 0)
            self.rate_first = (rows["input_rate"][first], sel[first] % pb.nu)
        if pb.y_min is not None:
            sel = self.sel["output_hard"]
            self.yh_lo = pb.y_min.ravel()[sel]
            self.yh_hi = pb.y_max.ravel()[sel]  # type: ignore[union-attr]
        soft = np.asarray(pb.soft_outputs, np.int64)
        self.soft_lin = {}
        for fam in ("soft_lower", "soft_upper"):
            t, k = np.nonzero(masks[fam])
            self.soft_lin[fam] = t * pb.ny + soft[k]

    def lin(self, st: ResolvedStep) -> NDArray[np.float64]:
        """Return the history-dependent part, flattened ``(N·ny,)``: dynamics rhs (sparse) or ``ψ`` (condensed)."""
        if isinstance(st.model, Prediction):
            if self.form != "condensed":
                raise ProblemError("model: a Prediction (Y = G U + ψ) needs the condensed form; "
                                   "build with form='condensed'")
            return st.model.psi.ravel()
        return self.history.lin(st)

    def vectors(self, st: ResolvedStep) -> StepVectors:
        """``q``, ``lower``, ``upper`` and the objective offset for one validated step."""
        lin = self.lin(st)
        q, offset, psi = self._objective(st, lin)
        lower, upper = self._bounds(st, None if self.form == "sparse" else lin)
        if self.form == "sparse":
            dyn = self.layout.rows["dynamics"]
            lower[dyn] = lin
            upper[dyn] = lin
        return StepVectors(q, lower, upper, offset, psi)

    def _objective(self, st: ResolvedStep, lin: NDArray[np.float64]
                   ) -> tuple[NDArray[np.float64], float, NDArray[np.float64] | None]:
        """``q``, the offset and (condensed form) ``ψ``."""
        pb = self.problem
        N, ny = pb.horizon, pb.ny
        u_prev = st.u_past[-1]
        q = np.empty(self.layout.n)
        cu = st.c_u.ravel().copy()
        if self.has_R:
            Ru = pb.R @ u_prev
            cu[: pb.nu] -= 2.0 * Ru
            offset = float(u_prev @ Ru)
        else:
            offset = 0.0
        cy = st.c_y.ravel()
        Qr = None
        if pb.Q is not None:
            ref = st.y_ref
            if ref is None:  # resolve() requires y_ref with Q
                raise ProblemError("y_ref: expected an (N, ny) reference because the problem has a tracking weight Q, "
                                   "got None")
            Qr = np.einsum("tab,tb->ta", pb.Q, ref)
            cy = cy - 2.0 * Qr.ravel()
            offset += float(ref.ravel() @ Qr.ravel())
        q[self.s_flat] = st.gamma.ravel()
        if self.form == "sparse":
            q[self.u_flat] = cu
            q[self.y_flat] = cy
            return q, offset, None
        psi = lin.reshape(N, ny)
        gy = cy
        if pb.Q is not None:
            Qp = np.einsum("tab,tb->ta", pb.Q, psi).ravel()
            gy = cy + 2.0 * Qp
            offset += float(psi.ravel() @ Qp) - 2.0 * float(psi.ravel() @ Qr.ravel())  # type: ignore[union-attr]
        offset += float(st.c_y.ravel() @ lin)
        q[self.u_flat] = cu + self._phi(st.model).T @ gy
        return q, offset, psi

    def _bounds(self, st: ResolvedStep, shift: NDArray[np.float64] | None
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``lower``/``upper`` of every row but the dynamics; ``shift`` = ``ψ`` in the condensed form."""
        pb, rows, sel = self.problem, self.layout.rows, self.sel
        u_prev = st.u_past[-1]
        lower = self.lower0.copy()
        upper = self.upper0.copy()
        lower[rows["input_box"]] = st.u_min.ravel()[sel["input_box"]]
        upper[rows["input_box"]] = st.u_max.ravel()[sel["input_box"]]
        if pb.du_min is not None:
            r0 = self.rate_first
            lower[rows["input_rate"]] = self.du_lo
            upper[rows["input_rate"]] = self.du_hi
            lower[r0[0]] += u_prev[r0[1]]
            upper[r0[0]] += u_prev[r0[1]]
        if pb.y_min is not None:
            if shift is None:
                lower[rows["output_hard"]] = self.yh_lo
                upper[rows["output_hard"]] = self.yh_hi
            else:
                lower[rows["output_hard"]] = self.yh_lo - shift[sel["output_hard"]]
                upper[rows["output_hard"]] = self.yh_hi - shift[sel["output_hard"]]
        lo_v = st.y_lo.ravel()[sel["soft_lower"]]
        hi_v = st.y_hi.ravel()[sel["soft_upper"]]
        if shift is not None:
            lo_v = lo_v - shift[self.soft_lin["soft_lower"]]
            hi_v = hi_v - shift[self.soft_lin["soft_upper"]]
        lower[rows["soft_lower"]] = lo_v
        upper[rows["soft_upper"]] = hi_v
        return lower, upper
