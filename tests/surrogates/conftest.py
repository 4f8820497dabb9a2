"""Tiny datasets and models for the surrogate tests (seconds, not minutes)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="torch not installed (extra: torch)")

from surrogates import Surrogate, SurrogateConfig, TrainConfig, TrajectoryDataset  # noqa: E402 (after importorskip)

TINY = {"hidden": 12, "layers": 2, "enc_layers": 1, "dec_layers": 1, "lstm_hidden": 6}


def synthetic_dataset(K: int = 5, T: int = 40, seed: int = 0) -> TrajectoryDataset:
    """A nonlinear 2-output, 2-input, 1-disturbance system with physical-looking offsets."""
    rng = np.random.default_rng(seed)
    u = rng.uniform([285.0, 0.0], [313.0, 1.0], size=(K, T, 2))
    d = 270.0 + 10.0 * rng.normal(size=(K, T, 1))
    y = np.zeros((K, T + 1, 2))
    y[:, 0] = [293.0, 100.0]
    for t in range(T):
        temp = y[:, t, 0]
        y[:, t + 1, 0] = temp + 0.05 * u[:, t, 1] * (u[:, t, 0] - temp) + 0.01 * (d[:, t, 0] - temp)
        y[:, t + 1, 1] = 500.0 * u[:, t, 1] ** 2 + 2.0 * np.abs(u[:, t, 0] - temp)
    split = ("train",) * (K - 2) + ("val", "test")
    return TrajectoryDataset(y, u, d, np.arange(T + 1)[None].repeat(K, 0) * 900.0, split,
                             ("T", "P"), ("TSup", "fan"), ("TOut",), {"T": "K", "P": "W"})


@pytest.fixture(scope="session")
def tiny_ds() -> TrajectoryDataset:
    return synthetic_dataset()


@pytest.fixture(scope="session")
def fitted(tiny_ds: TrajectoryDataset) -> dict[str, Surrogate]:
    out = {}
    for kind in ("linear", "mlp", "lstm"):
        delta = True if kind == "linear" else (True, False)  # per-output increments: T as a state, P algebraic
        cfg = SurrogateConfig(kind, lags=(2, 3, 2), seed=1, predict_delta=delta, **TINY)
        out[kind] = Surrogate(cfg).fit(
            tiny_ds, TrainConfig(epochs=3, batch_size=64, progress=False, closed_form=kind == "linear")
        )
    return out


def history(ds: TrajectoryDataset, k: int, t: int, lags: tuple[int, int, int], N: int) -> tuple[np.ndarray, ...]:
    """``(y_past, u_past, d_past, u, d)`` of trajectory ``k`` at time ``t``."""
    p, q, r = lags
    return (ds.y[k, t - p + 1:t + 1], ds.u[k, t - q + 1:t], ds.d[k, t - r + 1:t], ds.u[k, t:t + N], ds.d[k, t:t + N])
