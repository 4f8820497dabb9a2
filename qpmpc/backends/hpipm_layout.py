"""The stage-wise OCP form of a sparse MPC QP as HPIPM takes it, and the way back to the QP's vectors.

Part of the ``hpipm`` backend (:mod:`qpmpc.backends.hpipm_`): :class:`StageForm` recovers, from the
sparse QP of :class:`~qpmpc.build.QPBuilder` and its :class:`~qpmpc.build.Layout`, which variables are
each stage's input and state, which rows are dynamics, boxes, soft bounds and general rows, how the
Hessian is split between the stages, and how HPIPM's stage-wise solution maps back to the QP's
primal and dual vectors.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from qpmpc.backends.hpipm_lib import _Stages
from qpmpc.build.layout import Layout
from qpmpc.errors import ProblemError
from qpmpc.qp import QP

__all__ = ["StageForm"]


class StageForm:
    """The stage structure of one sparse MPC QP (a base of :class:`~qpmpc.backends.hpipm_.HPIPMBackend`)."""

    N: int
    _out: dict[str, _Stages]
    _bmaps: list[NDArray[np.float64]]
    _rho: NDArray[np.float64]

    def _structure(self, qp: QP, L: Layout) -> None:
        N = L.u_idx.shape[0]
        n, m = qp.n, qp.m
        self.N = N
        assert L.y_idx is not None
        avail = np.full(n, -1, np.int64)  # the OCP stage where each variable first exists
        kind = np.zeros(n, np.int8)  # 0 input, 1 output, 2 slack
        for t in range(N):
            avail[L.u_idx[t]] = t
            avail[L.y_idx[t]] = t + 1
            avail[L.s_idx[t]] = t + 1
            kind[L.y_idx[t]] = 1
            kind[L.s_idx[t]] = 2
        if (avail < 0).any():
            raise ProblemError("qp: a variable belongs to no stage of the layout")
        A = qp.A.tocsr()
        Pf = qp.full_P().tocsr()
        fam = np.full(m, "", dtype=object)
        for f, rows in L.rows.items():
            fam[rows] = f
        self._A_csr_pattern = A
        slack = kind == 2
        # -- needs: which earlier variables each stage's state must carry
        need_lo = np.full(n, np.iinfo(np.int64).max, np.int64)
        need_hi = np.full(n, -1, np.int64)

        def needs(vars_: NDArray[np.int64], s: int) -> None:
            for v in vars_:
                if kind[v] == 2 or avail[v] >= s:
                    continue
                lo = avail[v] + (1 if kind[v] == 0 else 0)
                need_lo[v] = min(need_lo[v], lo)
                need_hi[v] = max(need_hi[v], s)

        dyn_groups: dict[int, list[int]] = {}
        general: list[tuple[int, int]] = []  # (row, stage)
        boxu: list[tuple[int, int, int]] = []  # (row, var, stage)
        boxx_hard: list[tuple[int, int, int]] = []
        soft_lo: dict[int, int] = {}  # y var -> row
        soft_hi: dict[int, int] = {}
        slack_of: dict[int, int] = {}  # slack var -> y var
        slack_rows: list[int] = []
        for r in range(m):
            cols = A.indices[A.indptr[r]:A.indptr[r + 1]]
            vals = A.data[A.indptr[r]:A.indptr[r + 1]]
            f = fam[r]
            if f == "dynamics":
                new = cols[kind[cols] == 1]
                t = int(avail[new].max()) - 1
                dyn_groups.setdefault(t, []).append(r)
                needs(cols[avail[cols] <= t], t)
                continue
            if f in ("soft_lower", "soft_upper", "slack"):
                ys, ss = cols[kind[cols] == 1], cols[kind[cols] == 2]
                if f == "slack":
                    if ys.size or ss.size != 1 or cols.size != 1 or vals[0] != 1.0:
                        raise ProblemError(f"qp: slack row {r} is not 's >= 0' on one slack")
                    slack_rows.append(r)
                    continue
                if ys.size != 1 or ss.size != 1 or cols.size != 2:
                    raise ProblemError(f"qp: soft row {r} is not 'y ± s' on one output and one slack")
                cy = vals[kind[cols] == 1][0]
                cs = vals[kind[cols] == 2][0]
                if cy != 1.0 or cs != (1.0 if f == "soft_lower" else -1.0):
                    raise ProblemError(f"qp: soft row {r} has coefficients ({cy}, {cs}), expected (1, ±1)")
                y, s = int(ys[0]), int(ss[0])
                if slack_of.setdefault(s, y) != y:
                    raise ProblemError(f"qp: slack variable {s} softens two outputs")
                (soft_lo if f == "soft_lower" else soft_hi)[y] = r
                continue
            nz = cols[vals != 0.0] if cols.size else cols
            if nz.size == 0:
                continue  # an empty row constrains nothing (its bounds are checked at solve)
            if np.any(kind[cols] == 2):
                raise ProblemError(f"qp: row {r} ({f}) involves a slack; only the comfort rows may")
            s = int(avail[cols].max())
            if cols.size == 1 and kind[cols[0]] == 0 and vals[0] != 0.0:
                boxu.append((r, int(cols[0]), s))
            elif cols.size == 1 and kind[cols[0]] == 1 and vals[0] != 0.0:
                boxx_hard.append((r, int(cols[0]), s))
            else:
                general.append((r, s))
                needs(cols, s)
        # P: the slacks are diagonal; every other entry lives at the later of its two stages
        Pc = Pf.tocoo()
        off = Pc.row != Pc.col
        if np.any(off & (slack[Pc.row] | slack[Pc.col])):
            raise ProblemError("qp: P couples a slack with another variable; "
                               "the hpipm backend needs a diagonal slack weight")
        for i, j in zip(Pc.row[off & ~slack[Pc.row]], Pc.col[off & ~slack[Pc.row]]):
            s = int(max(avail[i], avail[j]))
            needs(np.array([i, j]), s)
        # -- states
        states: list[list[int]] = [[] for _ in range(N + 1)]
        for v in range(n):
            if kind[v] == 1:
                states[avail[v]].append(v)
            if need_hi[v] >= 0:
                for k in range(max(need_lo[v], avail[v] + (1 if kind[v] == 0 else 0)), need_hi[v] + 1):
                    if not (kind[v] == 1 and k == avail[v]):
                        states[k].append(v)
        xs = [np.array(sorted(set(s)), np.int64) for s in states]
        xs[0] = np.zeros(0, np.int64)
        us = [L.u_idx[k].astype(np.int64) for k in range(N)] + [np.zeros(0, np.int64)]
        self.nx = np.array([x.size for x in xs], np.int32)
        self.nu = np.array([u.size for u in us], np.int32)
        pos_x = [{int(v): i for i, v in enumerate(x)} for x in xs]
        pos_u = [{int(v): i for i, v in enumerate(u)} for u in us]
        self._xs, self._us, self._pos_x, self._pos_u = xs, us, pos_x, pos_u
        # dynamics: every state entry of stage k+1 is a copy or a new output
        self._dyn: list[tuple[NDArray[np.int64], NDArray[np.int64]]] = []  # (rows, new vars) per stage
        for k in range(N):
            rows = np.array(sorted(dyn_groups.get(k, [])), np.int64)
            new = [v for v in xs[k + 1] if kind[v] == 1 and avail[v] == k + 1]
            if rows.size != len(new):
                raise ProblemError(f"qp: stage {k} has {rows.size} dynamics rows for {len(new)} new outputs")
            for v in xs[k + 1]:
                if not (v in pos_x[k] or v in pos_u[k] or v in new):
                    raise ProblemError(f"qp: state variable {v} of stage {k + 1} is neither carried nor predicted")
            self._dyn.append((rows, np.array(new, np.int64)))
        # constraints per stage
        self._boxu: list[list[tuple[int, int]]] = [[] for _ in range(N + 1)]  # (row, var)
        # (lo row or -1, hi row or -1, var, slack var or -1)
        self._boxx: list[list[tuple[int, int, int, int]]] = [[] for _ in range(N + 1)]
        self._gen: list[list[int]] = [[] for _ in range(N + 1)]
        seen_u: set[int] = set()
        for r, v, s in boxu:
            if v in seen_u:
                self._gen[s].append(r)
            else:
                seen_u.add(v)
                self._boxu[s].append((r, v))
        soft_y = set(soft_lo) | set(soft_hi)
        y_slack = {y: s for s, y in slack_of.items()}
        seen_x: set[int] = set()
        for r, v, s in boxx_hard:
            if v in soft_y or v in seen_x:
                self._gen[s].append(r)
            else:
                seen_x.add(v)
                self._boxx[s].append((r, r, v, -1))
        for y in sorted(soft_y):
            self._boxx[int(avail[y])].append((soft_lo.get(y, -1), soft_hi.get(y, -1), y, y_slack[y]))
        for r, s in general:
            self._gen[s].append(r)
        for s in range(N + 1):
            for r in self._gen[s]:
                cols = A.indices[A.indptr[r]:A.indptr[r + 1]]
                for v in cols:
                    if int(v) not in pos_x[s] and int(v) not in pos_u[s]:
                        raise ProblemError(f"qp: row {r} needs variable {v}, not in stage {s}")
        slack_rows_of = {int(A.indices[A.indptr[r]]): r for r in slack_rows}
        for s_var in slack_of:
            if s_var not in slack_rows_of:
                raise ProblemError(f"qp: slack variable {s_var} has no 's >= 0' row")
        self._slack_rows_of = slack_rows_of
        self._slack_vars = np.array(sorted(slack_of), np.int64)
        self._kind, self._avail = kind, avail
        self.nbu = np.array([len(b) for b in self._boxu], np.int32)
        self.nbx = np.array([len(b) for b in self._boxx], np.int32)
        self.ng = np.array([len(g) for g in self._gen], np.int32)
        self.ns = np.array([sum(1 for b in bx if b[3] >= 0) for bx in self._boxx], np.int32)
        self._index_vectors(qp)

    def _index_vectors(self, qp: QP) -> None:
        """Gather indices of every per-step vector (into q, lower, upper with a sentinel at the end)."""
        N, n, m = self.N, qp.n, qp.m
        xs, us = self._xs, self._us
        # costs: a variable's linear cost at the stage where it first exists
        q_x, q_u = [], []
        for k in range(N + 1):
            q_x.append(np.array([v if self._avail[v] == k else n for v in xs[k]], np.int64))
            q_u.append(np.array([v for v in us[k]], np.int64))
        self._q_x, self._q_u = np.concatenate(q_x), np.concatenate(q_u)
        self.f_q = _Stages([int(s) for s in self.nx])
        self.f_r = _Stages([int(s) for s in self.nu])
        self.f_b = _Stages([int(self.nx[k + 1]) for k in range(N)])
        # bounds: source rows (sentinel m: no bound) and coefficients
        cu: list[float] = []
        lbx_r, ubx_r, cx = [], [], []
        A = qp.A.tocsr()
        for k in range(N + 1):
            for r, v in self._boxu[k]:
                cu.append(float(A[r, v]))
            for lo, hi, v, s in self._boxx[k]:
                if s >= 0:
                    lbx_r.append(lo if lo >= 0 else m)
                    ubx_r.append(hi if hi >= 0 else m)
                    cx.append(1.0)
                else:
                    a = float(A[lo, v])
                    lbx_r.append(lo)
                    ubx_r.append(hi)
                    cx.append(a)
        self._bu = (np.array([r for k in range(N + 1) for r, _ in self._boxu[k]], np.int64), np.array(cu))
        # for a box row l <= a v <= u: v in [l/a, u/a] (a > 0) or [u/a, l/a] (a < 0)
        self._bx_lo_rows = np.array(lbx_r, np.int64)
        self._bx_hi_rows = np.array(ubx_r, np.int64)
        self._bx_coef = np.array(cx)
        self._bx_soft = np.array([s >= 0 for k in range(N + 1) for *_, s in self._boxx[k]], bool)
        self.f_lbu = _Stages([int(s) for s in self.nbu])
        self.f_ubu = _Stages([int(s) for s in self.nbu])
        self.f_lbx = _Stages([int(s) for s in self.nbx])
        self.f_ubx = _Stages([int(s) for s in self.nbx])
        self._g_rows = np.array([r for k in range(N + 1) for r in self._gen[k]], np.int64)
        self.f_lg = _Stages([int(s) for s in self.ng])
        self.f_ug = _Stages([int(s) for s in self.ng])
        self._z_slack = np.array([s for k in range(N + 1) for *_, s in self._boxx[k] if s >= 0], np.int64)
        self.f_z = _Stages([int(s) for s in self.ns])
        self.f_Z = _Stages([int(s) for s in self.ns])
        self.f_mask = {name: _Stages([int(s) for s in sizes]) for name, sizes in (
            ("lbu", self.nbu), ("ubu", self.nbu), ("lbx", self.nbx), ("ubx", self.nbx), ("lg", self.ng),
            ("ug", self.ng))}
        self._mask_key: bytes | None = None

    def _stage_costs(self, Pf: sp.csr_matrix, *, split: bool) -> tuple[list[tuple[NDArray[Any], ...]], bool]:
        """``(R_k, Q_k, S_k)`` of every stage, and whether every stage block ``[[R, S], [Sᵀ, Q]]`` is PSD.

        ``split``: the diagonal split of :meth:`_split_diagonal`; else every diagonal entry stays
        at the stage where its variable first exists (the sum over the stages is P either way).
        """
        if split:
            home, carried = self._split_diagonal(Pf)
        else:
            home, carried = Pf.diagonal(), {}
        out: list[tuple[NDArray[Any], ...]] = []
        psd = True
        for k in range(self.N + 1):
            xk, uk = self._xs[k], self._us[k]
            nxk, nuk = xk.size, uk.size
            Rk = Pf[uk][:, uk].toarray() if nuk else np.zeros((0, 0))
            if nuk:
                Rk[np.diag_indices(nuk)] = home[uk]
            Qk = np.zeros((nxk, nxk))
            Sk = np.zeros((nuk, nxk))
            if nxk:
                blk = Pf[xk][:, xk].toarray()
                # an entry between two states belongs to the stage where the later one appears
                later = np.maximum.outer(self._avail[xk], self._avail[xk]) == k
                Qk = np.where(later, blk, 0.0)
                extra = carried[k] if k in carried else np.zeros(nxk)
                Qk[np.diag_indices(nxk)] = np.where(self._avail[xk] == k, home[xk], 0.0) + extra
                if nuk:
                    Sk = Pf[uk][:, xk].toarray()
            out.append((Rk, Qk, Sk))
            if psd and nuk + nxk:
                H = np.block([[Rk, Sk], [Sk.T, Qk]])
                scale = max(1.0, float(np.abs(H).max()))
                psd = bool(np.linalg.eigvalsh(H)[0] >= -1e-12 * scale)
        return out, psd

    def _split_diagonal(self, Pf: sp.csr_matrix) -> tuple[NDArray[np.float64], dict[int, NDArray[np.float64]]]:
        """Split P's diagonal between the stages so that every stage's Hessian block is PSD.

        An entry ``a`` between a variable ``i`` and a later one lives at the later one's stage ``s``;
        ``|a|`` of ``i``'s diagonal moves with it to stage ``s`` (where ``i`` is a carried state),
        so the stage holds ``[[P_jj, a], [a, |a|]]`` (a move weight ``W (u_k - u_{k-1})²`` gives
        ``[[R + W, -W], [-W, W]]``, not the indefinite ``[[R + 2W, -W], [-W, 0]]``). The sum over
        the stages is P, as before; the split lets HPIPM's square-root Riccati recursion (which
        factors each stage's block with the cost-to-go) run without regularization. A variable
        whose diagonal would go negative keeps its whole diagonal at home.

        Returns the home diagonal (per variable) and, per stage, the diagonal added to ``Q_s``.
        """
        d = Pf.diagonal().copy()
        av, kind = self._avail, self._kind
        C = sp.triu(Pf, k=1).tocoo()
        keep = (kind[C.row] != 2) & (kind[C.col] != 2) & (av[C.row] != av[C.col]) & (C.data != 0.0)
        r, c, w = C.row[keep], C.col[keep], np.abs(C.data[keep])
        early = np.where(av[r] < av[c], r, c)
        stage = np.maximum(av[r], av[c])
        moved = np.bincount(early, w, minlength=d.size)
        ok = d - moved >= 0.0
        sel = ok[early]
        home = np.where(ok, d - moved, d)
        carried: dict[int, NDArray[np.float64]] = {}
        for kk in np.unique(stage[sel]):
            k = int(kk)
            at = sel & (stage == k)
            carried[k] = np.bincount(early[at], w[at], minlength=d.size)[self._xs[k]].astype(np.float64)
        return home, carried

    def _recover_maps(self) -> None:
        """Index arrays that turn HPIPM's stage-wise solution into the QP's vectors (built once)."""
        N = self.N
        lb_off = self._out["lam_lb"].off
        bu_pos, hx_rows, hx_pos, hx_coef = [], [], [], []
        sx_pos, sx_lo, sx_hi, sx_y, sx_s, sx_srow = [], [], [], [], [], []
        ix = 0
        for k in range(N + 1):
            nbu = int(self.nbu[k])
            bu_pos += [int(lb_off[k]) + i for i in range(nbu)]
            for i, (rlo, rhi, v, sv) in enumerate(self._boxx[k]):
                pos = int(lb_off[k]) + nbu + i
                if sv < 0:
                    hx_rows.append(rlo)
                    hx_pos.append(pos)
                    hx_coef.append(self._bx_coef[ix + i])
                else:
                    sx_pos.append(pos)
                    sx_lo.append(rlo)
                    sx_hi.append(rhi)
                    sx_y.append(v)
                    sx_s.append(sv)
                    sx_srow.append(self._slack_rows_of[sv])
            ix += len(self._boxx[k])
        def i64(v: list[int]) -> NDArray[np.int64]:
            return np.array(v, np.int64)

        self._r_bu_pos = i64(bu_pos)
        self._r_hx = (i64(hx_rows), i64(hx_pos), np.array(hx_coef))
        lo, hi = i64(sx_lo), i64(sx_hi)
        self._r_sx = (i64(sx_pos), lo, hi, i64(sx_y), i64(sx_s), i64(sx_srow))
        self._r_sx_lo_has, self._r_sx_hi_has = lo >= 0, hi >= 0
        self._r_xi = np.concatenate(self._xs)

    def _dual_map(self) -> None:
        """``y[dynamics rows] = M @ pi`` (``M`` holds ``-E_k⁻ᵀ`` of every stage; rebuilt with the matrices)."""
        pi_off = self._out["pi"].off
        rows_all, blocks_r, blocks_c, blocks_v = [], [], [], []
        r0 = 0
        for k in range(self.N):
            rows, new = self._dyn[k]
            if not rows.size:
                continue
            sel = np.array([self._pos_x[k + 1][int(v)] for v in new], np.int64)
            Mt = -self._bmaps[k][sel].T  # rows x new: Bmap restricted to the new outputs is E⁻¹
            rr, cc = np.nonzero(np.ones_like(Mt, bool))
            blocks_r.append(r0 + rr)
            blocks_c.append(int(pi_off[k]) + sel[cc])
            blocks_v.append(Mt[rr, cc])
            rows_all.append(rows)
            r0 += rows.size
        if rows_all:
            self._r_dyn_rows = np.concatenate(rows_all)
            ij = (np.concatenate(blocks_r), np.concatenate(blocks_c))
            self._r_dyn = sp.csr_matrix((np.concatenate(blocks_v), ij), shape=(r0, self._out["pi"].buf.size))
        else:
            self._r_dyn_rows, self._r_dyn = np.zeros(0, np.int64), None

    def _recover(self, qp: QP) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Recover the QP's primal and dual vectors from HPIPM's stage-wise solution."""
        o = self._out
        z = np.zeros(qp.n)
        z[self._q_u] = o["u"].buf[: self._q_u.size]
        z[self._r_xi] = o["x"].buf[: self._r_xi.size]
        y = np.zeros(qp.m)
        lam_lb, lam_ub = o["lam_lb"].buf, o["lam_ub"].buf
        # input boxes and hard state boxes: y = (λ_u - λ_l) / a for the row l <= a v <= u
        rows, a = self._bu
        if rows.size:
            y[rows] = (lam_ub[self._r_bu_pos] - lam_lb[self._r_bu_pos]) / a
        hrows, hpos, hcoef = self._r_hx
        if hrows.size:
            y[hrows] = (lam_ub[hpos] - lam_lb[hpos]) / hcoef
        pos, rlo, rhi, yv, sv, srow = self._r_sx
        if pos.size:
            # slacks exactly from the outputs: s = max(0, y_lo - y, y - y_hi)
            lo = np.where(self._r_sx_lo_has, qp.lower[rlo], -np.inf)
            hi = np.where(self._r_sx_hi_has, qp.upper[rhi], np.inf)
            z[sv] = np.maximum(0.0, np.maximum(lo - z[yv], z[yv] - hi))
            ll, lu = lam_lb[pos], lam_ub[pos]
            y[rlo[self._r_sx_lo_has]] = -ll[self._r_sx_lo_has]
            y[rhi[self._r_sx_hi_has]] = lu[self._r_sx_hi_has]
            # stationarity in s: γ + ρ s - λ_l - λ_u + y_slack = 0
            y[srow] = ll + lu - qp.q[sv] - self._rho[sv] * z[sv]
        if self._g_rows.size:
            y[self._g_rows] = o["lam_ug"].buf[: self._g_rows.size] - o["lam_lg"].buf[: self._g_rows.size]
        if self._r_dyn is not None:
            y[self._r_dyn_rows] = self._r_dyn @ o["pi"].buf
        return z, y
