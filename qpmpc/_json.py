"""Plain JSON values of nested results (one helper for every JSON file the project writes)."""

from __future__ import annotations

import math
from typing import Any

__all__ = ["jsonable"]


def jsonable(value: Any, *, finite: bool = True) -> Any:
    """``value`` as plain JSON data: dicts (str keys), lists, str, bool, int, float, ``None``.

    Tuples become lists, numpy scalars and arrays (anything with ``tolist``) Python values and
    lists, any other object its ``str``.

    Parameters
    ----------
    value : Any
        Nested containers of results.
    finite : bool
        Non-finite floats become ``None`` (strict JSON); ``False`` keeps them (``json`` then
        writes ``NaN``/``Infinity``).

    Returns
    -------
    Any

    Examples
    --------
    >>> import numpy as np
    >>> jsonable({"a": (np.float64(1.5), float("inf")), 2: np.arange(2)})
    {'a': [1.5, None], '2': [0, 1]}
    """
    if isinstance(value, dict):
        return {str(k): jsonable(v, finite=finite) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v, finite=finite) for v in value]
    if value is None or isinstance(value, (str, bool, int)):
        return value
    if isinstance(value, float):
        return float(value) if math.isfinite(value) or not finite else None
    if hasattr(value, "tolist"):
        return jsonable(value.tolist(), finite=finite)
    return str(value)
