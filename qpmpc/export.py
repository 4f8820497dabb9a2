"""Use our QPs without our solvers: qpsolvers problems and qpbenchmark-style ``.npz`` files.

``l ≤ Az ≤ u`` becomes ``Gz ≤ h`` (finite upper sides, then negated finite lower sides) and
``A_eq z = b`` (equality rows). Files hold dense arrays under qpsolvers' keys
(``P, q, G, h, A, b, lb, ub``) so that ``qpsolvers.Problem.load`` reads them back:
qpsolvers' own ``Problem.save`` drops sparse matrices.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.sparse as sp

from qpmpc.backends._rows import equality_rows
from qpmpc.backends.base import import_optional
from qpmpc.qp import QP

if TYPE_CHECKING:
    import qpsolvers

__all__ = ["inequality_form", "save_qp", "save_qp_sequence", "to_qpsolvers_problem"]


def inequality_form(qp: QP) -> dict[str, Any]:
    """``P`` (full symmetric), ``q``, ``G``, ``h``, ``A``, ``b`` (sparse CSC, ``None`` if empty).

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> qp = QP(sp.csc_matrix(np.eye(1)), np.zeros(1), sp.csc_matrix(np.eye(1)), np.array([-1.0]), np.array([2.0]))
    >>> f = inequality_form(qp); f["h"].tolist()
    [2.0, 1.0]
    """
    eq = equality_rows(qp)
    up = np.flatnonzero(~eq & np.isfinite(qp.upper))
    lo = np.flatnonzero(~eq & np.isfinite(qp.lower))
    Acsr = qp.A.tocsr()
    G = sp.vstack([Acsr[up], -Acsr[lo]]).tocsc() if up.size + lo.size else None
    h = np.concatenate([qp.upper[up], -qp.lower[lo]]) if G is not None else None
    eqi = np.flatnonzero(eq)
    A = Acsr[eqi].tocsc() if eqi.size else None
    b = qp.lower[eqi] if eqi.size else None
    return {"P": qp.full_P(), "q": qp.q.copy(), "G": G, "h": h, "A": A, "b": b}


def to_qpsolvers_problem(qp: QP, *, dense: bool = False) -> qpsolvers.Problem:
    """Return a ``qpsolvers.Problem`` of the same QP (sparse, or dense for dense solvers).

    Note that ``Problem`` has no constant term: add ``qp.offset`` to its objective.
    """
    qpsolvers = import_optional("qpsolvers", "qpsolvers")
    f = inequality_form(qp)
    if dense:
        f = {k: (v.toarray() if sp.issparse(v) else v) for k, v in f.items()}
    return qpsolvers.Problem(f["P"], f["q"], f["G"], f["h"], f["A"], f["b"])


def save_qp(qp: QP, file: str | Path) -> Path:
    """Write ``qp`` as a qpbenchmark/qpsolvers ``.npz`` (dense arrays, absent parts as ``None``)."""
    f = inequality_form(qp)
    arrays = {k: (v.toarray() if sp.issparse(v) else (np.array(None) if v is None else v)) for k, v in f.items()}
    arrays["lb"] = np.array(None)
    arrays["ub"] = np.array(None)
    path = Path(file)
    if path.suffix != ".npz":
        path = path.with_suffix(".npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    # numpy's stub types the ``**kwds`` expansion against the keyword ``allow_pickle: bool``; the keys here are
    # the array names P, q, G, h, A, b, lb, ub
    np.savez(path, **arrays)  # type: ignore[arg-type]
    return path


def save_qp_sequence(qps: Iterable[QP], folder: str | Path, prefix: str) -> list[Path]:
    """Save consecutive QPs of a closed loop as ``<folder>/<prefix>_<k:04d>.npz``.

    Examples
    --------
    >>> import tempfile, numpy as np, scipy.sparse as sp
    >>> qp = QP(sp.csc_matrix(np.eye(1)), np.zeros(1), sp.csc_matrix(np.eye(1)), np.zeros(1), np.ones(1))
    >>> [p.name for p in save_qp_sequence([qp, qp], tempfile.mkdtemp(), "S1")]
    ['S1_0000.npz', 'S1_0001.npz']
    """
    return [save_qp(qp, Path(folder) / f"{prefix}_{k:04d}") for k, qp in enumerate(qps)]
