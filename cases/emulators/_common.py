"""Pieces shared by the embedded emulators' physics: calibrated defaults and the weather cache."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from cases.boundary import BoundaryData
from cases.emulators.base import SAMPLE_S

__all__ = ["WeatherCache", "calibrated_values"]

def calibrated_values(path: Path, priors: Mapping[str, float]) -> dict[str, float]:
    """Calibrated values from a ``params.json`` over the priors (the priors if the file is absent)."""
    out = dict(priors)
    if path.exists():
        with path.open() as fh:
            stored = json.load(fh)["params"]
        out.update({k: float(v) for k, v in stored.items() if k in out})
    return out


class WeatherCache:
    """Weather-station curves on the 30-s grid, evaluated one day at a time and cached."""

    BLOCK_S = 86400.0
    MAX_BLOCKS = 4

    def __init__(self, boundary: BoundaryData, names: tuple[str, ...]) -> None:
        self.boundary = boundary
        self.names = names
        self._blocks: dict[int, dict[str, np.ndarray]] = {}

    def _block(self, b: int) -> dict[str, np.ndarray]:
        hit = self._blocks.get(b)
        if hit is None:
            if len(self._blocks) >= self.MAX_BLOCKS:  # drop the oldest day (runs are chronological)
                del self._blocks[next(iter(self._blocks))]
            t = b * self.BLOCK_S + np.arange(int(self.BLOCK_S / SAMPLE_S) + 1) * SAMPLE_S
            hit = {k: self.boundary.weather_measured(k, t) for k in self.names}
            self._blocks[b] = hit
        return hit

    def at(self, times: np.ndarray) -> dict[str, np.ndarray]:
        """Weather at ``times`` (s); grid-aligned times come from the cache."""
        idx = times / SAMPLE_S
        ridx = np.rint(idx)
        per = int(self.BLOCK_S / SAMPLE_S)
        if times.size and np.all(np.abs(idx - ridx) < 1e-9):
            ri = ridx.astype(np.int64)
            b0, b1 = int(ri[0] // per), int(ri[-1] // per)
            if b0 == b1 or (b1 == b0 + 1 and ri[-1] % per == 0):
                blk = self._block(b0)
                j = ri - b0 * per
                return {k: v[j] for k, v in blk.items()}
            out = {k: np.empty(times.size) for k in self.names}
            for b in range(b0, b1 + 1):
                sel = (ri // per) == b
                if np.any(sel):
                    blk = self._block(b)
                    j = ri[sel] - b * per
                    for k in self.names:
                        out[k][sel] = blk[k][j]
            return out
        return {k: self.boundary.weather_measured(k, times) for k in self.names}
