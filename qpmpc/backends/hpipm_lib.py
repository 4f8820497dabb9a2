"""HPIPM's shared libraries through ctypes: where they are found, the functions used, memory and stage buffers.

Part of the ``hpipm`` backend (:mod:`qpmpc.backends.hpipm_`); nothing here is loaded before that backend is asked for.
"""

from __future__ import annotations

import ctypes
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpmpc.errors import BackendNotFound

__all__ = ["available", "library_dirs", "load_library"]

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
