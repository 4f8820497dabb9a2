"""HPIPM backend (Riccati-based interior point on the stage-wise OCP form), through ctypes.

HPIPM solves optimal-control QPs stage by stage:

    min Σ_k ½[u_k; x_k]ᵀ[R_k S_k; S_kᵀ Q_k][u_k; x_k] + r_kᵀu_k + q_kᵀx_k + slack costs
    s.t. x_{k+1} = A_k x_k + B_k u_k + b_k,  box bounds on u_k and x_k,  lg ≤ D_k u_k + C_k x_k ≤ ug,
         soft box bounds  lb - s_l ≤ x ≤ ub + s_u,  s_l, s_u ≥ 0.

This module recovers that form from the sparse QP of :class:`~qpmpc.build.QPBuilder` and its
:class:`~qpmpc.build.Layout` (so every cost, bound and model term is the builder's, not a second
formulation): the input of stage ``k`` is ``u_k``; the state ``x_k`` holds ``y_k`` and every
earlier variable that a later row or cost term still needs (the ARX lags ``y_{k-1} …`` and
``u_{k-1} …``, so ``[y_k, u_{k-1}]`` for one lag and a move weight); ``x_0`` is empty (the
measured past is in ``b_0``). The comfort slack ``s`` of the QP becomes HPIPM's soft bounds on
``y`` (linear weight ``γ`` and quadratic weight ``ρ`` on each side; one slack serves both sides,
and two slacks give the same optimum because only one side can be violated). The dynamics rows
give ``A_k, B_k, b_k``; the input boxes, hard output bounds and rate rows give boxes and general
rows. Receding-horizon steps write only the vectors (``b, q, r``, bounds, slack weights); a new
model (``A_values``) rewrites the stage matrices on the same dimensions.

The backend needs the layout: ``MPCSolver(problem, "hpipm")`` hands over its builder's layout
(:meth:`Backend.bind`), or call :meth:`HPIPMBackend.bind` before
``setup``. The shared libraries are found in ``$QPMPC_HPIPM_LIB`` (a folder), else in the
active virtual environment's ``lib`` (``scripts/build_hpipm.sh`` puts them there), else on
the loader's path. :func:`available` tells whether they load.

Status: HPIPM's ``SUCCESS`` → solved; ``MAX_ITER`` → max_iterations; ``MIN_STEP`` (minimum step
length: the iteration stalled) → inaccurate when the residuals meet the tolerances, else error;
``NAN_SOL`` → error; ``INCONS_EQ`` (inconsistent equalities) → infeasible. Never "solved"
without HPIPM's own success.

``backend_options``: ``mode`` (``"speed_abs"``, ``"speed"``, ``"balance"``, ``"robust"``;
default ``"speed"``), and any of HPIPM's ``d_ocp_qp_ipm_arg_set_*`` names that take one number
(``mu0``, ``alpha_min``, ``reg_prim``, ``pred_corr``, ``ric_alg``, ``tol_comp``, …). The Riccati
recursion: HPIPM's square-root one (``ric_alg=1``, the faster) factors every stage's Hessian block
with the cost-to-go, so each block must be PSD on its own. P is split between the stages so that
they are where possible: a cross-stage entry ``a`` (a move weight ``W(u_k - u_{k-1})²``) takes
``|a|`` of the earlier variable's diagonal to the later stage (:meth:`HPIPMBackend._split_diagonal`).
When every block is PSD the square-root recursion runs, and a solve that it does not bring to
success (a nearly singular block: an output without a Hessian of its own and an inactive one-sided
bound) is repeated with the classical recursion (``ric_alg=0``) from the same start; when a block
is not PSD the classical recursion runs alone. Setting ``ric_alg`` fixes the recursion (no repeat).
The residuals at exit are computed in every mode (``comp_res_exit=1``): a success whose residuals
exceed ``max(1e-5, 1000·eps_abs)·max(1, ‖q‖∞)`` is reported as inaccurate, not solved.
Warm start: HPIPM's primal warm start (``warm_start=1``) from the shifted plan.
"""

from __future__ import annotations

import ctypes
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from qpmpc.backends.base import Backend, all_finite, nan_result
from qpmpc.build.layout import Layout
from qpmpc.errors import BackendNotFound, ProblemError
from qpmpc.options import SolverOptions
from qpmpc.qp import QP
from qpmpc.solution import QPResult, Status

__all__ = ["HPIPMBackend", "available", "library_dirs", "load_library"]

_MODES = {"speed_abs": 0, "speed": 1, "balance": 2, "robust": 3}
#: HPIPM status code → (our status, HPIPM's name)
_STATUS = {0: (Status.SOLVED, "SUCCESS"), 1: (Status.MAX_ITERATIONS, "MAX_ITER"), 2: (Status.ERROR, "MIN_STEP"),
           3: (Status.ERROR, "NAN_SOL"), 4: (Status.INFEASIBLE, "INCONS_EQ")}
_DOUBLE_ARGS = ("mu0", "alpha_min", "tol_stat", "tol_eq", "tol_ineq", "tol_comp", "reg_prim", "lam_min", "t_min",
                "tau_min", "lam0_min", "t0_min")
_INT_ARGS = ("iter_max", "pred_corr", "cond_pred_corr", "ric_alg", "comp_res_exit", "comp_res_pred", "split_step",
             "var_init_scheme", "t_lam_min", "t0_init")

_LIB: ctypes.CDLL | None = None
_LIB_ERROR: str | None = None


def library_dirs() -> list[Path]:
    """Folders searched for ``libhpipm.so`` / ``libblasfeo.so``, in order."""
    dirs = []
    env = os.environ.get("QPMPC_HPIPM_LIB")
    if env:
        dirs.append(Path(env))
    dirs.append(Path(sys.prefix) / "lib")
    return dirs


def load_library() -> ctypes.CDLL:
    """Load ``libhpipm`` (and ``libblasfeo`` before it) once; :class:`BackendNotFound` if absent."""
    global _LIB, _LIB_ERROR
    if _LIB is not None:
        return _LIB
    if _LIB_ERROR is not None:
        raise BackendNotFound(_LIB_ERROR)
    tried = []
    for d in [*library_dirs(), None]:
        if d is None:
            blasfeo, hpipm = "libblasfeo.so", "libhpipm.so"
        else:
            blasfeo, hpipm = str(d / "libblasfeo.so"), str(d / "libhpipm.so")
        if d is not None and not (Path(blasfeo).is_file() and Path(hpipm).is_file()):
            tried.append(str(d))
            continue
        try:
            ctypes.CDLL(blasfeo, mode=ctypes.RTLD_GLOBAL)
            lib = ctypes.CDLL(hpipm)
            lib.d_ocp_qp_ipm_solve  # noqa: B018 - the symbol must exist
        except (OSError, AttributeError) as exc:
            tried.append(f"{d or 'loader path'} ({exc})")
            continue
        _declare(lib)
        _LIB = lib
        return lib
    _LIB_ERROR = ("backend 'hpipm': libhpipm.so / libblasfeo.so not found (looked in "
                  + ", ".join(tried) + "); build them with: scripts/build_hpipm.sh")
    raise BackendNotFound(_LIB_ERROR)


def available() -> bool:
    """Tell whether the HPIPM libraries load."""
    try:
        load_library()
    except BackendNotFound:
        return False
    return True


def _declare(lib: ctypes.CDLL) -> None:
    vp, i, sz = ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t
    for name in ("d_ocp_qp_dim_strsize", "d_ocp_qp_ipm_arg_strsize", "d_ocp_qp_ipm_ws_strsize", "d_ocp_qp_strsize",
                 "d_ocp_qp_sol_strsize"):
        getattr(lib, name).restype = sz
        getattr(lib, name).argtypes = []
    lib.d_ocp_qp_dim_memsize.restype = sz
    lib.d_ocp_qp_dim_memsize.argtypes = [i]
    for name in ("d_ocp_qp_memsize", "d_ocp_qp_sol_memsize", "d_ocp_qp_ipm_arg_memsize"):
        getattr(lib, name).restype = sz
        getattr(lib, name).argtypes = [vp]
    lib.d_ocp_qp_ipm_ws_memsize.restype = sz
    lib.d_ocp_qp_ipm_ws_memsize.argtypes = [vp, vp]
    lib.d_ocp_qp_dim_create.argtypes = [i, vp, vp]
    lib.d_ocp_qp_dim_set_all.argtypes = [vp] * 7
    for name in ("d_ocp_qp_create", "d_ocp_qp_sol_create", "d_ocp_qp_ipm_arg_create"):
        getattr(lib, name).argtypes = [vp, vp, vp]
    lib.d_ocp_qp_ipm_ws_create.argtypes = [vp, vp, vp, vp]
    lib.d_ocp_qp_ipm_arg_set_default.argtypes = [i, vp]
    lib.d_ocp_qp_ipm_solve.argtypes = [vp, vp, vp, vp]
    for name in ("d_ocp_qp_ipm_get_status", "d_ocp_qp_ipm_get_iter", "d_ocp_qp_ipm_get_max_res_stat",
                 "d_ocp_qp_ipm_get_max_res_eq", "d_ocp_qp_ipm_get_max_res_ineq", "d_ocp_qp_ipm_get_max_res_comp"):
        getattr(lib, name).argtypes = [vp, vp]
    lib.d_ocp_qp_sol_get_all.argtypes = [vp] * 12
    lib.d_ocp_qp_sol_set_all.argtypes = [vp] * 12
    for name in ("A", "B", "b", "Q", "S", "R", "q", "r", "lbx", "ubx", "lbu", "ubu", "lbx_mask", "ubx_mask",
                 "lbu_mask", "ubu_mask", "C", "D", "lg", "ug", "lg_mask", "ug_mask", "Zl", "Zu", "zl", "zu", "idxbx",
                 "idxbu", "idxs"):
        getattr(lib, f"d_ocp_qp_set_{name}").argtypes = [i, vp, vp]
    for name in ("u", "x"):
        getattr(lib, f"d_ocp_qp_sol_set_{name}").argtypes = [i, vp, vp]
    for name in (*_DOUBLE_ARGS, *_INT_ARGS, "warm_start"):
        fn = getattr(lib, f"d_ocp_qp_ipm_arg_set_{name}", None)
        if fn is not None:
            fn.argtypes = [vp, vp]


def _ptr(a: NDArray[Any]) -> int:
    return a.ctypes.data


class _Mem:
    """One HPIPM struct with its memory (kept alive as long as the struct)."""

    def __init__(self, strsize: int, memsize: int) -> None:
        self.struct = ctypes.create_string_buffer(max(int(strsize), 8))
        self.mem = ctypes.create_string_buffer(max(int(memsize), 8))
        self.p = ctypes.addressof(self.struct)
        self.m = ctypes.addressof(self.mem)


class _Stages:
    """Concatenated per-stage vectors of one field: a buffer and each stage's pointer into it."""

    def __init__(self, sizes: list[int]) -> None:
        self.sizes = sizes
        self.off = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.buf = np.zeros(max(int(self.off[-1]), 1))
        self.stages = [k for k, s in enumerate(sizes) if s > 0]
        self._base = _ptr(self.buf)
        self._ptrs = [(k, self._base + 8 * int(self.off[k])) for k in self.stages]

    def ptrs(self) -> list[tuple[int, int]]:
        """``(stage, pointer)`` of every stage with a non-empty part."""
        return self._ptrs

    def part(self, k: int) -> NDArray[np.float64]:
        return self.buf[self.off[k]:self.off[k + 1]]


class HPIPMBackend(Backend):
    """HPIPM on the stage-wise form of a sparse MPC QP (see the module docstring).

    Call :meth:`bind` with the builder's layout before :meth:`setup` (:class:`~qpmpc.solver.MPCSolver` does).
    """

    name = "hpipm"
    supports_warm_start = True

    def __init__(self, options: SolverOptions | None = None) -> None:
        super().__init__(options)
        self._layout: Layout | None = None
        self._warm: NDArray[np.float64] | None = None
        bo = dict(self.options.backend_options)
        mode = bo.pop("mode", "speed")
        if mode not in _MODES:
            raise ProblemError(f"backend_options['mode']: expected one of {sorted(_MODES)}, got {mode!r}")
        self._mode = _MODES[mode]
        unknown = sorted(set(bo) - set(_DOUBLE_ARGS) - set(_INT_ARGS))
        if unknown:
            raise TypeError(f"backend_options: unknown hpipm setting(s) {unknown}; valid names: "
                            f"{sorted(['mode', *_DOUBLE_ARGS, *_INT_ARGS])}")
        self._args = bo

    # ------------------------------------------------------------------ structure
    def bind(self, layout: Layout) -> None:
        """Give the backend the stage layout of the QPs it will receive (sparse form only)."""
        if not isinstance(layout, Layout):
            raise ProblemError(f"layout: expected a qpmpc.build.Layout, got {type(layout).__name__}")
        if layout.form != "sparse" or layout.y_idx is None:
            raise ProblemError(f"layout: the hpipm backend needs the sparse QP form, got form={layout.form!r}")
        self._layout = layout

    def _setup(self, qp: QP) -> None:
        lib = load_library()
        L = self._layout
        if L is None:
            raise ProblemError("hpipm backend: no stage layout; use MPCSolver(problem, 'hpipm'), "
                               "or call backend.bind(solver.builder.layout) before the first solve")
        if (L.n, L.m) != (qp.n, qp.m):
            raise ProblemError(f"qp: expected {L.n} variables and {L.m} rows as in the bound layout, "
                               f"got {qp.n} and {qp.m}")
        self._lib = lib
        self._structure(qp, L)
        self._create()
        self._recover_maps()
        self._load_matrices(qp)
        self._locate_vectors()
        self._load_vectors(qp)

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

    def _create(self) -> None:
        lib, N = self._lib, self.N
        self._dim = _Mem(lib.d_ocp_qp_dim_strsize(), lib.d_ocp_qp_dim_memsize(N))
        lib.d_ocp_qp_dim_create(N, self._dim.p, self._dim.m)
        self._dims = [np.ascontiguousarray(a, np.int32)
                      for a in (self.nx, self.nu, self.nbx, self.nbu, self.ng, self.ns)]
        lib.d_ocp_qp_dim_set_all(*[_ptr(a) for a in self._dims], self._dim.p)
        self._qpm = _Mem(lib.d_ocp_qp_strsize(), lib.d_ocp_qp_memsize(self._dim.p))
        lib.d_ocp_qp_create(self._dim.p, self._qpm.p, self._qpm.m)
        self._sol = _Mem(lib.d_ocp_qp_sol_strsize(), lib.d_ocp_qp_sol_memsize(self._dim.p))
        lib.d_ocp_qp_sol_create(self._dim.p, self._sol.p, self._sol.m)
        self._arg = _Mem(lib.d_ocp_qp_ipm_arg_strsize(), lib.d_ocp_qp_ipm_arg_memsize(self._dim.p))
        lib.d_ocp_qp_ipm_arg_create(self._dim.p, self._arg.p, self._arg.m)
        lib.d_ocp_qp_ipm_arg_set_default(self._mode, self._arg.p)
        o = self.options
        tol = float(o.eps_abs)
        for name in ("tol_stat", "tol_eq", "tol_ineq", "tol_comp"):
            self._set_arg(name, tol)
        self._set_arg("iter_max", int(o.max_iter) if o.max_iter is not None else 100)
        self._set_arg("comp_res_exit", 1)  # the residuals at exit, also in the absolute mode (for the status)
        for key, value in self._args.items():
            self._set_arg(key, value)
        self._ric: int | None = None
        # index arrays (fixed)
        self._keep: list[NDArray[Any]] = []
        for k in range(N + 1):
            if self.nbu[k]:
                idx = np.array([self._pos_u[k][v] for _, v in self._boxu[k]], np.int32)
                self._keep.append(idx)
                lib.d_ocp_qp_set_idxbu(k, _ptr(idx), self._qpm.p)
            if self.nbx[k]:
                idx = np.array([self._pos_x[k][v] for _, _, v, _ in self._boxx[k]], np.int32)
                self._keep.append(idx)
                lib.d_ocp_qp_set_idxbx(k, _ptr(idx), self._qpm.p)
            if self.ns[k]:
                # soft constraints are state boxes: their index in [bu; bx; g]
                idx = np.array([self.nbu[k] + i for i, b in enumerate(self._boxx[k]) if b[3] >= 0], np.int32)
                self._keep.append(idx)
                lib.d_ocp_qp_set_idxs(k, _ptr(idx), self._qpm.p)
        # output buffers
        self._out = {name: _Stages(sizes) for name, sizes in (
            ("u", [int(s) for s in self.nu]), ("x", [int(s) for s in self.nx]), ("ls", [int(s) for s in self.ns]),
            ("us", [int(s) for s in self.ns]), ("pi", [int(self.nx[k + 1]) for k in range(N)] + [0]),
            ("lam_lb", [int(self.nbu[k] + self.nbx[k]) for k in range(N + 1)]),
            ("lam_ub", [int(self.nbu[k] + self.nbx[k]) for k in range(N + 1)]),
            ("lam_lg", [int(s) for s in self.ng]), ("lam_ug", [int(s) for s in self.ng]),
            ("lam_ls", [int(s) for s in self.ns]), ("lam_us", [int(s) for s in self.ns]))}
        self._out_ptrs = []
        for name in ("u", "x", "ls", "us", "pi", "lam_lb", "lam_ub", "lam_lg", "lam_ug", "lam_ls", "lam_us"):
            f = self._out[name]
            arr = (ctypes.c_void_p * (N + 1))(*[f._base + 8 * int(f.off[k]) for k in range(N + 1)])
            self._out_ptrs.append(arr)

    def _set_arg(self, name: str, value: Any) -> None:
        fn = getattr(self._lib, f"d_ocp_qp_ipm_arg_set_{name}", None)
        if fn is None:
            raise TypeError(f"backend_options: hpipm has no setting {name!r} in this build")
        if name in _INT_ARGS or name == "warm_start":
            box: Any = ctypes.c_int(int(value))
        else:
            box = ctypes.c_double(float(value))
        fn(ctypes.addressof(box), self._arg.p)

    def _load_matrices(self, qp: QP) -> None:
        """Stage matrices from the values of A and P (setup, and every new model)."""
        lib, N, p = self._lib, self.N, self._qpm.p
        A = qp.A.tocsr()
        Pf = qp.full_P().tocsr()
        self._bmaps = []
        keep = []
        for k in range(N):
            rows, new = self._dyn[k]
            nx1, nxk, nuk = int(self.nx[k + 1]), int(self.nx[k]), int(self.nu[k])
            Ak = np.zeros((nx1, nxk))
            Bk = np.zeros((nx1, nuk))
            Bmap = np.zeros((nx1, rows.size))  # b_k = Bmap @ rhs
            if rows.size:
                sub = A[rows]
                E = sub[:, new].toarray()
                try:
                    Einv = np.linalg.inv(E)
                except np.linalg.LinAlgError:
                    raise ProblemError(f"qp: the dynamics rows of stage {k} do not determine the new outputs") from None
                xcols = self._xs[k]
                W_x = sub[:, xcols].toarray() if nxk else np.zeros((rows.size, 0))
                W_u = sub[:, self._us[k]].toarray()
                known = np.zeros(qp.n, bool)
                known[new] = True
                known[xcols] = True
                known[self._us[k]] = True
                if not known[sub.indices].all():
                    raise ProblemError(f"qp: a dynamics row of stage {k} involves a variable outside stage {k}")
            for i, v in enumerate(self._xs[k + 1]):
                v = int(v)
                if v in self._pos_x[k]:
                    Ak[i, self._pos_x[k][v]] = 1.0
                elif v in self._pos_u[k]:
                    Bk[i, self._pos_u[k][v]] = 1.0
                else:
                    j = int(np.flatnonzero(new == v)[0])
                    Ak[i] = -(Einv[j] @ W_x)
                    Bk[i] = -(Einv[j] @ W_u)
                    Bmap[i] = Einv[j]
            self._bmaps.append(Bmap)
            for name, M in (("A", Ak), ("B", Bk)):
                if M.size:
                    M = np.asfortranarray(M)
                    keep.append(M)
                    getattr(lib, f"d_ocp_qp_set_{name}")(k, _ptr(M), p)
        rows_all = np.concatenate([d[0] for d in self._dyn])
        self._b_rows = rows_all
        self._b_mat = sp.block_diag([sp.csr_matrix(B) for B in self._bmaps], format="csr") if rows_all.size else None
        self._b_identity = self._b_mat is not None and self._b_mat.shape[0] == self._b_mat.shape[1] and \
            abs(self._b_mat - sp.identity(self._b_mat.shape[0])).sum() == 0
        # costs: the split of P whose stage blocks are all PSD allows the square-root Riccati recursion
        costs, psd = self._stage_costs(Pf, split=True)
        if not psd:
            costs, _ = self._stage_costs(Pf, split=False)
        ric = int(self._args.get("ric_alg", 1 if psd else 0))
        if ric != self._ric:
            self._set_arg("ric_alg", ric)
            self._ws = self._new_ws()
            self._ws_classic: _Mem | None = None
            self._ric = ric
        for k in range(N + 1):
            xk, uk = self._xs[k], self._us[k]
            nxk, nuk = xk.size, uk.size
            Rk, Qk, Sk = costs[k]
            for name, M in (("R", Rk), ("Q", Qk), ("S", Sk)):
                if M.size:
                    M = np.asfortranarray(M)
                    keep.append(M)
                    getattr(lib, f"d_ocp_qp_set_{name}")(k, _ptr(M), p)
            if self.ng[k]:
                G = A[np.array(self._gen[k])]
                Ck = G[:, xk].toarray() if nxk else np.zeros((self.ng[k], 0))
                Dk = G[:, uk].toarray() if nuk else np.zeros((self.ng[k], 0))
                for name, M in (("C", Ck), ("D", Dk)):
                    if M.size:
                        M = np.asfortranarray(M)
                        keep.append(M)
                        getattr(lib, f"d_ocp_qp_set_{name}")(k, _ptr(M), p)
        # quadratic slack weights
        d = Pf.diagonal()
        self._rho = d
        self.f_Z.buf[: self._z_slack.size] = d[self._z_slack]
        self._dual_map()
        for k, ptr in self.f_Z.ptrs():
            lib.d_ocp_qp_set_Zl(k, ptr, p)
            lib.d_ocp_qp_set_Zu(k, ptr, p)
        self._check_A = A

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

    def _load_vectors(self, qp: QP) -> None:
        """Per-step vectors: b, q, r, bounds, linear slack weights."""
        lib, p = self._lib, self._qpm.p
        qz = np.append(qp.q, 0.0)
        self._q_scale = float(np.abs(qp.q).max(initial=0.0))
        lo = np.append(qp.lower, -np.inf)
        hi = np.append(qp.upper, np.inf)
        self.f_q.buf[: self._q_x.size] = qz[self._q_x]
        self.f_r.buf[: self._q_u.size] = qz[self._q_u]
        if self._b_mat is not None:
            rhs = qp.lower[self._b_rows]
            nb = int(self.f_b.off[-1])
            self.f_b.buf[:nb] = rhs if self._b_identity else self._b_mat @ rhs
        rows, a = self._bu
        if rows.size:
            lb, ub = lo[rows] / a, hi[rows] / a
            neg = a < 0
            lb[neg], ub[neg] = ub[neg], lb[neg]
            self.f_lbu.buf[: rows.size], self.f_ubu.buf[: rows.size] = lb, ub
        if self._bx_coef.size:
            a = self._bx_coef
            lb, ub = lo[self._bx_lo_rows] / a, hi[self._bx_hi_rows] / a
            neg = a < 0
            lb[neg], ub[neg] = ub[neg], lb[neg]
            self.f_lbx.buf[: a.size], self.f_ubx.buf[: a.size] = lb, ub
        if self._g_rows.size:
            self.f_lg.buf[: self._g_rows.size] = lo[self._g_rows]
            self.f_ug.buf[: self._g_rows.size] = hi[self._g_rows]
        self.f_z.buf[: self._z_slack.size] = qp.q[self._z_slack]
        self._apply_masks()
        if self._direct is not None:
            pos, src, sign = self._direct
            self._mem[pos] = np.concatenate(self._vec_views)[src] * sign
            return
        for name, f in self._vec_fields():
            fn = getattr(lib, f"d_ocp_qp_set_{name}")
            for k, ptr in f.ptrs():
                fn(k, ptr, p)

    def _vec_fields(self) -> list[tuple[str, _Stages]]:
        """Return the per-step vectors: HPIPM's setter name and our buffer (the slack weight on both sides)."""
        return [("q", self.f_q), ("r", self.f_r), ("b", self.f_b), ("lbu", self.f_lbu), ("ubu", self.f_ubu),
                ("lbx", self.f_lbx), ("ubx", self.f_ubx), ("lg", self.f_lg), ("ug", self.f_ug), ("zl", self.f_z),
                ("zu", self.f_z)]

    def _locate_vectors(self) -> None:
        """Find once where HPIPM keeps every entry of the per-step vectors (for a one-scatter write).

        A step then writes them all with one scatter into HPIPM's QP memory instead of one setter
        call per stage and field. Each field is written through HPIPM's own setters with distinct
        markers, and the markers are looked up in the memory: HPIPM stores upper bounds negated (the
        sign is kept); ``q``, ``r`` and ``b`` also go into the last row of the stage matrices, which
        the solve then uses as scratch (every place is kept). Where an entry is not found, the
        setters stay in use (``_direct`` is None).
        """
        lib, p = self._lib, self._qpm.p
        mem = np.frombuffer(memoryview(self._qpm.mem), np.float64, count=len(self._qpm.mem) // 8)
        backup = mem.copy()
        pos, src, sign, views = [], [], [], []
        start = 0
        ok = True
        for name, f in self._vec_fields():
            n = int(f.off[-1])
            if n == 0:
                continue
            saved = f.buf.copy()
            marks = 1e200 * (1.0 + np.arange(1, n + 1) * 2.0**-30)
            f.buf[:n] = marks
            fn = getattr(lib, f"d_ocp_qp_set_{name}")
            for k, ptr in f.ptrs():
                fn(k, ptr, p)
            hit = np.flatnonzero(np.abs(mem) >= 0.5e200)
            written = mem[hit].copy()
            mem[:] = backup
            f.buf[:] = saved
            idx = {float(v): i for i, v in enumerate(marks)}
            found = np.array([idx.get(float(abs(v)), -1) for v in written], np.int64)
            if found.size == 0 or found.min() < 0 or np.unique(found).size != n:
                ok = False
                break
            pos.append(hit)
            src.append(start + found)
            sign.append(np.sign(written))
            views.append(f.buf[:n])
            start += n
        if not ok:
            self._direct: tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]] | None = None
            return
        self._mem = mem
        self._vec_views = views
        self._direct = (np.concatenate(pos), np.concatenate(src), np.concatenate(sign))

    def _apply_masks(self) -> None:
        """Infinite sides: HPIPM drops them through its masks (the bound holds 0, never a big number)."""
        fields = (self.f_lbu, self.f_ubu, self.f_lbx, self.f_ubx, self.f_lg, self.f_ug)
        fin = [np.isfinite(f.buf) for f in fields]
        for f, ok in zip(fields, fin):
            if not ok.all():
                f.buf[~ok] = 0.0
        key = b"".join(np.packbits(x).tobytes() for x in fin)
        if key == self._mask_key:
            return
        self._mask_key = key
        lib, p = self._lib, self._qpm.p
        for (name, mf), ok in zip(self.f_mask.items(), fin):
            mf.buf[:] = ok.astype(np.float64)
            fn = getattr(lib, f"d_ocp_qp_set_{name}_mask")
            for k, ptr in mf.ptrs():
                fn(k, ptr, p)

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
        if A_values is not None or P_values is not None:
            self._load_matrices(new)
        self._load_vectors(new)

    def warm_start(self, x: NDArray[np.float64], y: NDArray[np.float64] | None = None) -> None:
        """Primal warm start (HPIPM's ``warm_start=1``); the dual guess is not used."""
        qp = self.qp
        if np.shape(x) != (qp.n,):
            raise ProblemError(f"x: expected shape ({qp.n},), got {np.shape(x)}")
        self._warm = np.asarray(x, np.float64) if all_finite(np.asarray(x, np.float64)) else None

    # ------------------------------------------------------------------ solve
    def solve(self) -> QPResult:
        qp = self.qp
        t0 = time.perf_counter()
        z = self._warm
        self._warm = None
        if z is not None:
            self._out["u"].buf[: self._q_u.size] = z[self._q_u]
            self._out["x"].buf[: self._r_xi.size] = z[self._r_xi]
        st, it, res = self._run(self._ws, z is not None)
        if st != 0 and self._ric == 1 and "ric_alg" not in self._args:
            # the square-root recursion met a (nearly) singular stage block: the classical one, from the same start
            if self._ws_classic is None:
                self._set_arg("ric_alg", 0)
                self._ws_classic = self._new_ws()
                self._set_arg("ric_alg", 1)
            if z is not None:
                self._out["u"].buf[: self._q_u.size] = z[self._q_u]
                self._out["x"].buf[: self._r_xi.size] = z[self._r_xi]
            it0 = it
            st, it, res = self._run(self._ws_classic, z is not None)
            it += it0
        dt = time.perf_counter() - t0
        status, label = _STATUS.get(st, (Status.ERROR, f"status {st}"))
        if st == -1:
            status, label = Status.INACCURATE, "SUCCESS with large residuals"
        elif st == -2:
            status, label = Status.INACCURATE, "MIN_STEP"
        msg = (f"{label} (res stat {res['stat']:.1e}, eq {res['eq']:.1e}, ineq {res['ineq']:.1e}, "
               f"comp {res['comp']:.1e})")
        if not status.has_solution:
            return nan_result(status, qp.n, qp.m, iterations=it, solve_time_s=dt, message=msg)
        z, y = self._recover(qp)
        if not (all_finite(z) and all_finite(y)):
            return nan_result(Status.ERROR, qp.n, qp.m, iterations=it, solve_time_s=dt, message="NaN in solution")
        return QPResult(status, z, y, qp.objective(z), it, dt, max(res["eq"], res["ineq"]), res["stat"], msg)

    def _run(self, ws: _Mem, warm: bool) -> tuple[int, int, dict[str, float]]:
        """One HPIPM solve on workspace ``ws``: (status, iterations, residuals), the solution in ``_out``.

        The status is HPIPM's, except -1: a success whose residuals exceed
        ``max(1e-5, 1000·eps_abs)·max(1, ‖q‖∞)`` (on the duality measure alone), and -2: a
        minimum-step exit within ten times the tolerances; both are reported as inaccurate.
        """
        lib = self._lib
        if warm:
            lib.d_ocp_qp_sol_set_all(*self._out_ptrs, self._sol.p)
        self._set_arg("warm_start", 1 if warm else 0)
        lib.d_ocp_qp_ipm_solve(self._qpm.p, self._sol.p, self._arg.p, ws.p)
        st, it = ctypes.c_int(0), ctypes.c_int(0)
        lib.d_ocp_qp_ipm_get_status(ws.p, ctypes.addressof(st))
        lib.d_ocp_qp_ipm_get_iter(ws.p, ctypes.addressof(it))
        v = ctypes.c_double(0.0)
        res = {}
        for name in ("stat", "eq", "ineq", "comp"):
            getattr(lib, f"d_ocp_qp_ipm_get_max_res_{name}")(ws.p, ctypes.addressof(v))
            res[name] = v.value
        code = st.value
        tol = float(self.options.eps_abs)
        worst = max(res["stat"], res["eq"], res["ineq"])
        if code == 2 and max(res.values()) <= 10 * tol:
            code = -2  # stalled at the minimum step, but within ten times the tolerances
        elif code == 0 and not worst <= max(1e-5, 1e3 * tol) * max(1.0, self._q_scale):
            code = -1  # a success on the duality measure alone, with large residuals
        if code in (0, -1, -2):
            lib.d_ocp_qp_sol_get_all(self._sol.p, *self._out_ptrs)
        return code, it.value, res

    def _new_ws(self) -> _Mem:
        lib = self._lib
        ws = _Mem(lib.d_ocp_qp_ipm_ws_strsize(), lib.d_ocp_qp_ipm_ws_memsize(self._dim.p, self._arg.p))
        lib.d_ocp_qp_ipm_ws_create(self._dim.p, self._arg.p, ws.p, ws.m)
        return ws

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
