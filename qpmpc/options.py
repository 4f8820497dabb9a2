"""One tolerance vocabulary, mapped onto each solver's own settings in one table.

========== ============= ====================== ========= ============= ===============
ours       osqp          clarabel               piqp      proxqp        daqp / highs
========== ============= ====================== ========= ============= ===============
eps_abs    eps_abs       tol_gap_abs, tol_feas  eps_abs   eps_abs+gap   (fixed) / dual/primal_feasibility_tolerance
eps_rel    eps_rel       tol_gap_rel            eps_rel   eps_rel       (fixed) / –
max_iter   max_iter      max_iter               max_iter  max_iter      iter_limit / (refused)
time_limit time_limit    time_limit             (refused) (refused)     time_limit / time_limit
verbose    verbose       verbose                verbose   verbose       – / output_flag
warm_start warm_starting (interior point: none) (none)    initial guess –
========== ============= ====================== ========= ============= ===============

An option a solver cannot honour (``max_iter`` on HiGHS, ``time_limit_s`` on PIQP, ProxQP,
SCS, ECOS) is refused with an :class:`~qpmpc.errors.OptionError` naming it, never dropped.
Settings outside this vocabulary go in ``SolverOptions.backend_options``, a mapping checked
against the backend's own setting names: a typo raises ``OptionError`` (a ``TypeError`` and a
``ProblemError``) naming the valid names.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from qpmpc.errors import OptionError, ProblemError

__all__ = ["SolverOptions", "TOLERANCE_TABLE", "native_settings"]


@dataclass(frozen=True)
class SolverOptions:
    """Solver settings in one vocabulary.

    Parameters
    ----------
    eps_abs, eps_rel : float
        Absolute and relative termination tolerances.
    max_iter : int or None
        Iteration cap (``None``: the backend's default).
    time_limit_s : float or None
        Wall-clock limit per solve in seconds (``None``: none).
    warm_start : bool
        Warm-start from the previous solution where the solver can.
    verbose : bool
        Let the solver print.
    backend_options : Mapping[str, Any]
        Native settings of the chosen backend, validated by name.

    Examples
    --------
    >>> SolverOptions(eps_abs=1e-6, backend_options={"polishing": True}).eps_abs
    1e-06
    """

    eps_abs: float = 1e-5
    eps_rel: float = 1e-5
    max_iter: int | None = None
    time_limit_s: float | None = None
    warm_start: bool = True
    verbose: bool = False
    backend_options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("eps_abs", "eps_rel"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < float("inf"):
                raise ProblemError(
                    f"{name}: expected a positive number, got {v!r}"
                    + (" (it must be finite)" if v == float("inf") else "")
                )
        if self.max_iter is not None and (
            isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int) or self.max_iter < 1
        ):
            raise ProblemError(f"max_iter: expected a positive integer or None, got {self.max_iter!r}")
        if self.time_limit_s is not None and not (isinstance(self.time_limit_s, (int, float))
                                                  and not isinstance(self.time_limit_s, bool)
                                                  and 0 < self.time_limit_s < float("inf")):
            raise ProblemError(f"time_limit_s: expected a positive number or None, got {self.time_limit_s!r}")
        if not isinstance(self.backend_options, Mapping):
            raise ProblemError(
                "backend_options: expected a mapping of setting name to value, "
                f"got {type(self.backend_options).__name__}"
            )
        object.__setattr__(self, "backend_options", MappingProxyType(dict(self.backend_options)))


#: our name -> native setting names, per solver (``None``: the solver has no such setting).
TOLERANCE_TABLE: Mapping[str, Mapping[str, tuple[str, ...] | None]] = MappingProxyType(
    {
        "osqp": {
            "eps_abs": ("eps_abs",),
            "eps_rel": ("eps_rel",),
            "max_iter": ("max_iter",),
            "time_limit_s": ("time_limit",),
            "verbose": ("verbose",),
            "warm_start": ("warm_starting",),
        },
        "clarabel": {
            "eps_abs": ("tol_gap_abs", "tol_feas"),
            "eps_rel": ("tol_gap_rel",),
            "max_iter": ("max_iter",),
            "time_limit_s": ("time_limit",),
            "verbose": ("verbose",),
            "warm_start": None,
        },
        "piqp": {
            "eps_abs": ("eps_abs",),
            "eps_rel": ("eps_rel",),
            "max_iter": ("max_iter",),
            "time_limit_s": None,
            "verbose": ("verbose",),
            "warm_start": None,
        },
        "proxqp": {
            "eps_abs": ("eps_abs", "eps_duality_gap_abs"),
            "eps_rel": ("eps_rel", "eps_duality_gap_rel"),
            "max_iter": ("max_iter",),
            "time_limit_s": None,
            "verbose": ("verbose",),
            "warm_start": None,
        },
        "daqp": {
            "eps_abs": None,
            "eps_rel": None,
            "max_iter": ("iter_limit",),
            "time_limit_s": ("time_limit",),
            "verbose": None,
            "warm_start": None,
        },
        "highs": {
            "eps_abs": ("dual_feasibility_tolerance", "primal_feasibility_tolerance"),
            "eps_rel": None,
            "max_iter": None,
            "time_limit_s": ("time_limit",),
            "verbose": ("output_flag",),
            "warm_start": None,
        },
        "scs": {
            "eps_abs": ("eps_abs",),
            "eps_rel": ("eps_rel",),
            "max_iter": ("max_iters",),
            "time_limit_s": None,
            "verbose": ("verbose",),
            "warm_start": None,
        },
        "ecos": {
            "eps_abs": ("abstol",),
            "eps_rel": ("reltol",),
            "max_iter": ("max_iters",),
            "time_limit_s": None,
            "verbose": ("verbose",),
            "warm_start": None,
        },
    }
)


#: options that mean something when set, and are refused where a solver has no such setting
_REFUSABLE = frozenset({"max_iter", "time_limit_s"})


def native_settings(
    solver: str, options: SolverOptions, valid_names: frozenset[str] | None = None
) -> dict[str, Any]:
    """Translate ``options`` into ``solver``'s own setting names.

    ``backend_options`` are added last (they win) after checking them against
    ``valid_names`` when the solver's names are known.

    Examples
    --------
    >>> native_settings("clarabel", SolverOptions(eps_abs=1e-7, eps_rel=1e-7, max_iter=50))["tol_feas"]
    1e-07
    """
    table = TOLERANCE_TABLE.get(solver)
    if table is None:
        raise ProblemError(f"solver: expected one of {sorted(TOLERANCE_TABLE)}, got {solver!r}")
    out: dict[str, Any] = {}
    for ours, natives in table.items():
        value = getattr(options, ours)
        if natives is None and value is not None and ours in _REFUSABLE:
            raise OptionError(f"{ours}: {solver} cannot honour it (no such setting); expected None, got {value!r}")
        if natives is None or value is None:
            continue
        if ours == "verbose" and solver == "highs":
            value = bool(value)
        for native in natives:
            out[native] = value
    if valid_names is not None:
        unknown = sorted(set(options.backend_options) - valid_names)
        if unknown:
            raise OptionError(
                f"backend_options: unknown {solver} setting(s) {unknown}; valid names: {sorted(valid_names)}"
            )
    if solver == "proxqp":
        out["check_duality_gap"] = True  # without it proxqp stops with objective errors ~1e-3 (measured)
    out.update(options.backend_options)
    return out
