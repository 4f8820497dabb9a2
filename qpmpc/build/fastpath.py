r"""The fast per-step path: ``[q; lower; upper] = F θ + c`` in one product.

For the problem's own model every per-step vector is affine in ``θ``, the stack of the step
data's arrays (``y_past, u_past, d_past, d_forecast, c_u, c_y, y_lo, y_hi, u_min, u_max, gamma``
and ``y_ref`` with tracking). :class:`AffineStepMap` compiles that map once per combination of
provided fields, with the checks of the data as extra rows, so that a step with plain float
arrays costs one mat-vec and a few vectorised checks. Anything unusual (lists, other dtypes,
a non-finite entry, a violated check, another model) returns ``None`` and the caller takes the
direct formulas, which also write the precise error.

Sparse form: the map is assembled from its structure plus the model's :class:`HistoryMap`.
Condensed form: it is probed through the direct formulas, one ``θ`` entry at a time (small
problems only, ``len(θ) ≤ 3000``).
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from qpmpc.build.vectors import StepVectors, VectorFormulas
from qpmpc.errors import ProblemError
from qpmpc.problem import ResolvedStep, StepData

__all__ = ["AffineStepMap"]

_ONE = np.ones(1)
# fields without a problem default (a missing one with entries: the general path names it)
_THETA_SOURCES = ("y_past", "u_past", "d_past", "d_forecast", "y_ref")
_PROBE_LIMIT = 3000  # condensed form: largest θ probed entry by entry


_NO_Q = "internal: a fast-path plan with y_ref for a problem without a tracking weight Q"


@dataclass(frozen=True, eq=False)
class _FastPlan:
    """The per-step map for one combination of provided step-data fields.

    ``θ`` stacks the provided arrays (``fields``: index in the θ names and shape) and a final 1
    (the constant column). Entries at ``absent`` must equal ``absent_values`` (±inf) and stay out
    of the product, which takes the entries at ``finite`` (all of ``θ`` when nothing is absent);
    they must be finite. ``matrix @ θ`` gives ``[q; lower; upper]`` (and ``ψ`` in the condensed
    form) in its first ``n_out`` rows, then ``n_lin`` rows of the offset's part linear in θ
    (condensed form, ``c_y`` not provided: ``c_yᵀψ``), ``R·u[-1]`` in ``n_ru`` rows, then
    ``n_check`` rows that must be ≥ 0 (``hi - lo`` of provided bounds, provided ``γ``).
    """

    fields: tuple[tuple[int, tuple[int, int]], ...]
    matrix: NDArray[np.float64] | sp.csr_matrix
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


def _compact_slice(pos: NDArray[np.int64], start: int, size: int) -> slice | None:
    """Where a run of full-θ entries sits in the compact θ (``None`` when not provided)."""
    p = pos[start:start + size]
    if size == 0 or p[0] < 0:
        return None
    return slice(int(p[0]), int(p[0]) + size)


class AffineStepMap:
    """The fast path of :meth:`QPBuilder.step_vectors <qpmpc.build.QPBuilder.step_vectors>`.

    Parameters
    ----------
    formulas : VectorFormulas
        The direct formulas of the same builder (constants, history map, probes).
    """

    def __init__(self, formulas: VectorFormulas) -> None:
        self.f = formulas
        pb, lay = formulas.problem, formulas.layout
        self.problem, self.layout, self.form = pb, lay, lay.form
        self._theta_layout()
        self._theta_defaults()
        self._plans: dict[tuple[bool, ...], _FastPlan | None] = {}
        self._fmap: tuple[sp.csr_matrix, NDArray[np.float64]] | None = None
        self.enabled = self.form == "sparse"
        if self.form == "sparse":
            self._sparse_static_map()
        elif self._theta_len <= _PROBE_LIMIT:
            self._probe_condensed()

    # --- θ ----------------------------------------------------------------------------------
    def _theta_layout(self) -> None:
        """Names, shapes and offsets of the fields stacked in θ."""
        pb = self.problem
        m = pb.model
        N, nu, ny, ns = pb.horizon, pb.nu, pb.ny, pb.ns
        self._nup = nup = max(m.q - 1, 1)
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
        self._hist_len = off["c_u"]  # θ[:hist_len] = [y_past, u_past, d_past, d]
        self._theta_names = tuple(shapes)
        self._theta_get = operator.attrgetter(*self._theta_names)

    def _theta_defaults(self) -> None:
        """Return the problem's defaults in θ, and the entries at bounds it declares absent (±inf)."""
        pb, off, o = self.problem, self._theta_off, self._theta_len
        absent = np.zeros(o, bool)
        theta0 = np.zeros(o)
        for k in ("c_u", "c_y", "y_lo", "y_hi", "u_min", "u_max", "gamma"):
            v = getattr(pb, k)
            theta0[off[k]:off[k] + v.size] = v.ravel()
        for k in ("u_min", "u_max", "y_lo", "y_hi"):
            absent[off[k] + np.flatnonzero(~pb._finite[k].ravel())] = True  # noqa: SLF001
        self._theta0, self._theta_absent = theta0, absent

    # --- the map of the problem's own model ---------------------------------------------------
    def _sparse_static_map(self) -> None:
        """Sparse form: the model-independent part ``M θ + base`` of ``[q; lower; upper]``."""
        pb, lay, f, off = self.problem, self.layout, self.f, self._theta_off
        rows, sel = lay.rows, f.sel
        N, nu, ny, ns, nup = pb.horizon, pb.nu, pb.ny, pb.ns, self._nup
        n, mm = lay.n, lay.m
        R_: list[NDArray[np.int64]] = []
        C_: list[NDArray[np.int64]] = []
        V_: list[NDArray[np.float64]] = []

        def add(r: object, c: object, v: object) -> None:
            r, c = np.asarray(r).ravel(), np.asarray(c).ravel()
            R_.append(r)
            C_.append(c)
            v = np.asarray(v, np.float64)
            V_.append(np.broadcast_to(v.ravel() if v.ndim else v, r.shape))

        def ar(k: str, size: int) -> NDArray[np.int64]:
            return off[k] + np.arange(size)

        u_last = off["u_past"] + (nup - 1) * nu
        add(f.u_flat, ar("c_u", N * nu), 1.0)
        if f.has_R:
            ii, jj = np.meshgrid(np.arange(nu), np.arange(nu), indexing="ij")
            add(lay.u_idx[0][ii], u_last + jj, -2.0 * pb.R)
        add(f.y_flat, ar("c_y", N * ny), 1.0)
        if pb.Q is not None:
            t, a, b = np.meshgrid(np.arange(N), np.arange(ny), np.arange(ny), indexing="ij")
            add(lay.y_idx[t, a], off["y_ref"] + t * ny + b, -2.0 * pb.Q)  # type: ignore[index]
        add(f.s_flat, ar("gamma", N * ns), 1.0)
        add(n + rows["input_box"], off["u_min"] + sel["input_box"], 1.0)
        add(n + mm + rows["input_box"], off["u_max"] + sel["input_box"], 1.0)
        add(n + rows["soft_lower"], off["y_lo"] + sel["soft_lower"], 1.0)
        add(n + mm + rows["soft_upper"], off["y_hi"] + sel["soft_upper"], 1.0)
        base = np.concatenate((np.zeros(n), f.lower0, f.upper0))
        for r in (n + rows["input_box"], n + mm + rows["input_box"], n + rows["soft_lower"],
                  n + mm + rows["soft_upper"]):
            base[r] = 0.0  # these entries come from θ (±inf where a side is absent)
        if pb.du_min is not None:
            r0, i0 = f.rate_first
            base[n + rows["input_rate"]] = f.du_lo
            base[n + mm + rows["input_rate"]] = f.du_hi
            add(n + r0, u_last + i0, 1.0)
            add(n + mm + r0, u_last + i0, 1.0)
        if pb.y_min is not None:
            base[n + rows["output_hard"]] = f.yh_lo
            base[n + mm + rows["output_hard"]] = f.yh_hi
        r, c, v = np.concatenate(R_), np.concatenate(C_), np.concatenate(V_)
        M0 = sp.coo_matrix((v, (r, c)), shape=(n + 2 * mm, self._theta_len)).tocsr()
        M0.sum_duplicates()
        coo = M0.tocoo()
        self._M0_dst, self._M0_src, self._M0_val = coo.row.astype(np.int64), coo.col.astype(np.int64), coo.data
        self._base0 = base
        dyn = rows["dynamics"]
        self._dyn_l, self._dyn_u = n + dyn, n + mm + dyn

    def _probe_condensed(self) -> None:
        """Probe the condensed form's map: ``[q; lower; upper]`` is affine in θ too.

        ψ is linear in the history; probe the direct formulas once per θ entry to get the map
        (small problems only).
        """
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
            v = self.f.vectors(st)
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
        self.enabled = True

    def _full_map(self) -> tuple[sp.csr_matrix, NDArray[np.float64]]:
        """Return the whole per-step map of the problem's own model as ``F θ + c``.

        Output rows: ``[q; lower; upper]`` and, in the condensed form, ``ψ`` after them. Columns
        of absent bounds are zero; the ±inf they stand for is in ``c``.
        """
        if self._fmap is not None:
            return self._fmap
        lay = self.layout
        n, mm, o, h = lay.n, lay.m, self._theta_len, self._hist_len
        op, kb = self.f.history.get(self.problem.model)
        K = sp.coo_matrix(op)
        if self.form == "sparse":
            keep = ~self._theta_absent[self._M0_src]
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

    # --- one plan per combination of provided fields ------------------------------------------
    def _plan(self, given: tuple[bool, ...]) -> _FastPlan | None:
        """Compile the fast path for one combination of provided step-data fields."""
        if given in self._plans:
            return self._plans[given]
        plan = None
        sizes = {k: s[0] * s[1] for k, s in self._theta_shapes.items()}
        ok = all(g or k not in _THETA_SOURCES or sizes[k] == 0 for k, g in zip(self._theta_names, given))
        if ok and self.enabled:
            plan = self._compile(given, sizes)
        self._plans[given] = plan
        return plan

    def _compile(self, given: tuple[bool, ...], sizes: dict[str, int]) -> _FastPlan:
        """Return the plan's matrix: the map on the provided columns, offset rows, checks, constant column."""
        pb, shapes, off = self.problem, self._theta_shapes, self._theta_off
        F, c = self._full_map()
        named = dict(zip(self._theta_names, given))
        cols = np.concatenate([off[k] + np.arange(sizes[k]) for k, g in named.items() if g] or [np.zeros(0, np.int64)])
        pos = np.full(self._theta_len, -1)
        pos[cols] = np.arange(cols.size)  # position in the compact θ of each full-θ entry (-1: default)
        dflt = np.ones(self._theta_len, bool)
        dflt[cols] = False
        theta0 = np.where(self._theta_absent, 0.0, self._theta0)  # absent bounds: already in c
        c = c + F[:, np.flatnonzero(dflt)] @ theta0[dflt]
        Fg = F[:, cols]
        chk, c_chk = self._check_rows(named, sizes, pos, theta0, cols.size)
        u_prev = _compact_slice(pos, off["u_past"] + (shapes["u_past"][0] - 1) * pb.nu, pb.nu)
        n_ru = pb.nu if self.f.has_R else 0  # rows R·u[-1], for the offset u[-1]ᵀ R u[-1]
        if n_ru and u_prev is not None:
            Ru = sp.hstack((sp.csr_matrix((n_ru, u_prev.start)), sp.csr_matrix(pb.R),
                            sp.csr_matrix((n_ru, cols.size - u_prev.stop))))
        else:
            Ru = sp.csr_matrix((cols.size, 0)).T
        n_lin = 0
        if self.form == "condensed" and not named["c_y"]:
            # the offset's c_yᵀψ with the problem's c_y is linear in θ: one more row
            psi_rows = slice(self.layout.n + 2 * self.layout.m, F.shape[0])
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
        return _FastPlan(
            fields=tuple((i, shapes[k]) for i, (k, g) in enumerate(named.items()) if g),
            matrix=Fg.toarray() if dense else Fg,
            n_out=F.shape[0],
            n_lin=n_lin,
            n_ru=n_ru,
            n_check=chk.shape[0],
            finite=finite_g if absent_g.size else None,
            absent=absent_g if absent_g.size else None,
            absent_values=self._theta0[cols[absent_g]] if absent_g.size else None,
            u_prev=u_prev,
            c_y=_compact_slice(pos, off["c_y"], pb.horizon * pb.ny),
            y_ref=_compact_slice(pos, off["y_ref"], pb.horizon * pb.ny) if pb.Q is not None else None,
        )

    def _check_rows(self, named: dict[str, bool], sizes: dict[str, int], pos: NDArray[np.int64],
                    theta0: NDArray[np.float64], width: int) -> tuple[sp.csr_matrix, NDArray[np.float64]]:
        """Return the checks as rows that must be ≥ 0.

        The rows are ``hi - lo`` on bounds both finite (when either is provided) and a provided
        ``γ``; a default (not provided) entry is a constant.
        """
        off, fin = self._theta_off, self.problem._finite  # noqa: SLF001
        rows: list[NDArray[np.int64]] = []
        ccols: list[NDArray[np.int64]] = []
        vals: list[NDArray[np.float64]] = []
        const: list[NDArray[np.float64]] = []
        n_chk = 0

        def check(terms: list[tuple[float, NDArray[np.int64]]]) -> None:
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

        for lo, hi in (("u_min", "u_max"), ("y_lo", "y_hi")):
            both = np.flatnonzero(fin[lo].ravel() & fin[hi].ravel())
            if (named[lo] or named[hi]) and both.size:
                check([(1.0, off[hi] + both), (-1.0, off[lo] + both)])
        if named["gamma"] and sizes["gamma"]:
            check([(1.0, off["gamma"] + np.arange(sizes["gamma"]))])
        if not n_chk:
            return sp.csr_matrix((0, width)), np.zeros(0)
        r, cc, v = np.concatenate(rows), np.concatenate(ccols), np.concatenate(vals)
        use = cc >= 0  # a default side is a constant
        return sp.csr_matrix((v[use], (r[use], cc[use])), shape=(n_chk, width)), np.concatenate(const)

    # --- per step -----------------------------------------------------------------------------
    def vectors(self, data: StepData) -> StepVectors | None:
        """Compute ``[q; lower; upper] = F θ + c`` in one product, with the checks of θ.

        Return ``None`` when the data need the general path (conversions, or an error to explain).
        """
        vals = self._theta_get(data)
        given = tuple([v is not None for v in vals])
        plan = self._plans[given] if given in self._plans else self._plan(given)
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
        return self._unpack(plan, theta, out)

    def _unpack(self, plan: _FastPlan, theta: NDArray[np.float64], out: NDArray[np.float64]) -> StepVectors | None:
        """Return the vectors and the offset from the product (``None`` when a check fails)."""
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
            Q = pb.Q
            if self.form == "sparse":
                if Q is None:  # pragma: no cover - a y_ref plan is compiled only with Q
                    raise ProblemError(_NO_Q)
                ref = theta[plan.y_ref].reshape(pb.horizon, pb.ny)
                offset += float(np.einsum("ta,tab,tb->", ref, Q, ref))
            else:
                lin = out[n + 2 * mm:no]
                if plan.c_y is not None:
                    offset += float(theta[plan.c_y] @ lin)
                if plan.y_ref is not None:
                    if Q is None:  # pragma: no cover - a y_ref plan is compiled only with Q
                        raise ProblemError(_NO_Q)
                    dev = (lin - theta[plan.y_ref]).reshape(pb.horizon, pb.ny)
                    offset += float(np.einsum("ta,tab,tb->", dev, Q, dev))
                psi = lin.reshape(pb.horizon, pb.ny)
        return StepVectors(out[:n], out[n:n + mm], out[n + mm:n + 2 * mm], offset, psi)
