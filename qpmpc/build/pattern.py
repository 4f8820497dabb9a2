"""The fixed sparsity patterns of ``A`` and ``P`` and their values for a given model.

``A`` is assembled once as COO entries, each taking its value from a *source vector*
``V(model)`` (:func:`A_source`): ``[1, -1, -A(N,p,ny,ny), -B(N,q,ny,nu)]`` in the sparse form,
``[1, -1, Φ]`` in the condensed form. A new model of the same shape then changes only the values,
gathered from its source vector in CSC order. ``P`` (upper triangle) keeps its zeros so that its
pattern does not change with the model either.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from qpmpc.arx import ARXModel
from qpmpc.build.layout import Layout
from qpmpc.errors import ProblemError
from qpmpc.prediction import Prediction
from qpmpc.problem import MPCProblem

__all__ = ["APattern", "A_source", "P_upper", "prediction_matrix"]

_ONE, _MINUS = 0, 1  # positions of the constants 1 and -1 in the source vector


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


def _coeff_masks(problem: MPCProblem) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Which ARX coefficients get an entry: all (dense coefficients) or the structural non-zeros."""
    m = problem.model
    if problem.dense_coefficients:
        return np.ones(m.A.shape[-3:], bool), np.ones(m.B.shape[-3:], bool)
    A = np.abs(m.A).max(axis=0) if m.time_varying else np.abs(m.A)
    B = np.abs(m.B).max(axis=0) if m.time_varying else np.abs(m.B)
    return A != 0, B != 0


@dataclass(frozen=True, eq=False)
class APattern:
    """The pattern of ``A`` (CSC, ``data`` meaningless) and, per stored entry, its source index.

    Attributes
    ----------
    pattern : scipy.sparse.csc_matrix
        Sorted CSC structure of ``A``.
    source : ndarray of int
        ``A.data = V(model)[source]`` for the source vector ``V`` of :func:`A_source`.
    """

    pattern: sp.csc_matrix
    source: NDArray[np.int64]

    @classmethod
    def of(cls, problem: MPCProblem, layout: Layout, masks: Mapping[str, NDArray[np.bool_]]) -> APattern:
        """Assemble the pattern of a problem's constraints (called once per builder)."""
        entries = _Entries()
        if layout.form == "sparse":
            _dynamics_entries(entries, problem, layout)
        _bound_entries(entries, problem, layout, masks)
        Rr, Cc, Ss = (np.concatenate(x) for x in (entries.rows, entries.cols, entries.src))
        order = np.arange(Rr.size) + 1.0
        A = sp.coo_matrix((order, (Rr, Cc)), shape=(layout.m, layout.n)).tocsc()
        A.sort_indices()
        if A.nnz != Rr.size:
            raise ProblemError("internal: duplicate entries in the constraint pattern")  # pragma: no cover
        return cls(A, Ss[A.data.astype(np.int64) - 1])


class _Entries:
    """COO entries of ``A`` being collected: rows, columns and source indices."""

    def __init__(self) -> None:
        self.rows: list[NDArray[np.int64]] = []
        self.cols: list[NDArray[np.int64]] = []
        self.src: list[NDArray[np.int64]] = []

    def add(self, rows: NDArray[np.int64], cols: NDArray[np.int64], src: NDArray[np.int64] | int) -> None:
        rows, cols = np.asarray(rows, np.int64).ravel(), np.asarray(cols, np.int64).ravel()
        self.rows.append(rows)
        self.cols.append(cols)
        self.src.append(np.broadcast_to(np.asarray(src, np.int64), rows.shape).ravel())


def _dynamics_entries(e: _Entries, pb: MPCProblem, lay: Layout) -> None:
    """Sparse form: ``y[t+1] - Σ A_i y[t-i] - Σ B_j u[t-j] = rhs[t]``, one row per output."""
    N, nu, ny = pb.horizon, pb.nu, pb.ny
    p, q = pb.model.p, pb.model.q
    offA = 2
    offB = offA + N * p * ny * ny
    y_idx = lay.y_idx
    assert y_idx is not None  # the sparse form has output columns
    Am, Bm = _coeff_masks(pb)
    dyn = lay.rows["dynamics"].reshape(N, ny)
    e.add(dyn, y_idx, _ONE)
    for t in range(N):
        for i in range(p):
            if t - i >= 1:
                a, b = np.nonzero(Am[i])
                e.add(dyn[t, a], y_idx[t - i - 1, b], offA + ((t * p + i) * ny + a) * ny + b)
        for j in range(q):
            if t - j >= 0:
                a, b = np.nonzero(Bm[j])
                e.add(dyn[t, a], lay.u_idx[t - j, b], offB + ((t * q + j) * ny + a) * nu + b)


def _bound_entries(e: _Entries, pb: MPCProblem, lay: Layout, masks: Mapping[str, NDArray[np.bool_]]) -> None:
    """Input box and rate, hard output bounds, the two soft sides and the slack rows."""
    N, nu, ny = pb.horizon, pb.nu, pb.ny
    rows = lay.rows
    u_flat = lay.u_idx.ravel()

    def output_entries(rr: NDArray[np.int64], t: NDArray[np.int64], j: NDArray[np.int64]) -> None:
        """Coefficients of y[t+1, j] in rows: a column (sparse) or a causal row of Φ (condensed)."""
        if lay.y_idx is not None:
            e.add(rr, lay.y_idx[t, j], _ONE)
            return
        for row, tt, jj in zip(rr, t, j):
            k = np.arange((tt + 1) * nu)  # inputs u_0..u_t
            e.add(np.full(k.shape, row), u_flat[k], 2 + (tt * ny + jj) * (N * nu) + k)

    t, i = np.nonzero(masks["input_box"])
    e.add(rows["input_box"], lay.u_idx[t, i], _ONE)
    t, i = np.nonzero(masks["input_rate"])
    e.add(rows["input_rate"], lay.u_idx[t, i], _ONE)
    later = t >= 1
    e.add(rows["input_rate"][later], lay.u_idx[t[later] - 1, i[later]], _MINUS)
    t, j = np.nonzero(masks["output_hard"])
    output_entries(rows["output_hard"], t, j)
    soft = np.asarray(pb.soft_outputs, np.int64)
    for fam, sign in (("soft_lower", _ONE), ("soft_upper", _MINUS)):
        t, k = np.nonzero(masks[fam])
        output_entries(rows[fam], t, soft[k])
        e.add(rows[fam], lay.s_idx[t, k], sign)
    t, k = np.nonzero(masks["slack"])
    e.add(rows["slack"], lay.s_idx[t, k], _ONE)


def A_source(pb: MPCProblem, form: str, model: ARXModel | Prediction,
             phi: Callable[[ARXModel | Prediction], NDArray[np.float64]]) -> NDArray[np.float64]:
    """Return the source vector ``V(model)`` whose entries :class:`APattern` gathers into ``A.data``.

    ``phi`` gives ``Φ`` of a model (cached by the caller for its own model).
    """
    if form == "sparse":
        if isinstance(model, Prediction):
            raise ProblemError("model: a Prediction (Y = G U + ψ) needs the condensed form; "
                               "build with form='condensed'")
        ltv = model.as_ltv(pb.horizon)
        return np.concatenate(([1.0, -1.0], -ltv.A.ravel(), -ltv.B.ravel()))
    return np.concatenate(([1.0, -1.0], phi(model).ravel()))


def P_upper(pb: MPCProblem, lay: Layout, phi: NDArray[np.float64] | None) -> sp.csc_matrix:
    """Upper triangle of P = move block + tracking + slack curvature, as CSC (zeros kept).

    ``phi`` is ``Φ`` of the model (used in the condensed form with tracking only).
    """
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
        if lay.y_idx is not None:
            for t in range(N):
                add(lay.y_idx[t], lay.y_idx[t], 2.0 * pb.Q[t])
        else:
            assert phi is not None  # the condensed form with tracking needs Φ
            Phi = phi.reshape(N, pb.ny, -1)
            H = 2.0 * np.einsum("tai,tab,tbj->ij", Phi, pb.Q, Phi)
            u_flat = lay.u_idx.ravel()
            add(u_flat, u_flat, H)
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
