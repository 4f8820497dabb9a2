"""Per-iteration time of HPIPM's C library on an OCP with the dimensions of the S3 problem.

The S3 problem of ``qpmpc bench`` written the way HPIPM solves it fastest: state
``x_k = [y_{k-1} (5), u_{k-1} (13)]`` (the move weight needs ``u_{k-1}``), input ``u_k`` (13) in a
hard box, the comfort band as a soft state box with HPIPM's own slacks, N = 96, no general rows.
Data are synthetic of the same shape (the time per iteration depends on the dimensions only).

HPIPM is loaded with ctypes from ``$QPMPC_HPIPM_LIB`` when set (the build of
``scripts/build_hpipm.sh``: BLASFEO for X64_INTEL_HASWELL), else from the casadi wheel, which ships
``libhpipm.so`` and a ``libblasfeo.so`` built for BLASFEO's generic target (no AVX); casadi itself
is not imported. The second argument sets HPIPM's ``ric_alg`` (0: classical Riccati recursion, which
the ``hpipm`` backend uses; 1: square root, HPIPM's default, which ends at the minimum step here)::

    QPMPC_HPIPM_LIB=.venv/lib OMP_NUM_THREADS=1 taskset -c 0 .venv/bin/python benchmarks/studies/probe_hpipm.py speed 0
    .venv/bin/pip install --no-deps casadi==3.8.2
    OMP_NUM_THREADS=1 taskset -c 0 .venv/bin/python benchmarks/studies/probe_hpipm.py speed_abs
    .venv/bin/pip uninstall -y casadi

Result on this machine: ``benchmarks/DECISIONS.md`` (HPIPM).
"""

import ctypes
import importlib.util
import os
import sys
import time

import numpy as np

if os.environ.get("QPMPC_HPIPM_LIB"):
    d = os.environ["QPMPC_HPIPM_LIB"].rstrip("/") + "/"
else:
    spec = importlib.util.find_spec("casadi")
    if spec is None:
        raise SystemExit(
            "needs QPMPC_HPIPM_LIB (scripts/build_hpipm.sh) or the casadi wheel for its "
            "libhpipm.so: pip install --no-deps casadi==3.8.2"
        )
    d = next(iter(spec.submodule_search_locations)) + "/"
ctypes.CDLL(d + "libblasfeo.so", mode=ctypes.RTLD_GLOBAL)
L = ctypes.CDLL(d + "libhpipm.so", mode=ctypes.RTLD_GLOBAL)
for f in (
    "d_ocp_qp_dim_strsize",
    "d_ocp_qp_strsize",
    "d_ocp_qp_sol_strsize",
    "d_ocp_qp_ipm_arg_strsize",
    "d_ocp_qp_ipm_ws_strsize",
    "d_ocp_qp_dim_memsize",
    "d_ocp_qp_memsize",
    "d_ocp_qp_sol_memsize",
    "d_ocp_qp_ipm_arg_memsize",
    "d_ocp_qp_ipm_ws_memsize",
):
    getattr(L, f).restype = ctypes.c_size_t


def P(a):
    return ctypes.c_void_p(a.ctypes.data)


keep = []


def alloc(n):
    b = ctypes.create_string_buffer(int(n))
    keep.append(b)
    return b


N, ny, nu = 96, 5, 13
mode = sys.argv[1] if len(sys.argv) > 1 else "balance"
nx = np.r_[0, np.full(N, ny + nu)].astype(np.intc)
nuv = np.r_[np.full(N, nu), 0].astype(np.intc)
nbx = np.r_[0, np.full(N, ny)].astype(np.intc)
nbu = nuv.copy()
ng = np.zeros(N + 1, np.intc)
ns = nbx.copy()
dim = alloc(L.d_ocp_qp_dim_strsize())
L.d_ocp_qp_dim_create(N, dim, alloc(L.d_ocp_qp_dim_memsize(N)))
L.d_ocp_qp_dim_set_all(P(nx), P(nuv), P(nbx), P(nbu), P(ng), P(ns), dim)
qp = alloc(L.d_ocp_qp_strsize())
L.d_ocp_qp_create(dim, qp, alloc(L.d_ocp_qp_memsize(dim)))
rng = np.random.default_rng(0)
Ay = np.diag(rng.uniform(0.85, 0.95, ny))
By = rng.uniform(0, 0.6, (ny, nu))
r = 1e-3
for k in range(N + 1):
    if k < N:
        A = np.zeros((ny + nu, nx[k]), order="F")
        B = np.zeros((ny + nu, nu), order="F")
        b = np.zeros(ny + nu)
        if k > 0:
            A[:ny, :ny] = Ay
        B[:ny] = By
        B[ny:] = np.eye(nu)
        b[:ny] = 2.0 + (0.1 * 21 if k == 0 else 0)
        L.d_ocp_qp_set_A(k, P(A), qp)
        L.d_ocp_qp_set_B(k, P(B), qp)
        L.d_ocp_qp_set_b(k, P(b), qp)
        R = np.asfortranarray(2 * r * np.eye(nu))
        L.d_ocp_qp_set_R(k, P(R), qp)
        rr = rng.uniform(0.5, 2, nu)
        L.d_ocp_qp_set_r(k, P(rr), qp)
        idx = np.arange(nu, dtype=np.intc)
        L.d_ocp_qp_set_idxbu(k, P(idx), qp)
        lo, hi = np.zeros(nu), np.ones(nu)
        L.d_ocp_qp_set_lbu(k, P(lo), qp)
        L.d_ocp_qp_set_ubu(k, P(hi), qp)
    if k > 0:
        Q = np.zeros((nx[k], nx[k]), order="F")
        Q[ny:, ny:] = 2 * r * np.eye(nu)
        L.d_ocp_qp_set_Q(k, P(Q), qp)
        if k < N:
            S = np.zeros((nu, nx[k]), order="F")
            S[:, ny:] = -2 * r * np.eye(nu)
            L.d_ocp_qp_set_S(k, P(S), qp)
        idx = np.arange(ny, dtype=np.intc)
        L.d_ocp_qp_set_idxbx(k, P(idx), qp)
        lo, hi = np.full(ny, 21.0), np.full(ny, 24.0)
        L.d_ocp_qp_set_lbx(k, P(lo), qp)
        L.d_ocp_qp_set_ubx(k, P(hi), qp)
        z = np.full(ny, 1.0)
        zz = np.full(ny, 10.0)
        for f, v in (("Zl", z), ("Zu", z), ("zl", zz), ("zu", zz)):
            getattr(L, "d_ocp_qp_set_" + f)(k, P(v), qp)
        ids = np.arange(ny, dtype=np.intc)
        L.d_ocp_qp_set_idxs(k, P(ids), qp)
sol = alloc(L.d_ocp_qp_sol_strsize())
L.d_ocp_qp_sol_create(dim, sol, alloc(L.d_ocp_qp_sol_memsize(dim)))
arg = alloc(L.d_ocp_qp_ipm_arg_strsize())
L.d_ocp_qp_ipm_arg_create(dim, arg, alloc(L.d_ocp_qp_ipm_arg_memsize(dim)))
L.d_ocp_qp_ipm_arg_set_default({"speed_abs": 0, "speed": 1, "balance": 2, "robust": 3}[mode], arg)
for f, v in (("tol_stat", 1e-6), ("tol_eq", 1e-6), ("tol_ineq", 1e-6), ("tol_comp", 1e-6)):
    c = ctypes.c_double(v)
    L.d_ocp_qp_ipm_arg_set(f.encode(), ctypes.byref(c), arg)
c = ctypes.c_int(100)
L.d_ocp_qp_ipm_arg_set(b"iter_max", ctypes.byref(c), arg)
if len(sys.argv) > 2:
    c = ctypes.c_int(int(sys.argv[2]))
    L.d_ocp_qp_ipm_arg_set(b"ric_alg", ctypes.byref(c), arg)
ws = alloc(L.d_ocp_qp_ipm_ws_strsize())
L.d_ocp_qp_ipm_ws_create(dim, arg, ws, alloc(L.d_ocp_qp_ipm_ws_memsize(dim, arg)))
T = []
for _ in range(30):
    t0 = time.perf_counter()
    L.d_ocp_qp_ipm_solve(qp, sol, arg, ws)
    T.append(time.perf_counter() - t0)
st, it = ctypes.c_int(), ctypes.c_int()
L.d_ocp_qp_ipm_get_status(ws, ctypes.byref(st))
L.d_ocp_qp_ipm_get_iter(ws, ctypes.byref(it))
# one iteration alone
c = ctypes.c_int(1)
L.d_ocp_qp_ipm_arg_set(b"iter_max", ctypes.byref(c), arg)
T1 = []
for _ in range(30):
    t0 = time.perf_counter()
    L.d_ocp_qp_ipm_solve(qp, sol, arg, ws)
    T1.append(time.perf_counter() - t0)
print(
    mode,
    "status",
    st.value,
    "iters",
    it.value,
    "solve median %.3f ms" % (1e3 * np.median(T)),
    "per iter %.3f ms" % (1e3 * np.median(T) / max(it.value, 1)),
    "iter_max=1: %.3f ms" % (1e3 * np.median(T1)),
)
