"""What to generate: :class:`GenerationConfig` (validated, resolved against the case spec).

The generation protocol is described in :mod:`surrogates.data`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from surrogates.errors import SurrogateError

__all__ = ["GenerationConfig"]


@dataclass(frozen=True)
class GenerationConfig:
    """How to generate a dataset (frozen; validated against the case spec by :func:`generate_dataset`).

    Parameters
    ----------
    case : str
        BOPTEST test case (``cases.specs.get_spec``).
    n_trajectories : int
        ``K`` (paper: 120 for bestest_air, 600 for multizone_office_simple_air).
    n_steps : int
        ``T`` steps per trajectory (paper: 500, 1000).
    step_s : float, optional
        Control step; default the spec's.
    warmup_s : float
        Warmup under the baseline controller before each trajectory.
    hold_steps : tuple of int
        ``(min, max)`` steps each random input value is held (``(1, 1)``: a new value every step).
    fractions : tuple of float
        ``(train, val)`` fractions; the rest is test. Default ``(5/6, 1/12)``: 100/10/10 of 120.
    inputs, outputs, disturbances, extra_points : tuple of str, optional
        Signals; default the spec's ``control_inputs``, ``outputs``, ``disturbances`` and the comfort
        bound forecast points. ``disturbances`` are forecast points or derived clock signals
        (:data:`cases.clock.CLOCK_SIGNALS`: ``tod_sin``, ``tod_cos``, computed from each step's
        start time), e.g. ``spec.disturbances + ("tod_sin", "tod_cos")``.
    seed : int
        Master seed; trajectory ``k`` draws from ``numpy.random.default_rng([seed, k])``, so results
        do not depend on the executor or the order of completion.
    fixed_inputs : mapping of str to float, optional
        Case inputs (``…_u``, not among ``inputs``) overridden with a constant value at every
        step of every trajectory (after the warmup), e.g. ``{"hvac_oveAhu_yFan_u": 0.6}`` for a
        constant AHU fan speed. Stored as sorted ``(name, value)`` pairs and recorded in the
        dataset metadata; a controller using a model of these data must apply the same values.
    """

    case: str
    n_trajectories: int = 120
    n_steps: int = 500
    step_s: float | None = None
    warmup_s: float = 7 * 86400.0
    hold_steps: tuple[int, int] = (1, 1)
    fractions: tuple[float, float] = (5 / 6, 1 / 12)
    inputs: tuple[str, ...] | None = None
    outputs: tuple[str, ...] | None = None
    disturbances: tuple[str, ...] | None = None
    extra_points: tuple[str, ...] | None = None
    seed: int = 0
    fixed_inputs: Mapping[str, float] | tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        fixed = self.fixed_inputs
        try:
            pairs = fixed.items() if isinstance(fixed, Mapping) else fixed
            items = sorted((str(n), float(v)) for n, v in pairs)
        except (TypeError, ValueError):
            raise SurrogateError(
                f"fixed_inputs: expected a mapping of input names to numbers, received {fixed!r}"
            ) from None
        names = [n for n, _ in items]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise SurrogateError(f"fixed_inputs: expected distinct names, received {repeated} more than once")
        object.__setattr__(self, "fixed_inputs", tuple(items))
        for name in ("n_trajectories", "n_steps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise SurrogateError(f"{name}: expected an integer >= 1, received {v!r}")
        if self.step_s is not None and not (math.isfinite(self.step_s) and self.step_s > 0):
            raise SurrogateError(f"step_s: expected a positive number of seconds, received {self.step_s!r}")
        if not (math.isfinite(self.warmup_s) and self.warmup_s >= 0):
            raise SurrogateError(f"warmup_s: expected a non-negative number of seconds, received {self.warmup_s!r}")
        lo, hi = self.hold_steps
        if not (1 <= lo <= hi):
            raise SurrogateError(f"hold_steps: expected (min, max) with 1 <= min <= max, received {self.hold_steps!r}")
        ftr, fva = self.fractions
        if not (0 < ftr and 0 <= fva and ftr + fva <= 1):
            raise SurrogateError(
                f"fractions: expected (train, val) with train > 0 and train + val <= 1, received {self.fractions!r}"
            )

    def resolved(self) -> dict[str, Any]:
        """Plain dict with every default filled in from the case spec (validates signal names)."""
        from cases.clock import CLOCK_SIGNALS, disturbance_points
        from cases.specs import get_spec

        try:
            spec = get_spec(self.case)
        except ValueError as exc:
            raise SurrogateError(f"case: {exc}") from exc
        out = asdict(self)
        out["step_s"] = float(self.step_s if self.step_s is not None else spec.step_s)
        out["inputs"] = list(self.inputs if self.inputs is not None else spec.control_inputs)
        out["outputs"] = list(self.outputs if self.outputs is not None else spec.outputs)
        out["disturbances"] = list(self.disturbances if self.disturbances is not None else spec.disturbances)
        out["extra_points"] = list(self.extra_points if self.extra_points is not None else
                                   [c.lower_bound for c in spec.comfort] + [c.upper_bound for c in spec.comfort])
        dist_pool = disturbance_points(spec)
        for key, pool, what in (("inputs", spec.inputs, "inputs (…_u)"), ("outputs", spec.measurements, "measurements"),
                                ("disturbances", dist_pool, f"forecast points or clock signals {list(CLOCK_SIGNALS)}"),
                                ("extra_points", spec.forecast_points, "forecast points")):
            bad = [s for s in out[key] if s not in pool]
            if bad:
                raise SurrogateError(f"{key}: expected {what} of {self.case}, received unknown {bad}")
            repeated = sorted({s for s in out[key] if out[key].count(s) > 1})
            if repeated:
                raise SurrogateError(f"{key}: expected distinct names, received {repeated} more than once")
        out["bounds"] = {n: [spec.inputs[n].minimum, spec.inputs[n].maximum] for n in out["inputs"]}
        fixed_inputs = dict(self.fixed_inputs)
        out["fixed_inputs"] = fixed_inputs
        for n, v in fixed_inputs.items():
            if n not in spec.inputs:
                raise SurrogateError(f"fixed_inputs: expected inputs (…_u) of {self.case}, received unknown {n!r}")
            if n in out["inputs"]:
                raise SurrogateError(f"fixed_inputs: {n!r} is also a random input; expected an input not in inputs")
            lo, hi = spec.inputs[n].minimum, spec.inputs[n].maximum
            if not (math.isfinite(v) and lo <= v <= hi):
                raise SurrogateError(
                    f"fixed_inputs: expected {n} in [{lo}, {hi}] ({spec.inputs[n].unit}), received {v!r}"
                )
        units = {n: spec.inputs[n].unit for n in out["inputs"]}
        units.update({n: spec.measurements[n].unit for n in out["outputs"]})
        units.update({n: dist_pool[n].unit for n in out["disturbances"]})
        units.update({n: spec.forecast_points[n].unit for n in out["extra_points"]})
        out["units"] = units
        out["hold_steps"] = list(self.hold_steps)
        out["fractions"] = list(self.fractions)
        return out

    def start_times(self) -> NDArray[np.float64]:
        """Return ``(K,)`` start times (s of the year).

        The times are stratified over the days of the case's start window (``CaseSpec.start_window_s``,
        the whole year for BOPTEST) that fit a whole trajectory.
        """
        from cases.specs import get_spec

        step = self.resolved()["step_s"]
        duration = self.n_steps * step
        first, last = get_spec(self.case).start_window_s  # the case's season (default the whole year)
        first = max(float(first), self.warmup_s)
        span = max(float(last) - duration - first, 86400.0)
        rng = np.random.default_rng([int(self.seed), 2**31 - 1])
        xi = rng.uniform(size=self.n_trajectories)
        k = np.arange(self.n_trajectories)
        start = first + (k + xi) * span / self.n_trajectories
        return np.floor(start / step) * step

    def splits(self) -> tuple[str, ...]:
        """Train/val/test label of every trajectory (seeded permutation)."""
        K = self.n_trajectories
        n_tr = max(1, int(round(self.fractions[0] * K)))
        n_va = min(K - n_tr, int(round(self.fractions[1] * K)))
        labels = np.array(["test"] * K, dtype=object)
        perm = np.random.default_rng([int(self.seed), 2**31 - 2]).permutation(K)
        labels[perm[:n_tr]] = "train"
        labels[perm[n_tr:n_tr + n_va]] = "val"
        return tuple(str(s) for s in labels)
