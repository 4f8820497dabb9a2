r"""The canonical MPC problem (docs/design.md §3) and the per-step data of a receding horizon.

.. math::

    \min_{u, y, s}\; \sum_{t<N} c_u[t]^\top u[t] + c_y[t]^\top y[t+1]
        + (u[t]-u[t-1])^\top R\,(u[t]-u[t-1])
        + (y[t+1]-y_{ref}[t])^\top Q\,(y[t+1]-y_{ref}[t])
        + \gamma[t]^\top s[t] + \tfrac12 \rho^\top s[t]^2

subject to the ARX dynamics, ``u_min ≤ u[t] ≤ u_max`` (hard), optional
``du_min ≤ u[t]-u[t-1] ≤ du_max`` and ``y_min ≤ y[t+1] ≤ y_max`` (hard), and for each soft
output ``y_lo[t] - s[t] ≤ y[t+1] ≤ y_hi[t] + s[t]``, ``s[t] ≥ 0``. One slack serves both
sides, so ``γ·s`` equals the ReLU penalty ``γ(max(y_lo-y, 0) + max(y-y_hi, 0))``.

Which bounds are finite is fixed by the :class:`MPCProblem` (it fixes the QP's sparsity);
the :class:`StepData` of each step may change their values but not their finiteness.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpmpc._validate import as_array, broadcast_time, check_int, check_side, to_float_array
from qpmpc.arx import ARXModel
from qpmpc.errors import ProblemError
from qpmpc.prediction import Prediction

__all__ = ["MPCProblem", "StepData", "ResolvedStep"]

_INF = np.inf


def _unvalidated(v: float | None) -> NDArray[np.float64]:
    # A field's default before ``__post_init__`` replaces it by its validated array; the fields are declared as
    # what they hold after construction, the constructor's parameter types are in ``MPCProblem.__init__`` below.
    return cast("NDArray[np.float64]", v)


def _psd(name: str, M: NDArray[np.float64]) -> None:
    if not np.allclose(M, M.T, atol=1e-12 * max(1.0, float(np.abs(M).max(initial=0.0)))):
        raise ProblemError(f"{name}: expected a symmetric matrix, got an asymmetric one "
                           f"(max |M - Mᵀ| = {np.abs(M - M.T).max():.3g})")
    w = np.linalg.eigvalsh(M)
    if w.min(initial=0.0) < -1e-10 * max(1.0, abs(w).max(initial=0.0)):
        raise ProblemError(f"{name}: expected a positive semidefinite matrix, got smallest eigenvalue {w.min():.3g}")


@dataclass(frozen=True, eq=False)
class MPCProblem:
    """An MPC problem: model, horizon, weights and bounds (frozen, validated).

    Per-step arrays accept a scalar, an ``(n,)`` vector (constant over the horizon) or a
    time-major ``(N, n)`` array; they are stored as ``(N, n)``.

    Parameters
    ----------
    model : ARXModel
        Prediction model (LTI, or LTV with horizon ``N``).
    horizon : int
        ``N`` ≥ 1.
    soft_outputs : tuple of int
        Indices of outputs with slack-relaxed bounds (``ns`` of them).
    c_u, c_y : array_like
        Default linear costs (``(N, nu)``, ``(N, ny)``), e.g. price × power.
    R : array_like, optional
        ``(nu, nu)`` PSD move-suppression weight.
    Q : array_like, optional
        ``(ny, ny)`` or ``(N, ny, ny)`` PSD tracking weight (``y_ref`` then comes with each step).
    gamma, rho : array_like
        L1 and L2 slack weights, ``(N, ns)``; ``gamma ≥ 0``, ``rho ≥ 0``.
    u_min, u_max : array_like
        Hard input bounds ``(N, nu)``; ``±inf`` where absent.
    y_lo, y_hi : array_like
        Default soft bounds ``(N, ns)`` on the soft outputs; ``±inf`` where absent.
    y_min, y_max : array_like, optional
        Hard output bounds ``(N, ny)``.
    du_min, du_max : array_like, optional
        Hard input-rate bounds ``(N, nu)`` on ``u[t] - u[t-1]``.
    dense_coefficients : bool
        Reserve every coefficient of the model in the QP's sparsity pattern (needed when the
        values of an LTV model change and zeros may become non-zero, as in SQP). Default:
        True for LTV models, False for LTI models (only structural non-zeros).

    Examples
    --------
    >>> from qpmpc import ARXModel, MPCProblem
    >>> m = ARXModel(A=[[[0.9]]], B=[[[0.1, -0.2]]], C=[[[0.05]]])
    >>> pb = MPCProblem(m, horizon=10, soft_outputs=(0,), c_u=[1.0, 3.0], u_min=0.0, u_max=1.0,
    ...                 y_lo=21.0, y_hi=24.0)
    >>> pb.ns, pb.u_max.shape
    (1, (10, 2))
    """

    model: ARXModel
    horizon: int
    soft_outputs: tuple[int, ...] = ()
    c_u: NDArray[np.float64] = _unvalidated(0.0)
    c_y: NDArray[np.float64] = _unvalidated(0.0)
    R: NDArray[np.float64] = _unvalidated(None)
    Q: NDArray[np.float64] | None = None
    gamma: NDArray[np.float64] = _unvalidated(100.0)
    rho: NDArray[np.float64] = _unvalidated(1.0)
    u_min: NDArray[np.float64] = _unvalidated(-_INF)
    u_max: NDArray[np.float64] = _unvalidated(_INF)
    y_lo: NDArray[np.float64] = _unvalidated(-_INF)
    y_hi: NDArray[np.float64] = _unvalidated(_INF)
    y_min: NDArray[np.float64] | None = None
    y_max: NDArray[np.float64] | None = None
    du_min: NDArray[np.float64] | None = None
    du_max: NDArray[np.float64] | None = None
    dense_coefficients: bool = cast(bool, None)

    if TYPE_CHECKING:
        # After validation every per-step array is an ``(N, n)`` float64 array (``R`` is ``(nu, nu)``, ``Q``
        # ``(N, ny, ny)`` or None, a pair of optional hard bounds None where both are absent) and
        # ``dense_coefficients`` a bool; the constructor accepts array-likes. Type checkers see this signature;
        # at run time the dataclass generates the same one from the fields above (keep the two in step).
        _finite: dict[str, NDArray[np.bool_]] = field(init=False, repr=False)

        def __init__(
            self,
            model: ARXModel,
            horizon: int,
            soft_outputs: tuple[int, ...] = (),
            c_u: ArrayLike = 0.0,
            c_y: ArrayLike = 0.0,
            R: ArrayLike | None = None,
            Q: ArrayLike | None = None,
            gamma: ArrayLike = 100.0,
            rho: ArrayLike = 1.0,
            u_min: ArrayLike = -_INF,
            u_max: ArrayLike = _INF,
            y_lo: ArrayLike = -_INF,
            y_hi: ArrayLike = _INF,
            y_min: ArrayLike | None = None,
            y_max: ArrayLike | None = None,
            du_min: ArrayLike | None = None,
            du_max: ArrayLike | None = None,
            dense_coefficients: bool | None = None,
        ) -> None: ...

    def __post_init__(self) -> None:
        if not isinstance(self.model, ARXModel):
            raise ProblemError(f"model: expected an ARXModel, got {type(self.model).__name__}")
        N = check_int("horizon", self.horizon, 1)
        m = self.model
        if m.time_varying and m.horizon != N:
            raise ProblemError(f"model: expected an LTV model with horizon {N}, got one with {m.horizon} steps")
        try:
            soft = tuple(self.soft_outputs)
        except TypeError:
            raise ProblemError(f"soft_outputs: expected a tuple of output indices, got {self.soft_outputs!r} "
                               f"({type(self.soft_outputs).__name__})") from None
        for j in soft:
            if isinstance(j, bool) or not isinstance(j, (int, np.integer)) or not 0 <= j < m.ny:
                raise ProblemError(f"soft_outputs: expected output indices in [0, {m.ny}), got {soft}")
        if len(set(soft)) != len(soft):
            raise ProblemError(f"soft_outputs: expected distinct indices, got {soft}")
        ns = len(soft)
        if ns == 0:
            for name in ("y_lo", "y_hi"):
                v = getattr(self, name)
                if v is not None and np.size(v) and np.isfinite(to_float_array(name, v)).any():
                    raise ProblemError(f"{name}: comfort bounds given but soft_outputs is empty, so they would be "
                                       f"discarded; expected soft_outputs=(indices of the soft outputs,) or no {name}")
        def set_(k: str, v: object) -> None:
            object.__setattr__(self, k, v)

        set_("soft_outputs", tuple(int(j) for j in soft))
        set_("c_u", broadcast_time("c_u", self.c_u, N, m.nu))
        set_("c_y", broadcast_time("c_y", self.c_y, N, m.ny))
        R = np.zeros((m.nu, m.nu)) if self.R is None else as_array("R", self.R, (m.nu, m.nu))
        _psd("R", R)
        set_("R", R)
        if self.Q is not None:
            Q = np.asarray(self.Q, dtype=np.float64)
            if Q.ndim == 2:
                Q = np.broadcast_to(as_array("Q", Q, (m.ny, m.ny)), (N, m.ny, m.ny)).copy()
            else:
                Q = as_array("Q", Q, (N, m.ny, m.ny))
            for t in range(N):
                _psd(f"Q[{t}]", Q[t])
            set_("Q", Q)
        gamma = broadcast_time("gamma", self.gamma, N, ns)
        rho = broadcast_time("rho", self.rho, N, ns)
        if (gamma < 0).any() or (rho < 0).any():
            raise ProblemError(f"gamma/rho: expected non-negative slack weights, got min gamma {gamma.min(initial=0)}, "
                               f"min rho {rho.min(initial=0)}")
        set_("gamma", gamma)
        set_("rho", rho)
        pairs = (("u_min", "u_max", m.nu), ("y_lo", "y_hi", ns), ("y_min", "y_max", m.ny), ("du_min", "du_max", m.nu))
        for lo, hi, width in pairs:
            lv, hv = getattr(self, lo), getattr(self, hi)
            if lv is None and hv is None:
                continue
            lv = broadcast_time(lo, -_INF if lv is None else lv, N, width, allow_inf=True)
            hv = broadcast_time(hi, _INF if hv is None else hv, N, width, allow_inf=True)
            _check_order(lo, hi, lv, hv)
            check_side(lo, lv, True)
            check_side(hi, hv, False)
            set_(lo, lv)
            set_(hi, hv)
        if self.dense_coefficients is None:
            set_("dense_coefficients", m.time_varying)
        # finiteness masks of the bounds, used to check step data cheaply
        set_("_finite", {k: np.isfinite(getattr(self, k)) for k in ("u_min", "u_max", "y_lo", "y_hi")})

    @property
    def ns(self) -> int:
        """Number of soft-bounded outputs (slacks per step)."""
        return len(self.soft_outputs)

    @property
    def nu(self) -> int:
        return self.model.nu

    @property
    def ny(self) -> int:
        return self.model.ny

    @property
    def nd(self) -> int:
        return self.model.nd


def _check_order(lo: str, hi: str, lv: NDArray[np.float64], hv: NDArray[np.float64]) -> None:
    bad = lv > hv
    if bad.any():
        t, i = (int(v) for v in np.argwhere(bad)[0])
        raise ProblemError(f"{lo}/{hi}: expected {lo} <= {hi}, got {lo}[{t}, {i}]={lv[t, i]} > "
                           f"{hi}[{t}, {i}]={hv[t, i]}")


@dataclass(frozen=True, eq=False)
class StepData:
    """Data of one receding-horizon step.

    Parameters
    ----------
    y_past : array_like
        ``(p, ny)`` measured outputs, chronological; the last row is ``y[0]`` (now).
    u_past : array_like
        ``(max(q-1, 1), nu)`` applied inputs, chronological; the last row is ``u[-1]``, the
        last applied input (used by the move weight and rate bounds).
    d_forecast : array_like
        ``(N, nd)`` disturbance forecast ``d[0..N-1]``.
    d_past : array_like, optional
        ``(r-1, nd)`` past disturbances, chronological; the last row is ``d[-1]``. Required when the
        model has disturbance lags (``r > 1`` and ``nd > 0``): a missing history is an error, never zeros.
    c_u, c_y, y_lo, y_hi, u_min, u_max, y_ref, gamma : array_like, optional
        Per-step overrides of the problem's defaults (same shapes; ``y_ref`` is ``(N, ny)``).
    model : ARXModel or Prediction, optional
        A model with the same sizes and lags replacing the problem's (e.g. the LTV
        linearisation of an SQP iteration); only the values of the QP's matrices change.
        A :class:`~qpmpc.prediction.Prediction` (``Y = G U + ψ``) needs the condensed form.
    """

    y_past: ArrayLike
    u_past: ArrayLike
    d_forecast: ArrayLike
    d_past: ArrayLike | None = None
    c_u: ArrayLike | None = None
    c_y: ArrayLike | None = None
    y_lo: ArrayLike | None = None
    y_hi: ArrayLike | None = None
    u_min: ArrayLike | None = None
    u_max: ArrayLike | None = None
    y_ref: ArrayLike | None = None
    gamma: ArrayLike | None = None
    model: ARXModel | Prediction | None = None


@dataclass(frozen=True, eq=False)
class ResolvedStep:
    """StepData validated against a problem, with every array at full size."""

    y_past: NDArray[np.float64]
    u_past: NDArray[np.float64]
    d_past: NDArray[np.float64]
    d: NDArray[np.float64]
    c_u: NDArray[np.float64]
    c_y: NDArray[np.float64]
    y_lo: NDArray[np.float64]
    y_hi: NDArray[np.float64]
    u_min: NDArray[np.float64]
    u_max: NDArray[np.float64]
    y_ref: NDArray[np.float64] | None
    gamma: NDArray[np.float64]
    model: ARXModel | Prediction

    @property
    def u_prev(self) -> NDArray[np.float64]:
        """``u[-1]``, the last applied input."""
        return self.u_past[-1]

    @classmethod
    def from_data(cls, problem: MPCProblem, data: StepData) -> ResolvedStep:
        """Validate ``data`` against ``problem`` (shapes, finiteness pattern, order of bounds).

        Arrays already of the final shape and dtype take a fast path (a few numpy calls each);
        anything else goes through the general converters, which also write the messages.
        """
        if not isinstance(data, StepData):
            raise ProblemError(f"data: expected a StepData, got {type(data).__name__}")
        pb, m, N = problem, problem.model, problem.horizon

        def fixed(name: str, v: ArrayLike, shape: tuple[int, ...]) -> NDArray[np.float64]:
            # a finite sum means finite entries (an overflowing sum falls back to the full check)
            if type(v) is np.ndarray and v.dtype == np.float64 and v.shape == shape and math.isfinite(v.sum()):
                return v
            return as_array(name, v, shape)

        def timed(name: str, width: int, default: NDArray[np.float64], allow_inf: bool = False) -> NDArray[np.float64]:
            v = getattr(data, name)
            if v is None:
                return default
            if type(v) is np.ndarray and v.dtype == np.float64 and v.shape == (N, width):
                if allow_inf:
                    if (np.isfinite(v) == pb._finite[name]).all():  # noqa: SLF001
                        return v
                elif math.isfinite(v.sum()):
                    return v
            a = broadcast_time(name, v, N, width, allow_inf=allow_inf)
            if allow_inf:
                changed = np.isfinite(a) != np.isfinite(default)
                if changed.any():
                    t, i = (int(k) for k in np.argwhere(changed)[0])
                    want = "a finite value" if np.isfinite(default[t, i]) else "an infinite value"
                    raise ProblemError(
                        f"{name}[{t}, {i}]: expected {want} as in the MPCProblem (which bounds exist fixes the QP's "
                        f"sparsity; build a new solver to change it), got {a[t, i]}"
                    )
            return a

        y_past = fixed("y_past", data.y_past, (m.p, m.ny))
        u_past = fixed("u_past", data.u_past, (max(m.q - 1, 1), m.nu))
        if data.d_past is None and (m.r - 1) * m.nd:
            raise ProblemError(f"d_past: expected the past disturbances, shape ({m.r - 1}, {m.nd}) (the model has "
                               f"{m.r} disturbance lags), got None; pass zeros explicitly for a zero history")
        d_past = fixed("d_past", np.zeros((m.r - 1, m.nd)) if data.d_past is None else data.d_past, (m.r - 1, m.nd))
        d = fixed("d_forecast", data.d_forecast, (N, m.nd))
        bounds = {}
        for lo, hi, width in (("u_min", "u_max", m.nu), ("y_lo", "y_hi", pb.ns)):
            lv = timed(lo, width, getattr(pb, lo), True)
            hv = timed(hi, width, getattr(pb, hi), True)
            if (lv is not getattr(pb, lo) or hv is not getattr(pb, hi)) and (lv > hv).any():
                _check_order(lo, hi, lv, hv)
            if lv is not getattr(pb, lo) and width and lv.max() == _INF:
                check_side(lo, lv, True)
            if hv is not getattr(pb, hi) and width and hv.min() == -_INF:
                check_side(hi, hv, False)
            bounds[lo], bounds[hi] = lv, hv
        gamma = timed("gamma", pb.ns, pb.gamma)
        if data.gamma is not None and (gamma < 0).any():
            raise ProblemError(f"gamma: expected non-negative values, got min {gamma.min()}")
        if pb.ns == 0:
            for name in ("y_lo", "y_hi"):
                v = getattr(data, name)
                if v is not None and np.size(v) and np.isfinite(to_float_array(name, v)).any():
                    raise ProblemError(f"{name}: comfort bounds given but the problem has no soft outputs, so they "
                                       "would be discarded; expected None")
        y_ref = None
        if data.y_ref is not None and pb.Q is None:
            raise ProblemError("y_ref: given but the problem has no tracking weight Q, so it would be ignored; "
                               "expected None (or an MPCProblem with Q)")
        if data.y_ref is not None:
            y_ref = timed("y_ref", m.ny, np.zeros((N, m.ny)))
        elif pb.Q is not None:
            raise ProblemError("y_ref: expected an (N, ny) reference because the problem has a tracking weight Q, "
                               "got None")
        model = m if data.model is None or data.model is m else _check_model(pb, data.model)
        return cls(y_past, u_past, d_past, d, timed("c_u", m.nu, pb.c_u), timed("c_y", m.ny, pb.c_y),
                   bounds["y_lo"], bounds["y_hi"], bounds["u_min"], bounds["u_max"], y_ref, gamma, model)


def _check_model(pb: MPCProblem, new: ARXModel | Prediction) -> ARXModel | Prediction:
    if isinstance(new, Prediction):
        for attr in ("horizon", "ny", "nu"):
            want = getattr(pb, attr)
            if getattr(new, attr) != want:
                raise ProblemError(f"model.{attr}: expected {want} as in the MPCProblem, got {getattr(new, attr)}")
        return new
    if not isinstance(new, ARXModel):
        raise ProblemError(f"model: expected an ARXModel or a Prediction, got {type(new).__name__}")
    ref = pb.model
    for attr in ("ny", "nu", "nd", "p", "q", "r"):
        if getattr(new, attr) != getattr(ref, attr):
            raise ProblemError(f"model.{attr}: expected {getattr(ref, attr)} as in the MPCProblem, "
                               f"got {getattr(new, attr)}")
    if new.time_varying and new.horizon != pb.horizon:
        raise ProblemError(f"model: expected an LTV model with horizon {pb.horizon}, got {new.horizon} steps")
    if not pb.dense_coefficients:
        for name in ("A", "B"):
            new_arr = getattr(new, name)
            if new.time_varying:
                new_nz = np.abs(new_arr).reshape(-1, *new_arr.shape[-3:]).max(axis=0) != 0
            else:
                new_nz = new_arr != 0
            ref_arr = getattr(ref, name)
            ref_nz = (np.abs(ref_arr).max(axis=0) != 0) if ref.time_varying else ref_arr != 0
            if (new_nz & ~ref_nz).any():
                raise ProblemError(
                    f"model.{name}: a coefficient that is zero in the MPCProblem's model is non-zero here; "
                    "build the problem with dense_coefficients=True to reserve every coefficient in the QP"
                )
    return new
