r"""ARX models with lags on outputs, inputs and disturbances.

.. math::

    y[t+1] = \sum_{i<p} A_i\,y[t-i] + \sum_{j<q} B_j\,u[t-j] + \sum_{k<r} C_k\,d[t-k] + e

A time-varying (LTV) model has per-step coefficients ``A_i[t], B_j[t], C_k[t], e[t]``, stored
with a leading time axis of length ``N`` (the horizon).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpmpc._validate import as_array, to_float_array
from qpmpc.errors import ProblemError

__all__ = ["ARXModel"]


@dataclass(frozen=True, eq=False)
class ARXModel:
    """Linear ARX model, LTI or LTV.

    Parameters
    ----------
    A : array_like
        ``(p, ny, ny)`` output lag matrices (``A[i]`` multiplies ``y[t-i]``), or ``(N, p, ny, ny)``.
    B : array_like
        ``(q, ny, nu)`` input lag matrices (``B[j]`` multiplies ``u[t-j]``), or ``(N, q, ny, nu)``.
    C : array_like
        ``(r, ny, nd)`` disturbance lag matrices, or ``(N, r, ny, nd)``; ``nd`` may be 0.
    e : array_like, optional
        ``(ny,)`` offset, or ``(N, ny)``. Defaults to zero.

    Examples
    --------
    >>> m = ARXModel(A=[[[0.9]]], B=[[[0.1, -0.2]]], C=[[[0.05]]])
    >>> (m.ny, m.nu, m.nd, m.p, m.q, m.r, m.time_varying)
    (1, 2, 1, 1, 1, 1, False)
    """

    A: NDArray[np.float64]
    B: NDArray[np.float64]
    C: NDArray[np.float64]
    e: NDArray[np.float64] = cast("NDArray[np.float64]", None)  # zero after validation when not given

    if TYPE_CHECKING:
        # The fields hold validated float64 arrays; the constructor accepts array-likes. Type checkers see this
        # signature; at run time the dataclass generates the same one from the fields above (keep the two in step).
        def __init__(self, A: ArrayLike, B: ArrayLike, C: ArrayLike, e: ArrayLike | None = None) -> None: ...

    def __post_init__(self) -> None:
        A = to_float_array("A", self.A)
        ltv = A.ndim == 4
        if A.ndim not in (3, 4) or A.shape[-1] != A.shape[-2]:
            raise ProblemError(f"A: expected shape (p, ny, ny) or (N, p, ny, ny), got {A.shape}")
        lead = A.shape[:1] if ltv else ()
        ny = A.shape[-1]
        A = as_array("A", A, (*lead, None, ny, ny))
        B = to_float_array("B", self.B)
        if B.ndim != A.ndim:
            raise ProblemError(
                f"B: expected {A.ndim} dimensions like A ({'(N, q, ny, nu)' if ltv else '(q, ny, nu)'}), "
                f"got shape {B.shape}"
            )
        B = as_array("B", B, (*lead, None, ny, None))
        C = to_float_array("C", self.C)
        if C.ndim != A.ndim:
            raise ProblemError(
                f"C: expected {A.ndim} dimensions like A ({'(N, r, ny, nd)' if ltv else '(r, ny, nd)'}), "
                f"got shape {C.shape}"
            )
        C = as_array("C", C, (*lead, None, ny, None))
        for name, arr in (("A", A), ("B", B), ("C", C)):
            if arr.shape[-3] < 1:
                raise ProblemError(f"{name}: expected at least one lag (p, q, r >= 1), got {arr.shape[-3]}")
        if self.e is None:
            e = np.zeros((*lead, ny))
        else:
            e = as_array("e", self.e, (*lead, ny))
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "e", e)

    # sizes -----------------------------------------------------------------------------------
    @property
    def time_varying(self) -> bool:
        """True for an LTV model (leading time axis)."""
        return self.A.ndim == 4

    @property
    def ny(self) -> int:
        return int(self.A.shape[-1])

    @property
    def nu(self) -> int:
        return int(self.B.shape[-1])

    @property
    def nd(self) -> int:
        return int(self.C.shape[-1])

    @property
    def p(self) -> int:
        return int(self.A.shape[-3])

    @property
    def q(self) -> int:
        return int(self.B.shape[-3])

    @property
    def r(self) -> int:
        return int(self.C.shape[-3])

    @property
    def horizon(self) -> int | None:
        """Length of the time axis of an LTV model, ``None`` for LTI."""
        return int(self.A.shape[0]) if self.time_varying else None

    def at(self, t: int) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Coefficients ``(A, B, C, e)`` in effect at step ``t``."""
        if self.time_varying:
            return self.A[t], self.B[t], self.C[t], self.e[t]
        return self.A, self.B, self.C, self.e

    def as_ltv(self, horizon: int) -> ARXModel:
        """Return the same model with an explicit time axis of length ``horizon``."""
        if self.time_varying:
            return self

        def rep(a: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.repeat(a[None], horizon, axis=0)

        return ARXModel(rep(self.A), rep(self.B), rep(self.C), rep(self.e))

    def simulate(
        self,
        y_past: ArrayLike,
        u_past: ArrayLike,
        d_past: ArrayLike,
        u: ArrayLike,
        d: ArrayLike,
    ) -> NDArray[np.float64]:
        """Roll the model forward.

        Parameters
        ----------
        y_past : array_like
            ``(p, ny)`` chronological; the last row is ``y[0]``.
        u_past : array_like
            ``(max(q-1, 1), nu)`` chronological; the last row is ``u[-1]``.
        d_past : array_like
            ``(r-1, nd)`` chronological; the last row is ``d[-1]``.
        u, d : array_like
            ``(N, nu)`` inputs and ``(N, nd)`` disturbances ``u[0..N-1]``, ``d[0..N-1]``.

        Returns
        -------
        ndarray
            ``(N, ny)`` outputs ``y[1..N]``.
        """
        u = np.asarray(u, dtype=np.float64)
        N = u.shape[0]
        y_hist = list(np.asarray(y_past, dtype=np.float64).reshape(self.p, self.ny))
        u_hist = list(np.asarray(u_past, dtype=np.float64).reshape(-1, self.nu)[-(self.q - 1):]) if self.q > 1 else []
        d_hist = list(np.asarray(d_past, dtype=np.float64).reshape(self.r - 1, self.nd)) if self.r > 1 else []
        d = np.asarray(d, dtype=np.float64).reshape(N, self.nd)
        out = np.empty((N, self.ny))
        for t in range(N):
            A, B, C, e = self.at(t)
            u_hist.append(u[t])
            d_hist.append(d[t])
            y_next = e.copy()
            for i in range(self.p):
                y_next += A[i] @ y_hist[-1 - i]
            for j in range(self.q):
                y_next += B[j] @ u_hist[-1 - j]
            for k in range(self.r):
                y_next += C[k] @ d_hist[-1 - k]
            y_hist.append(y_next)
            out[t] = y_next
        return out
