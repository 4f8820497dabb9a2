"""Built-in building-shaped ARX problems for demos, tests and benchmarks.

Zones are first-order thermal nodes coupled to their neighbours; inputs heat (or cool) zones;
disturbances are outdoor temperature (°C), solar gain (kW) and internal gains (kW). Time step
15 min; comfort band 21–24 °C occupied (08:00–18:00), 15–30 °C otherwise; time-of-use price.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qpmpc.arx import ARXModel
from qpmpc.problem import MPCProblem, StepData

__all__ = ["BuildingScenario", "building_problem"]

STEP_S = 900.0


@dataclass(frozen=True, eq=False)
class BuildingScenario:
    """A synthetic building: its ARX model, the MPC problem and its boundary signals."""

    problem: MPCProblem
    plant: ARXModel
    power_kw: NDArray[np.float64]  # (nu,) electric power per unit input
    seed: int

    def signals(self, k0: int, n: int) -> dict[str, NDArray[np.float64]]:
        """Boundary data for control steps ``k0 … k0+n-1`` (time-major)."""
        k = np.arange(k0, k0 + n)
        hour = (k * STEP_S / 3600.0) % 24.0
        occupied = (hour >= 8) & (hour < 18)
        t_out = 2.0 + 6.0 * np.sin(2 * np.pi * (hour - 9.0) / 24.0)
        solar = np.clip(np.sin(np.pi * (hour - 6.0) / 12.0), 0.0, None) * 1.5
        gains = np.where(occupied, 0.8, 0.1)
        price = np.where((hour >= 7) & (hour < 21), 0.30, 0.12)  # $/kWh
        return {
            "d": np.stack([t_out, solar, gains], axis=1),
            "price": price,
            "y_lo": np.where(occupied, 21.0, 15.0),
            "y_hi": np.where(occupied, 24.0, 30.0),
        }

    def step_data(
        self, k: int, y_past: NDArray[np.float64], u_past: NDArray[np.float64], d_past: NDArray[np.float64]
    ) -> StepData:
        """StepData of control step ``k`` (forecasts are exact)."""
        pb = self.problem
        N = pb.horizon
        sig = self.signals(k, N)
        c_u = sig["price"][:, None] * self.power_kw[None, :] * (STEP_S / 3600.0)
        ns = pb.ns
        return StepData(
            y_past=y_past, u_past=u_past, d_past=d_past, d_forecast=sig["d"], c_u=c_u,
            y_lo=np.repeat(sig["y_lo"][:, None], ns, axis=1), y_hi=np.repeat(sig["y_hi"][:, None], ns, axis=1),
        )

    def initial_history(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        m = self.plant
        y_past = np.full((m.p, m.ny), 19.0)
        u_past = np.zeros((max(m.q - 1, 1), m.nu))
        d_past = np.repeat(self.signals(-m.r + 1, max(m.r - 1, 0))["d"], 1, axis=0) if m.r > 1 else np.zeros((0, m.nd))
        return y_past, u_past, d_past

    def closed_loop(
        self, n_steps: int, policy: Callable[[StepData], ArrayLike], noise_k: float = 0.05
    ) -> Iterator[tuple[StepData, NDArray[np.float64]]]:
        """Yield ``(step data, applied input)`` of a closed loop where ``policy(data) -> u[0]``."""
        rng = np.random.default_rng(self.seed + 1)
        m = self.plant
        y_past, u_past, d_past = self.initial_history()
        for k in range(n_steps):
            data = self.step_data(k, y_past, u_past, d_past)
            u0 = np.asarray(policy(data), dtype=np.float64)
            d0 = np.asarray(data.d_forecast)[0]
            y1 = m.simulate(y_past, u_past, d_past, u0[None], d0[None])[0] + noise_k * rng.standard_normal(m.ny)
            y_past = np.vstack([y_past[1:], y1])
            u_past = np.vstack([u_past[1:], u0]) if m.q > 1 else u0[None]
            d_past = np.vstack([d_past[1:], d0]) if m.r > 1 else d_past
            yield data, u0


def building_problem(
    ny: int = 1,
    nu: int = 2,
    horizon: int = 10,
    *,
    seed: int = 0,
    lags: tuple[int, int, int] = (1, 1, 1),
    R_weight: float = 1e-3,
    gamma: float = 10.0,
    rho: float = 1.0,
) -> BuildingScenario:
    """Build a building-shaped MPC problem with ``ny`` zones and ``nu`` inputs.

    Examples
    --------
    >>> sc = building_problem(ny=1, nu=2, horizon=10)
    >>> sc.problem.ny, sc.problem.nu, sc.problem.horizon
    (1, 2, 10)
    """
    rng = np.random.default_rng(seed)
    p, q, r = lags
    nd = 3
    A = np.zeros((p, ny, ny))
    decay = rng.uniform(0.85, 0.95, ny)
    A[0] = np.diag(decay)
    for z in range(ny - 1):
        c = rng.uniform(0.01, 0.03)
        A[0, z, z + 1] = A[0, z + 1, z] = c
    A[0] -= np.diag(A[0].sum(axis=1) - decay)  # row sums = decay: loss to outdoor = 1 - decay
    for i in range(1, p):
        A[i] = np.diag(rng.uniform(0.0, 0.04, ny))
        A[0] -= A[i]
    loss = 1.0 - A.sum(axis=(0,)).sum(axis=1)
    B = np.zeros((q, ny, nu))
    owner = np.arange(nu) % ny
    gain = rng.uniform(1.5, 3.0, nu) * np.where(np.arange(nu) < max(ny, nu - 3), 1.0, -0.8)  # last inputs cool
    for i in range(nu):
        B[0, owner[i], i] = gain[i]
        if nu > ny and i >= nu - 3:  # AHU-like inputs act on every zone
            B[0, :, i] = gain[i] / ny
    for j in range(1, q):
        B[j] = 0.2 * B[0]
        B[0] *= 0.8
    C = np.zeros((r, ny, nd))
    C[0, :, 0] = loss
    C[0, :, 1] = rng.uniform(0.2, 0.6, ny)
    C[0, :, 2] = rng.uniform(0.3, 0.6, ny)
    model = ARXModel(A, B, C)
    power_kw = rng.uniform(1.0, 3.0, nu)
    problem = MPCProblem(
        model, horizon, soft_outputs=tuple(range(ny)), R=R_weight * np.eye(nu), gamma=gamma, rho=rho,
        u_min=0.0, u_max=1.0, y_lo=21.0, y_hi=24.0,
    )
    return BuildingScenario(problem, model, power_kw, seed)
