"""Solver backends, loaded lazily by name.

========================= ==================================================================
name                      backend
========================= ==================================================================
``"osqp"``                native OSQP (ADMM), updates + warm start
``"clarabel"``            native Clarabel (interior point), in-place data updates
``"piqp"``                native PIQP (proximal interior point), in-place updates
``"daqp"``                native DAQP (dense dual active set), best with ``form="condensed"``
``"hpipm"``               HPIPM (stage-wise OCP), only when libhpipm loads; sparse form
``"qpsolvers:<solver>"``  any installed qpsolvers solver (a new solver per call)
========================= ==================================================================

cvxpy is not a QP backend here but an independent reference formulation:
:class:`qpmpc.reference.CvxpyReference`.
"""

from __future__ import annotations

import importlib.util

from qpmpc.backends.base import Backend
from qpmpc.errors import BackendNotFound, ProblemError
from qpmpc.options import SolverOptions

__all__ = ["Backend", "available_backends", "make_backend"]

_NATIVE = {"osqp": ("osqp", "osqp_", "OSQPBackend"), "clarabel": ("clarabel", "clarabel_", "ClarabelBackend"),
           "piqp": ("piqp", "piqp_", "PIQPBackend"), "daqp": ("daqp", "daqp_", "DAQPBackend")}


def available_backends() -> list[str]:
    """Names of installed backends (checked with ``find_spec``, nothing imported)."""
    names = [n for n, (mod, _, _) in _NATIVE.items() if importlib.util.find_spec(mod) is not None]
    if importlib.util.find_spec("qpsolvers") is not None:
        import qpsolvers

        names += [f"qpsolvers:{s}" for s in sorted(qpsolvers.available_solvers)]
    return names + _hpipm_names()


def make_backend(name: str, options: SolverOptions | None = None) -> Backend:
    """Return a fresh backend by name.

    Examples
    --------
    >>> make_backend("osqp").name
    'osqp'
    """
    if not isinstance(name, str):
        raise ProblemError(f"backend: expected a backend name such as 'osqp', got {type(name).__name__}")
    if name in _NATIVE:
        mod, file, cls = _NATIVE[name]
        if importlib.util.find_spec(mod) is None:
            raise BackendNotFound(
                f'backend {name!r} is not installed; install it with: pip install "qpmpc-buildings[{mod}]"'
            )
        module = importlib.import_module(f"qpmpc.backends.{file}")
        return getattr(module, cls)(options)
    if name == "hpipm":
        return _hpipm_backend(options)
    if name.startswith("qpsolvers:"):
        from qpmpc.backends.qpsolvers_ import QpsolversBackend

        return QpsolversBackend(name.split(":", 1)[1], options)
    raise ProblemError(f"backend: expected one of {sorted(_NATIVE)} or 'qpsolvers:<solver>', got {name!r}")


# --- hpipm: registered only when its compiled library loads (qpmpc/backends/hpipm_.py) ---------------
def _hpipm_names() -> list[str]:
    from qpmpc.backends import hpipm_

    return ["hpipm"] if hpipm_.available() else []


def _hpipm_backend(options: SolverOptions | None) -> Backend:
    from qpmpc.backends import hpipm_

    hpipm_.load_library()  # BackendNotFound naming scripts/build_hpipm.sh when it is not built
    return hpipm_.HPIPMBackend(options)
