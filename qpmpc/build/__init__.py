r"""MPC problem → QP with a fixed sparsity pattern, and the per-step value updates.

Sparse form (default): variables stage by stage ``z = [u_0, y_1, s_0, u_1, y_2, s_1, …]``; the
ARX dynamics are equality rows. Condensed form: outputs eliminated through the prediction
``Y = Φ U + ψ`` (``Φ`` from the model, ``ψ`` the free response from the lag history and the
disturbance forecast), variables ``z = [u_0, s_0, u_1, s_1, …]``.

Rows are grouped stage by stage: dynamics (sparse form), input box, input rate, hard output
bounds, soft lower side ``y + s ≥ y_lo``, soft upper side ``y - s ≤ y_hi``, slack ``s ≥ 0``.
Rows exist only for bounds the :class:`~qpmpc.problem.MPCProblem` declares finite.

A receding-horizon step changes only ``q``, ``lower``, ``upper`` (and the objective offset);
a new model of the same shape (LTV, SQP) changes only the values of ``A`` (and of ``P`` in the
condensed form with tracking).

Modules, one responsibility each:

* :mod:`~qpmpc.build.layout` -- variable indices and constraint rows (:class:`Layout`);
* :mod:`~qpmpc.build.pattern` -- the sparsity patterns of ``A`` and ``P`` and their values per model;
* :mod:`~qpmpc.build.vectors` -- the per-step vectors by the direct formulas (:class:`StepVectors`);
* :mod:`~qpmpc.build.fastpath` -- the same vectors as one compiled affine map (the fast path);
* :mod:`~qpmpc.build.builder` -- :class:`QPBuilder`, which composes them.
"""

from __future__ import annotations

from qpmpc.build.builder import FastPath, QPBuilder, StepPath, build_qp
from qpmpc.build.layout import Form, Layout
from qpmpc.build.pattern import prediction_matrix
from qpmpc.build.vectors import StepVectors

__all__ = ["FastPath", "Form", "Layout", "QPBuilder", "StepPath", "StepVectors", "build_qp", "prediction_matrix"]

# the examples of the re-exported objects run with this module's doctests
__test__ = {"QPBuilder": QPBuilder, "build_qp": build_qp, "prediction_matrix": prediction_matrix}
