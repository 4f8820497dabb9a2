"""BOPTEST test cases: specs, KPI calculator, embedded emulators, REST client and server."""

from __future__ import annotations

from cases.interface import BoptestError, BoptestWarning, Emulator

__all__ = ["BoptestError", "BoptestWarning", "Emulator"]
