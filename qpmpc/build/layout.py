"""Where each MPC quantity lives in the QP: variable indices and constraint rows.

Variables go stage by stage, ``z = [u_0, y_1, s_0, u_1, y_2, s_1, …]`` in the sparse form and
``z = [u_0, s_0, u_1, s_1, …]`` in the condensed form. Rows are grouped stage by stage in the
order of :data:`FAMILIES`, and a row exists only for a bound the problem declares finite.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from qpmpc.problem import MPCProblem

__all__ = ["FAMILIES", "Form", "Layout", "make_layout", "row_masks"]

Form = Literal["sparse", "condensed"]
#: Constraint families, in their order within a stage.
FAMILIES = ("dynamics", "input_box", "input_rate", "output_hard", "soft_lower", "soft_upper", "slack")


@dataclass(frozen=True, eq=False)
class Layout:
    """Where each MPC quantity lives in the QP.

    Attributes
    ----------
    form : {"sparse", "condensed"}
    u_idx, y_idx, s_idx : ndarray of int
        ``(N, nu)``, ``(N, ny)`` (``None`` in the condensed form) and ``(N, ns)`` indices into ``z``.
    rows : Mapping[str, ndarray]
        Row indices of each constraint family (``dynamics``, ``input_box``, ``input_rate``,
        ``output_hard``, ``soft_lower``, ``soft_upper``, ``slack``), in time-major order.
    n, m : int
        Numbers of variables and rows.
    """

    form: Form
    u_idx: NDArray[np.int64]
    y_idx: NDArray[np.int64] | None
    s_idx: NDArray[np.int64]
    rows: Mapping[str, NDArray[np.int64]]
    n: int
    m: int


def row_masks(problem: MPCProblem, form: Form) -> dict[str, NDArray[np.bool_]]:
    """Which rows exist: one ``(N, width)`` boolean mask per constraint family.

    Parameters
    ----------
    problem : MPCProblem
    form : {"sparse", "condensed"}
        The dynamics rows exist in the sparse form only.

    Returns
    -------
    dict
        Family name → mask; ``mask[t, i]`` is True when stage ``t`` has the row of entry ``i``.
    """
    pb, fin = problem, np.isfinite
    N, nu, ny, ns = pb.horizon, pb.nu, pb.ny, pb.ns
    return {
        "input_box": fin(pb.u_min) | fin(pb.u_max),
        # validation sets both sides of a bound pair or neither
        "input_rate": (fin(pb.du_min) | fin(pb.du_max)) if pb.du_min is not None and pb.du_max is not None
        else np.zeros((N, nu), bool),
        "output_hard": (fin(pb.y_min) | fin(pb.y_max)) if pb.y_min is not None and pb.y_max is not None
        else np.zeros((N, ny), bool),
        "soft_lower": fin(pb.y_lo),
        "soft_upper": fin(pb.y_hi),
        "slack": np.ones((N, ns), bool),
        "dynamics": np.full((N, ny), form == "sparse"),
    }


def make_layout(problem: MPCProblem, form: Form, masks: Mapping[str, NDArray[np.bool_]]) -> Layout:
    """Variable indices stage by stage and the rows of every family (from :func:`row_masks`).

    Parameters
    ----------
    problem : MPCProblem
    form : {"sparse", "condensed"}
    masks : Mapping[str, ndarray]
        The rows that exist, as returned by :func:`row_masks`.

    Returns
    -------
    Layout
    """
    N, nu, ny, ns = problem.horizon, problem.nu, problem.ny, problem.ns
    y_idx: NDArray[np.int64] | None
    if form == "sparse":
        w = nu + ny + ns
        base = np.arange(N)[:, None] * w
        u_idx = base + np.arange(nu)
        y_idx = base + nu + np.arange(ny)
        s_idx = base + nu + ny + np.arange(ns)
    else:
        w = nu + ns
        base = np.arange(N)[:, None] * w
        u_idx = base + np.arange(nu)
        y_idx = None
        s_idx = base + nu + np.arange(ns)
    rows: dict[str, list[int]] = {f: [] for f in FAMILIES}
    r = 0
    for t in range(N):
        for f in FAMILIES:
            k = int(masks[f][t].sum())
            rows[f].extend(range(r, r + k))
            r += k
    frozen = {f: np.asarray(v, dtype=np.int64) for f, v in rows.items()}
    return Layout(form, u_idx, y_idx, s_idx, MappingProxyType(frozen), N * w, r)
