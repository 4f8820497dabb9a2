"""Keep a planner where its model was trained: an input trust region from the data's support.

A learned surrogate is only right where its training data are. An optimiser that is free to
move anywhere in the actuators' box finds the places where the surrogate's extrapolation is
favourable (a heat gain for free, a power that goes negative) and drives the plan there: the
plan is optimal for the model and wrong for the building. :class:`InputTrustRegion` is the box
of the inputs the data visited (optionally trimmed to quantiles, optionally padded), and
:class:`TrustRegionPlanner` wraps any planner (:class:`~qpmpc.MPCSolver`,
:class:`~qpmpc.SQPSolver`, a baseline) so that every step's input bounds are the problem's
hard box intersected with the region: the region is projected onto the hard box, so the
intersection is never empty and the physical limits always win.

Example
-------
>>> import numpy as np
>>> from qpmpc import ARXModel, MPCProblem, MPCSolver, StepData
>>> region = InputTrustRegion.from_data(np.random.default_rng(0).uniform(0.4, 0.6, (200, 1)))
>>> m = ARXModel(A=[[[0.9]]], B=[[[0.5]]], C=np.zeros((1, 1, 0)))
>>> pb = MPCProblem(m, horizon=4, c_u=1.0, u_min=0.0, u_max=1.0)
>>> plan = TrustRegionPlanner(MPCSolver(pb), region).solve(StepData([[20.0]], [[0.5]], np.zeros((4, 0))))
>>> bool(region.contains(plan.u)), round(float(plan.u.min()), 2)
(True, 0.4)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpmpc.errors import ProblemError
from qpmpc.problem import MPCProblem, StepData

__all__ = ["InputTrustRegion", "TrustRegionPlanner"]


@dataclass(frozen=True)
class InputTrustRegion:
    """A box ``lower ≤ u ≤ upper`` of the inputs (frozen).

    Parameters
    ----------
    lower, upper : array_like
        ``(nu,)`` finite bounds, ``lower ≤ upper``.
    """

    lower: NDArray[np.float64]
    upper: NDArray[np.float64]

    def __post_init__(self) -> None:
        lo = np.asarray(self.lower, dtype=np.float64).reshape(-1)
        hi = np.asarray(self.upper, dtype=np.float64).reshape(-1)
        if lo.shape != hi.shape or lo.size == 0:
            raise ProblemError(f"lower, upper: expected two (nu,) arrays of one size, got shapes {lo.shape} and "
                               f"{hi.shape}")
        if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            raise ProblemError(f"lower, upper: expected finite bounds, got {lo.tolist()} and {hi.tolist()}")
        if (lo > hi).any():
            i = int(np.argmax(lo > hi))
            raise ProblemError(f"lower[{i}]: expected at most upper[{i}] = {hi[i]}, got {lo[i]}")
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    @property
    def nu(self) -> int:
        return int(self.lower.size)

    @classmethod
    def from_data(cls, u: ArrayLike, *, quantile: float = 0.0, pad: float = 0.0) -> InputTrustRegion:
        """Return the box of the inputs ``u`` of a training set.

        Parameters
        ----------
        u : array_like
            ``(..., nu)`` inputs (e.g. a ``TrajectoryDataset``'s ``u`` of shape ``(K, T, nu)``); NaN
            entries are ignored.
        quantile : float
            Trim each input to its ``[q, 1-q]`` quantiles (``0``: the full range), in ``[0, 0.5)``.
        pad : float
            Widen each side by this share of the range (``≥ 0``).
        """
        a = np.asarray(u, dtype=np.float64)
        if a.ndim < 1 or a.shape[-1] == 0:
            raise ProblemError(f"u: expected an (..., nu) array of inputs, got shape {a.shape}")
        flat = a.reshape(-1, a.shape[-1])
        if not np.isfinite(flat).any(axis=0).all():
            raise ProblemError("u: expected at least one finite value of every input")
        if isinstance(quantile, bool) or not isinstance(quantile, (int, float)) or not 0.0 <= quantile < 0.5:
            raise ProblemError(f"quantile: expected a number in [0, 0.5), got {quantile!r}")
        if isinstance(pad, bool) or not isinstance(pad, (int, float)) or not (np.isfinite(pad) and pad >= 0):
            raise ProblemError(f"pad: expected a non-negative finite share of the range, got {pad!r}")
        lo = np.nanquantile(flat, quantile, axis=0)
        hi = np.nanquantile(flat, 1.0 - quantile, axis=0)
        w = hi - lo
        return cls(lo - pad * w, hi + pad * w)

    def contains(self, u: ArrayLike, tol: float = 1e-6) -> bool:
        """Whether every row of ``u (..., nu)`` lies in the box (within ``tol`` of the range)."""
        return self.excess(u) <= tol

    def excess(self, u: ArrayLike) -> float:
        """Return the largest distance of ``u (..., nu)`` outside the box (a share of each input's range; 0 inside)."""
        a = np.asarray(u, dtype=np.float64)
        if a.shape[-1:] != (self.nu,):
            raise ProblemError(f"u: expected (..., {self.nu}) inputs, got shape {a.shape}")
        w = np.maximum(self.upper - self.lower, 1e-12)
        out = np.maximum(self.lower - a, 0.0) + np.maximum(a - self.upper, 0.0)
        return float(np.max(out / w, initial=0.0))

    def restrict(self, data: StepData, problem: MPCProblem) -> StepData:
        """Return ``data`` with its input bounds intersected with the region.

        The step's bounds are ``data.u_min/u_max`` (default the problem's); the region is projected onto
        them first, so the result is never empty and never outside the hard box.
        """
        if problem.nu != self.nu:
            raise ProblemError(f"problem: expected {self.nu} inputs as the trust region, got {problem.nu}")
        N = problem.horizon
        lo = np.broadcast_to(np.asarray(problem.u_min if data.u_min is None else data.u_min, dtype=np.float64),
                             (N, self.nu))
        hi = np.broadcast_to(np.asarray(problem.u_max if data.u_max is None else data.u_max, dtype=np.float64),
                             (N, self.nu))
        if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            raise ProblemError("problem: expected a finite input box (u_min, u_max) to restrict; a trust region "
                               "cannot add bounds an MPCProblem does not have (they fix the QP's sparsity)")
        new_lo = np.clip(self.lower, lo, hi)
        new_hi = np.clip(self.upper, lo, hi)
        return dataclasses.replace(data, u_min=new_lo, u_max=new_hi)


class TrustRegionPlanner:
    """A planner whose every step is restricted to an :class:`InputTrustRegion`.

    It has the planner contract (``problem``, ``solve(data, u_init=None)``), so it goes wherever the
    wrapped planner goes (:class:`~qpmpc.MPCController`, the closed loop).

    Parameters
    ----------
    planner : Planner
        Anything with ``problem`` (an :class:`~qpmpc.MPCProblem` with a finite input box) and ``solve``.
    region : InputTrustRegion
    """

    def __init__(self, planner: Any, region: InputTrustRegion) -> None:
        problem = getattr(planner, "problem", None)
        if not isinstance(problem, MPCProblem) or not callable(getattr(planner, "solve", None)):
            raise ProblemError(f"planner: expected a planner with problem and solve(), got {type(planner).__name__}")
        if not isinstance(region, InputTrustRegion):
            raise ProblemError(f"region: expected an InputTrustRegion, got {type(region).__name__}")
        if region.nu != problem.nu:
            raise ProblemError(f"region: expected {problem.nu} inputs as the planner's problem, got {region.nu}")
        if not (np.isfinite(problem.u_min).all() and np.isfinite(problem.u_max).all()):
            raise ProblemError("planner: expected a problem with a finite input box (u_min, u_max) to restrict")
        self.planner, self.region = planner, region

    @property
    def problem(self) -> MPCProblem:
        problem: MPCProblem = self.planner.problem
        return problem

    def solve(self, data: StepData, u_init: NDArray[np.float64] | None = None) -> Any:
        """Solve ``data`` restricted to the region (``u_init`` is clipped into it)."""
        d = self.region.restrict(data, self.problem)
        if u_init is None:
            return self.planner.solve(d)
        ui = np.clip(np.asarray(u_init, dtype=np.float64), d.u_min, d.u_max)
        return self.planner.solve(d, ui)
