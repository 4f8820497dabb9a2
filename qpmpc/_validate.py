"""Boundary validation helpers: every error names the field, the expected and the received value."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpmpc.errors import ProblemError


def _shape_str(shape: Sequence[int | None]) -> str:
    return "(" + ", ".join("?" if s is None else str(s) for s in shape) + (",)" if len(shape) == 1 else ")")


def _no_complex(name: str, value: ArrayLike) -> None:
    try:
        cplx = np.iscomplexobj(value) and bool(np.iscomplex(value).any())
    except (TypeError, ValueError):
        return  # not an array at all: the conversion that follows names the field
    if cplx:
        raise ProblemError(f"{name}: expected real numbers, got complex values (imaginary parts would be dropped)")


def to_float_array(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """``np.asarray(value, float)`` with a ProblemError naming the field on failure (complex data included)."""
    if not isinstance(value, np.ndarray) or value.dtype != np.float64:
        _no_complex(name, value)
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ProblemError(f"{name}: expected a numeric array, got {type(value).__name__} ({exc})") from None


def as_array(
    name: str,
    value: ArrayLike,
    shape: Sequence[int | None],
    *,
    allow_inf: bool = False,
    allow_nan: bool = False,
) -> NDArray[np.float64]:
    """Convert ``value`` to a float array of ``shape`` (``None`` = any length) or raise ProblemError."""
    if not isinstance(value, np.ndarray) or value.dtype != np.float64:
        _no_complex(name, value)
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ProblemError(
            f"{name}: expected a numeric array of shape {_shape_str(shape)}, got {type(value).__name__} ({exc})"
        ) from None
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        raise ProblemError(f"{name}: expected shape {_shape_str(shape)}, got {arr.shape}")
    if not allow_nan and np.isnan(arr).any():
        idx = tuple(int(i) for i in np.argwhere(np.isnan(arr))[0])
        raise ProblemError(f"{name}: expected finite values, got NaN at index {idx}")
    if not allow_inf and np.isinf(arr).any():
        idx = tuple(int(i) for i in np.argwhere(np.isinf(arr))[0])
        raise ProblemError(f"{name}: expected finite values, got {arr[idx]} at index {idx}")
    return arr


def broadcast_time(
    name: str, value: ArrayLike, horizon: int, width: int, *, allow_inf: bool = False
) -> NDArray[np.float64]:
    """Accept a scalar, a ``(width,)`` vector (constant over time) or a time-major ``(horizon, width)`` array."""
    arr = to_float_array(name, value) if not isinstance(value, np.ndarray) or np.iscomplexobj(value) else \
        value.astype(np.float64, copy=False)
    if arr.ndim == 0:
        arr = np.full((horizon, width), float(arr))
    elif arr.ndim == 1:
        if arr.shape != (width,):
            raise ProblemError(
                f"{name}: expected a scalar, shape ({width},) (constant over time) or time-major "
                f"({horizon}, {width}), got {arr.shape}"
            )
        arr = as_array(name, arr, (width,), allow_inf=allow_inf)
        arr = np.broadcast_to(arr, (horizon, width))
    else:
        arr = as_array(name, arr, (horizon, width), allow_inf=allow_inf)
    out = np.array(arr, dtype=np.float64)
    as_array(name, out, (horizon, width), allow_inf=allow_inf)
    return out


def check_side(name: str, value: NDArray[np.float64], lower: bool) -> None:
    """Check the infinite sides: a lower bound may be ``-inf`` (absent) but not ``+inf``, an upper bound the reverse."""
    bad = value == (np.inf if lower else -np.inf)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        want, got = ("a number or -inf (no bound)", "+inf") if lower else ("a number or +inf (no bound)", "-inf")
        raise ProblemError(f"{name}{list(idx)}: expected {want}, got {got} (no point could satisfy it)")


def check_int(name: str, value: object, minimum: int) -> int:
    """Return ``value`` as an int ≥ ``minimum`` or raise ProblemError."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ProblemError(f"{name}: expected an integer >= {minimum}, got {value!r} ({type(value).__name__})")
    if value < minimum:
        raise ProblemError(f"{name}: expected an integer >= {minimum}, got {value}")
    return int(value)
