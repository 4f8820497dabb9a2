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
rows. Receding-horizon steps write only the vectors (``b, q, r``, bounds, slack weights), all of
them in one scatter into HPIPM's QP memory at the places its setters use (found once at set-up,
:meth:`HPIPMBackend._locate_vectors`); a new model (``A_values``) rewrites the stage matrices on the
same dimensions.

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
Initial point: HPIPM's point tailored to soft constraints (``var_init_scheme=1``: 11 instead of 13
iterations at S3) where every bound is finite; it reads the bounds without their masks, so with an
absent side the default point (``var_init_scheme=0``) is used.
Warm start: HPIPM's primal warm start (``warm_start=1``) from the shifted plan (a primal-dual start,
``warm_start=2``, saved one of 13 iterations at S3: not used). :meth:`HPIPMBackend.refine` (after a
rejected certificate) continues from the returned solution at a tenth of the tolerances.

Parts: :mod:`qpmpc.backends.hpipm_lib` (the libraries through ctypes), :mod:`qpmpc.backends.hpipm_layout`
(the stage-wise form of the QP and the way back); this module holds the backend (HPIPM's data, solve, status).
"""

from __future__ import annotations

import ctypes
import time
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from qpmpc.backends.base import Backend, all_finite, nan_result
from qpmpc.backends.hpipm_layout import StageForm
from qpmpc.backends.hpipm_lib import _DOUBLE_ARGS, _INT_ARGS, _Mem, _ptr, _Stages, available, library_dirs, load_library
from qpmpc.build.layout import Layout
from qpmpc.errors import ProblemError
from qpmpc.options import SolverOptions
from qpmpc.qp import QP
from qpmpc.solution import QPResult, Status

__all__ = ["HPIPMBackend", "available", "library_dirs", "load_library"]

_MODES = {"speed_abs": 0, "speed": 1, "balance": 2, "robust": 3}
#: HPIPM status code → (our status, HPIPM's name)
_STATUS = {0: (Status.SOLVED, "SUCCESS"), 1: (Status.MAX_ITERATIONS, "MAX_ITER"), 2: (Status.ERROR, "MIN_STEP"),
           3: (Status.ERROR, "NAN_SOL"), 4: (Status.INFEASIBLE, "INCONS_EQ")}


class HPIPMBackend(StageForm, Backend):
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
        if "var_init_scheme" not in self._args:
            # HPIPM's initial point tailored to soft constraints (11 instead of 13 iterations at S3) reads the
            # bounds without their masks: only where every side is finite (with an absent side it can stall)
            self._set_arg("var_init_scheme", 1 if all(bool(ok.all()) for ok in fin) else 0)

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
        z = self._warm
        self._warm = None
        if z is not None:
            self._out["u"].buf[: self._q_u.size] = z[self._q_u]
            self._out["x"].buf[: self._r_xi.size] = z[self._r_xi]
        return self._solve(z is not None)

    def refine(self) -> QPResult | None:
        """Continue from the current solution at a tenth of the tolerances, then restore them.

        For an answer that our certificate rejects (it judges every row and the duality gap, HPIPM its
        residuals' max-norms): HPIPM's primal warm start from the solution it returned.
        """
        tol = float(self.options.eps_abs)
        for name in ("tol_stat", "tol_eq", "tol_ineq", "tol_comp"):
            self._set_arg(name, tol / 10.0)
        try:
            return self._solve(True)
        finally:
            for name in ("tol_stat", "tol_eq", "tol_ineq", "tol_comp"):
                self._set_arg(name, tol)
            for key in ("tol_stat", "tol_eq", "tol_ineq", "tol_comp"):
                if key in self._args:
                    self._set_arg(key, self._args[key])

    def _solve(self, warm: bool) -> QPResult:
        """Solve from the start in ``_out`` (``warm``) or HPIPM's own; repeat with the classical recursion."""
        qp = self.qp
        t0 = time.perf_counter()
        start = (self._out["u"].buf.copy(), self._out["x"].buf.copy()) if warm else None
        st, it, res = self._run(self._ws, warm)
        if st != 0 and self._ric == 1 and "ric_alg" not in self._args:
            # the square-root recursion met a (nearly) singular stage block: the classical one, from the same start
            if self._ws_classic is None:
                self._set_arg("ric_alg", 0)
                self._ws_classic = self._new_ws()
                self._set_arg("ric_alg", 1)
            if start is not None:
                self._out["u"].buf[:], self._out["x"].buf[:] = start
            it0 = it
            st, it, res = self._run(self._ws_classic, warm)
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
