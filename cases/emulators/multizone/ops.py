"""Element-wise operations of the ``multizone_office_simple_air`` equations.

They work on one building (floats) or on a batch (``(B,)`` arrays).
"""

from __future__ import annotations

import functools
import math

import numpy as np


# The controller/HVAC equations (controls, hvac, plant) are written once against one of two
# operation sets: Python floats (one building) or numpy arrays with a leading batch dimension
# (MultizoneBatch). Both give the same IEEE results element by element; a "where" evaluates both
# branches, so a division whose result a guard discards must not raise on floats (``div``).
class _FloatOps:
    """Operations on Python floats and bools (one building)."""

    batched = False

    @staticmethod
    def where(c, a, b):
        return a if c else b

    @staticmethod
    def clip(v, lo, hi):
        return lo if v < lo else (hi if v > hi else v)

    @staticmethod
    def minimum(v, hi):
        return hi if v > hi else v

    @staticmethod
    def maximum(v, lo):
        return lo if v < lo else v

    @staticmethod
    def max5(vals):
        return max(vals)

    @staticmethod
    def min5(vals):
        return min(vals)

    @staticmethod
    def div(a, b):
        return a / b if b != 0.0 else 0.0

    sqrt = staticmethod(math.sqrt)
    exp = staticmethod(math.exp)

    @staticmethod
    def sqrt_pos(v):
        return math.sqrt(v) if v > 0.0 else 0.0

    @staticmethod
    def pow2(v):
        return v * v

    @staticmethod
    def take(table, i):
        return table[i]


class _ArrayOps:
    """The same operations on ``(B,)`` numpy arrays (evaluated under ``np.errstate``)."""

    batched = True
    where = staticmethod(np.where)

    @staticmethod
    def clip(v, lo, hi):
        return np.minimum(np.maximum(v, lo), hi)

    minimum = staticmethod(np.minimum)
    maximum = staticmethod(np.maximum)

    @staticmethod
    def max5(vals):
        return functools.reduce(np.maximum, vals)

    @staticmethod
    def min5(vals):
        return functools.reduce(np.minimum, vals)

    @staticmethod
    def div(a, b):
        return a / b

    sqrt = staticmethod(np.sqrt)

    @staticmethod
    def exp(v):
        # libm's exp per element, as for floats: numpy's SIMD exp may differ from it in the last bit
        return np.fromiter(map(math.exp, v.ravel().tolist()), float, v.size).reshape(v.shape)

    @staticmethod
    def sqrt_pos(v):
        return np.where(v > 0.0, np.sqrt(v), 0.0)

    @staticmethod
    def pow2(v):
        return v * v

    @staticmethod
    def take(table, i):
        return np.asarray(table)[i]
