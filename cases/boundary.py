"""BOPTEST boundary data: weather, prices, emission factors, comfort bounds, gains, occupancy.

Reproduces BOPTEST's boundary-data pipeline (docs/boptest.md §2.3) from the data vendored in
``cases/data/<case>/``:

* **Weather reader curve** (what the weather station measures). For every ``.mos`` column an
  Akima spline through the hourly values in the file's own units, as Modelica's
  ``CombiTimeTable`` (``ContinuousDerivative``) computes it: divided differences
  ``d_i = (y_{i+1} - y_i)/(t_{i+1} - t_i)``, two extrapolated differences at each end
  (``2 d_1 - d_2`` ...), slopes ``c_i = (w1 d_{i-1} + w2 d_i)/(w1 + w2)`` with
  ``w1 = |d_{i+1} - d_i|``, ``w2 = |d_{i-1} - d_{i-2}|`` and ``(d_{i-1} + d_i)/2`` only when
  ``w1 + w2 == 0`` exactly (no tolerance: with floating-point noise in the differences this picks
  one side, which BOPTEST's outputs show, and which ``scipy``'s Akima with its relative tolerance
  does not reproduce); cubic Hermite between the knots, linear with the end slopes outside the table.
  The short-wave radiation columns (``HGloHor``, ``HDirNor``, ``HDifHor``) are shifted 1800 s earlier.
  The reader's limiters clip radiation, ``HHorIR``, ``winSpe``, ``ceiHei`` at 0, ``relHum``, ``nTot``,
  ``nOpa`` to [0, 1] and ``winDir`` to [0, 2 pi]. Conversions (after the spline): K = degC + 273.15,
  ``relHum`` % / 100, sky covers tenths / 10, ``winDir`` deg -> rad, ``pAtm`` = 101325 Pa. So a file
  starting after t = 0 (DRYCOLD, 3600 s) is linear over ``[0, t_first]`` (as BOPTEST's station
  outputs are). Derived quantities as the Modelica Buildings reader computes them:

  - ``TBlaSky = TDryBul * eps^(1/4)``, ``eps = (0.787 + 0.764 ln(TDewPoi/273.15))
    (1 + 0.0224 n - 0.0035 n^2 + 0.00028 n^3)``, n = opaque sky cover in tenths;
  - ``cloTim = t``; ``solTim = t - tz + lon * 43200/pi + E(t)``,
    ``E = 60 (9.87 sin 2B - 7.53 cos B - 1.5 sin B)``, ``B = pi ((t + 86400)/86400 - 81)/182``;
  - ``solDec = -asin(sin(23.45 deg) cos(2 pi (t + 10 d)/(365.25 d)))``,
    ``solHouAng = 2 pi solTim / 86400 - pi``,
    ``cos solZen = cos lat cos dec cos h + sin lat sin dec``, ``solAlt = pi/2 - solZen``;
  - ``TWetBul`` by adiabatic saturation at ``pAtm`` (Buildings ``TWetBul_TDryBulPhi``).

* **Forecast weather**: the curve sampled every 900 s (BOPTEST's ``weather.csv``), put on the
  internal grid (600 s bestest_air, 900 s multizone) by linear interpolation, then linearly
  interpolated again at the requested times. Both coincide at multiples of 1800 s.
* **Everything else** (prices, emissions, set points, CO2 limits, gains, occupancy): zero-order
  hold from the internal grid, ``v(t) = v_grid[floor(t / dt)]`` (a change exactly at t is
  visible at t).
* Times are seconds of the 365-day year. Forecast/KPI look-ups wrap as BOPTEST's data manager
  does (:func:`wrap_year`); the measured (reader) curve is periodic, ``t mod 31 536 000``.

Example
-------
>>> from cases.boundary import BoundaryData
>>> bd = BoundaryData.for_case("bestest_air")
>>> fc = bd.forecast(["TDryBul", "LowerSetp[1]"], t_now=0.0, horizon=7200.0, interval=3600.0)
>>> fc["time"], fc["LowerSetp[1]"]
([0, 3600, 7200], [288.15, 288.15, 288.15])
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicHermiteSpline

from cases.specs import DATA_DIR, WEATHER_POINTS, get_spec

__all__ = [
    "UNCERTAINTY_PARAMS",
    "BoundaryData",
    "YEAR_S",
    "ZohTable",
    "forecast_times",
    "mean_filter3",
    "solar_error",
    "temperature_error",
    "uncertain_forecast",
    "wrap_year",
]

YEAR_S = 31_536_000.0
WEATHER_SAMPLE_S = 900.0
_P_ATM = 101325.0
_SHORT_WAVE = ("HGloHor", "HDirNor", "HDifHor")
# the reader's limiter blocks (after unit conversion)
_LIMITS: dict[str, tuple[float, float]] = {
    "HGloHor": (0.0, np.inf), "HDirNor": (0.0, np.inf), "HDifHor": (0.0, np.inf),
    "HHorIR": (0.0, np.inf), "relHum": (0.0, 1.0), "nTot": (0.0, 1.0), "nOpa": (0.0, 1.0),
    "winSpe": (0.0, np.inf), "winDir": (0.0, 2 * math.pi), "ceiHei": (0.0, np.inf),
}
_MOS_POINT: dict[str, tuple[str, Callable[[np.ndarray], np.ndarray]]] = {
    "TDryBul": ("TDryBul_degC", lambda v: v + 273.15),
    "TDewPoi": ("TDewPoi_degC", lambda v: v + 273.15),
    "relHum": ("relHum_percent", lambda v: v / 100.0),
    "HHorIR": ("HHorIR_Wh_m2", lambda v: v),
    "HGloHor": ("HGloHor_Wh_m2", lambda v: v),
    "HDirNor": ("HDirNor_Wh_m2", lambda v: v),
    "HDifHor": ("HDifHor_Wh_m2", lambda v: v),
    "winDir": ("winDir_deg", np.deg2rad),
    "winSpe": ("winSpe_m_s", lambda v: v),
    "nTot": ("nTot_tenths", lambda v: v / 10.0),
    "nOpa": ("nOpa_tenths", lambda v: v / 10.0),
    "ceiHei": ("ceiHei_m", lambda v: v),
}


def forecast_times(t_now: float, horizon: float, interval: float) -> np.ndarray:
    """BOPTEST's forecast time vector ``int(numpy.arange(t, t + horizon + 0.1, interval))``."""
    return np.arange(t_now, t_now + horizon + 0.1, interval).astype(int)


# ----------------------------------------------------------------------------------------------
# psychrometrics (Modelica Buildings library formulas)
# ----------------------------------------------------------------------------------------------
def _p_sat_liquid(t_k: np.ndarray) -> np.ndarray:
    return 611.657 * np.exp(17.2799 - 4102.99 / (t_k - 35.719))


def _x_p_sat(p_sat: np.ndarray, p: float, phi: np.ndarray | float) -> np.ndarray:
    k = 0.621964713077499
    return phi * k / (k * phi + p / p_sat - phi)


def _wet_bulb(t_dry: np.ndarray, phi: np.ndarray, p: float = _P_ATM) -> np.ndarray:
    """Wet-bulb temperature (K): Buildings ``TWetBul_TDryBulPhi`` energy balance, by Newton.

    ``(Tw - Tr)((1-Xd) cpA + Xs' cpS + (Xd-Xs') cpW) = (Td - Tr)((1-Xd) cpA + Xd cpS)
    + (Xd - Xs') h_fg`` with ``Xs' = (1-Xd) Xs/(1-Xs)``, ``Xs = X(pSatLiq(Tw), p, 1)``,
    ``Xd = X(pSatLiq(Td), p, phi)``, Tr = 273.15 K.
    """
    cp_a, cp_s, cp_w, h_fg, t_ref = 1006.0, 1860.0, 4184.0, 2501014.5, 273.15
    t_dry = np.asarray(t_dry, dtype=float)
    x_d = _x_p_sat(_p_sat_liquid(t_dry), p, phi)
    rhs = (t_dry - t_ref) * ((1 - x_d) * cp_a + x_d * cp_s)

    def resid(tw: np.ndarray) -> np.ndarray:
        x_s = _x_p_sat(_p_sat_liquid(tw), p, 1.0)
        x_sr = (1 - x_d) * x_s / (1 - x_s)
        lhs = (tw - t_ref) * ((1 - x_d) * cp_a + x_sr * cp_s + (x_d - x_sr) * cp_w)
        return lhs - rhs - (x_d - x_sr) * h_fg

    tw = t_dry - 2.0
    for _ in range(60):
        r = resid(tw)
        step = r / ((resid(tw + 1e-6) - r) / 1e-6)
        tw = tw - step
        if np.max(np.abs(step)) < 1e-11:
            break
    return tw


def _modelica_akima_slopes(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Knot slopes of Modelica's Akima spline (``ModelicaStandardTables``), see module doc."""
    n = len(t)
    d = np.empty(n + 3)
    d[2:n + 1] = (y[1:] - y[:-1]) / (t[1:] - t[:-1])
    d[1] = 2.0 * d[2] - d[3]
    d[0] = 2.0 * d[1] - d[2]
    d[n + 1] = 2.0 * d[n] - d[n - 1]
    d[n + 2] = 2.0 * d[n + 1] - d[n]
    w1 = np.abs(d[3:n + 3] - d[2:n + 2])
    w2 = np.abs(d[1:n + 1] - d[0:n])
    w = w1 + w2
    degenerate = w == 0.0
    c = (w1 * d[1:n + 1] + w2 * d[2:n + 2]) / np.where(degenerate, 1.0, w)
    return np.where(degenerate, 0.5 * (d[1:n + 1] + d[2:n + 2]), c)


# ----------------------------------------------------------------------------------------------
# the data
# ----------------------------------------------------------------------------------------------
def wrap_year(times: np.ndarray) -> np.ndarray:
    """BOPTEST's year wrap of a look-up time vector (``data_manager.get_data``).

    ``n = t - floor(t_0 / year) * year`` relative to the year of the first time ``t_0``; times
    past that year's end (``n > year``) wrap once to ``n - year``. (So the end point of the year
    itself, 31 536 000 s, reads the grid's last row unless the request starts there.)
    """
    t = np.asarray(times, dtype=float)
    if t.size == 0:
        return t
    n = t - math.floor(float(t.flat[0]) / YEAR_S) * YEAR_S
    return np.where(n > YEAR_S, n - YEAR_S, n)


@dataclass(frozen=True)
class _ZohSeries:
    t: np.ndarray  # change-point times on the grid (s), ascending, t[0] = 0
    v: np.ndarray

    def __call__(self, times_norm: np.ndarray) -> np.ndarray:
        # last change point <= t (change points lie on the grid, so this equals the grid row at
        # floor(t / step)); clipped to the first/last row outside the year
        idx = np.searchsorted(self.t, times_norm, side="right") - 1
        return self.v[np.clip(idx, 0, len(self.v) - 1)]


class ZohTable:
    """Zero-order-hold boundary columns on a regular one-year grid, stored as change points.

    ``v(t) = v_grid[floor(t / grid_step)]`` (after :func:`wrap_year`): the value of the last grid
    row at or before ``t`` (BOPTEST's ``interp0`` on its internal grid).

    Parameters
    ----------
    grid_step_s : float
        Grid spacing (s).
    columns : mapping
        Name -> (change-point times on the grid (s), values).
    """

    def __init__(self, grid_step_s: float, columns: dict[str, tuple[np.ndarray, np.ndarray]]
                 ) -> None:
        self.grid_step_s = float(grid_step_s)
        self._cols = {k: _ZohSeries(np.asarray(t, float), np.asarray(v, float))
                      for k, (t, v) in columns.items()}

    @classmethod
    def from_npz(cls, path: Path | str) -> ZohTable:
        """Load a ``boundary_zoh.npz`` written by ``scripts/vendor_boptest.py``."""
        z = np.load(path)
        cols = {k[:-2]: (z[k], z[k[:-2] + ".v"]) for k in z.files if k.endswith(".t")}
        return cls(float(z["grid_step_s"]), cols)

    @property
    def names(self) -> tuple[str, ...]:
        """Column names."""
        return tuple(self._cols)

    def __contains__(self, name: object) -> bool:
        return name in self._cols

    def lookup_zoh(self, name: str, times: Sequence[float] | np.ndarray) -> np.ndarray:
        """Zero-order-hold values of column ``name`` at ``times`` (s, wrapped modulo a year)."""
        if name not in self._cols:
            raise ValueError(f"name: expected one of {sorted(self._cols)}, received {name!r}")
        return self._cols[name](wrap_year(np.asarray(times, dtype=float)))


class BoundaryData:
    """Boundary data of one BOPTEST test case on BOPTEST's internal one-year grid.

    Parameters
    ----------
    case : str
        Test-case name (see :func:`cases.specs.list_cases`).
    data_dir : Path, optional
        Folder with the vendored ``weather_mos.npz`` and ``boundary_zoh.npz``; default
        ``cases/data/<case>``.

    Attributes
    ----------
    grid_step_s : float
        Internal grid spacing (600 s bestest_air, 900 s multizone).
    point_names : tuple[str, ...]
        Every forecast point (BOPTEST's ``/forecast_points`` order).
    """

    def __init__(self, case: str, data_dir: Path | None = None) -> None:
        spec = get_spec(case)
        self.case = case
        d = Path(data_dir) if data_dir is not None else DATA_DIR / case
        self.zoh = ZohTable.from_npz(d / "boundary_zoh.npz")
        self.grid_step_s = self.zoh.grid_step_s
        m = np.load(d / "weather_mos.npz")
        self._mos = {k: np.asarray(m[k]) for k in m.files}
        self.latitude_rad = math.radians(float(self._mos["latitude_deg"]))
        self.longitude_rad = math.radians(float(self._mos["longitude_deg"]))
        self.timezone_s = float(self._mos["timezone_h"]) * 3600.0
        self._splines: dict[str, tuple[CubicHermiteSpline, np.ndarray, np.ndarray]] = {}
        self.point_names: tuple[str, ...] = tuple(spec.forecast_points)
        missing = [p for p in self.point_names if p not in self.zoh and p not in WEATHER_POINTS]
        if missing:  # data consistency
            raise RuntimeError(f"vendored boundary data of {case} lack {missing}")
        self._grid_cache: dict[str, np.ndarray] = {}
        self._grid_t = np.arange(0.0, YEAR_S + 1.0, self.grid_step_s)

    @classmethod
    @cache
    def for_case(cls, case: str) -> BoundaryData:
        """Shared (cached) instance for a test case; the object is read-only."""
        return cls(case)

    # ------------------------------------------------------------------ weather reader curve
    def _spline(self, point: str) -> tuple[CubicHermiteSpline, np.ndarray, np.ndarray]:
        """Modelica-Akima spline of a ``.mos`` column in its own units: (spline, knots, slopes)."""
        if point not in self._splines:
            col, _ = _MOS_POINT[point]
            shift = -1800.0 if point in _SHORT_WAVE else 0.0
            t = self._mos["time"] + shift
            v = np.asarray(self._mos[col], dtype=float)
            c = _modelica_akima_slopes(t, v)
            self._splines[point] = (CubicHermiteSpline(t, v, c), t, c)
        return self._splines[point]

    def _mos_curve(self, point: str, times: np.ndarray) -> np.ndarray:
        f, knots, slopes = self._spline(point)
        col, conv = _MOS_POINT[point]
        y = self._mos[col]
        # outside the table: linear extrapolation with the end slopes (what BOPTEST's reader
        # shows over DRYCOLD's [0, 3600 s) before its first row)
        out = np.where(times < knots[0], y[0] + slopes[0] * (times - knots[0]),
                       np.where(times > knots[-1], y[-1] + slopes[-1] * (times - knots[-1]),
                                f(np.clip(times, knots[0], knots[-1]))))
        out = np.asarray(conv(out), dtype=float)
        lo, hi = _LIMITS.get(point, (-np.inf, np.inf))
        return np.clip(out, lo, hi)

    def weather_measured(self, name: str, times: Sequence[float] | np.ndarray) -> np.ndarray:
        """Weather-station value (smooth reader curve) of a weather point at ``times`` (s).

        Parameters
        ----------
        name : str
            Weather forecast point, e.g. ``"TDryBul"`` (K) or ``"HGloHor"`` (W/m2).
        times : array_like
            Seconds of the year (wrapped modulo 365 days).

        Returns
        -------
        numpy.ndarray
            Values in BOPTEST units, shape of ``times``.
        """
        if name not in WEATHER_POINTS:
            raise ValueError(f"name: expected a weather point {WEATHER_POINTS}, received {name!r}")
        t = np.mod(np.asarray(times, dtype=float), YEAR_S)
        return self._weather_curve(name, t)

    def _weather_curve(self, name: str, t: np.ndarray) -> np.ndarray:
        if name in _MOS_POINT:
            return self._mos_curve(name, t)
        if name == "pAtm":
            return np.full_like(t, _P_ATM)
        if name == "lat":
            return np.full_like(t, self.latitude_rad)
        if name == "lon":
            return np.full_like(t, self.longitude_rad)
        if name == "cloTim":
            return t.copy()
        if name == "TBlaSky":
            t_dry = self._mos_curve("TDryBul", t)
            t_dew = self._mos_curve("TDewPoi", t)
            n = self._mos_curve("nOpa", t) * 10.0
            eps = (0.787 + 0.764 * np.log(t_dew / 273.15)) * (
                1 + 0.0224 * n - 0.0035 * n**2 + 0.00028 * n**3)
            return t_dry * eps**0.25
        if name == "TWetBul":
            return _wet_bulb(self._mos_curve("TDryBul", t), self._mos_curve("relHum", t))
        b = math.pi * ((t + 86400.0) / 86400.0 - 81.0) / 182.0
        sol_tim = (t - self.timezone_s + self.longitude_rad * 43200.0 / math.pi
                   + 60.0 * (9.87 * np.sin(2 * b) - 7.53 * np.cos(b) - 1.5 * np.sin(b)))
        if name == "solTim":
            return sol_tim
        hou = sol_tim * 2 * math.pi / 86400.0 - math.pi
        if name == "solHouAng":
            return hou
        dec = -np.arcsin(math.sin(math.radians(23.45))
                         * np.cos((t + 10 * 86400.0) * 2 * math.pi / (365.25 * 86400.0)))
        if name == "solDec":
            return dec
        lat = self.latitude_rad
        cos_zen = np.cos(lat) * np.cos(dec) * np.cos(hou) + np.sin(lat) * np.sin(dec)
        zen = np.arccos(np.clip(cos_zen, -1.0, 1.0))
        if name == "solZen":
            return zen
        if name == "solAlt":
            return math.pi / 2 - zen
        raise ValueError(f"name: expected a weather point {WEATHER_POINTS}, received {name!r}")

    # ------------------------------------------------------------------ internal grid
    def _weather_grid(self, name: str) -> np.ndarray:
        """Weather point on the internal grid (0 .. one year inclusive)."""
        if name not in self._grid_cache:
            samples_t = np.arange(0.0, YEAR_S + 1.0, WEATHER_SAMPLE_S)
            samples = self._weather_curve(name, samples_t)
            self._grid_cache[name] = np.interp(self._grid_t, samples_t, samples)
        return self._grid_cache[name]

    def _check_name(self, name: str) -> None:
        if name not in self.zoh and name not in WEATHER_POINTS:
            raise ValueError(
                f"name: expected a forecast point of {self.case}, received {name!r}")

    def lookup_zoh(self, name: str, times: Sequence[float] | np.ndarray) -> np.ndarray:
        """Zero-order-hold value of a non-weather point at ``times`` (s), as BOPTEST's KPIs use.

        ``v(t) = v_grid[floor(t / grid_step)]`` with BOPTEST's year wrap (:func:`wrap_year`).

        Examples
        --------
        >>> bd = BoundaryData.for_case("bestest_air")
        >>> bd.lookup_zoh("LowerSetp[1]", [28799.0, 28800.0]).tolist()
        [288.15, 294.15]
        """
        if name not in self.zoh:
            raise ValueError(
                f"name: expected a non-weather boundary point of {self.case} "
                f"{sorted(self.zoh.names)}, received {name!r}")
        return self.zoh.lookup_zoh(name, times)

    def lookup(self, name: str, times: Sequence[float] | np.ndarray) -> np.ndarray:
        """Forecast value of any point at ``times`` (weather linear, others zero-order hold)."""
        self._check_name(name)
        t = np.asarray(times, dtype=float)
        if name in self.zoh:
            return self.zoh.lookup_zoh(name, t)
        grid = self._weather_grid(name)
        return np.interp(wrap_year(t), self._grid_t, grid)

    def forecast(
        self, point_names: Sequence[str], t_now: float, horizon: float, interval: float
    ) -> dict[str, list[float]]:
        """Deterministic forecast exactly as BOPTEST's ``PUT /forecast`` payload.

        Parameters
        ----------
        point_names : sequence of str
            Forecast points (any order; unknown names raise ``ValueError``).
        t_now : float
            Current simulation time (s).
        horizon : float
            Horizon (s), >= 0.
        interval : float
            Interval (s), > 0.

        Returns
        -------
        dict
            ``{"time": [int, ...], <point>: [float, ...]}`` with the time vector
            ``int(numpy.arange(t_now, t_now + horizon + 0.1, interval))``.
        """
        if not (horizon >= 0):
            raise ValueError(f"horizon: expected >= 0, received {horizon!r}")
        if not (interval > 0):
            raise ValueError(f"interval: expected > 0, received {interval!r}")
        for p in point_names:
            self._check_name(p)
        times = forecast_times(float(t_now), float(horizon), float(interval))
        out: dict[str, list[float]] = {"time": [int(x) for x in times]}
        for p in point_names:
            out[p] = [float(x) for x in self.lookup(p, times.astype(float))]
        return out


# ----------------------------------------------------------------------------------------------
# uncertain forecasts (docs/boptest.md §1.5.7)
# ----------------------------------------------------------------------------------------------
#: ``forecast_uncertainty_params.json`` of BOPTEST: temperature AR(1) Gaussian (F0, K0, F, K, mu)
#: and solar AR(1) Laplace (ag0, bg0, phi, ag, bg) error parameters per level.
UNCERTAINTY_PARAMS: dict[str, dict[str, float]] = {
    "low": {"F0": 0.0, "K0": 0.6, "F": 0.92, "K": 0.4, "mu": 0.0,
            "ag0": 4.44, "bg0": 57.42, "phi": 0.62, "ag": 1.86, "bg": 45.64},
    "medium": {"F0": 0.15, "K0": 1.2, "F": 0.93, "K": 0.6, "mu": 0.0,
               "ag0": 15.02, "bg0": 122.6, "phi": 0.63, "ag": 4.44, "bg": 91.97},
    "high": {"F0": -0.58, "K0": 1.5, "F": 0.95, "K": 0.7, "mu": -0.015,
             "ag0": 32.09, "bg0": 119.94, "phi": 0.67, "ag": 10.63, "bg": 87.44},
}
_SOLAR_TRIES = 200


def temperature_error(level: str, n: int, rng: np.random.RandomState) -> np.ndarray:
    """AR(1) Gaussian hourly temperature error: ``e_0 ~ N(F0, K0)``, ``e_k ~ N(F e_{k-1} + mu, K)``.

    Drawn in BOPTEST's call order (``numpy.random.normal`` once per point).
    """
    prm = UNCERTAINTY_PARAMS[level]
    e = np.zeros(n)
    e[0] = rng.normal(prm["F0"], prm["K0"])
    for k in range(n - 1):
        e[k + 1] = rng.normal(e[k] * prm["F"] + prm["mu"], prm["K"])
    return e


def solar_error(level: str, n: int, rng: np.random.RandomState) -> np.ndarray:
    """AR(1) Laplace hourly GHI error: ``e_0 ~ L(ag0, bg0)``, ``e_k ~ L(phi e_{k-1} + ag, bg)``."""
    prm = UNCERTAINTY_PARAMS[level]
    e = np.zeros(n)
    e[0] = rng.laplace(prm["ag0"], prm["bg0"])
    for k in range(1, n):
        e[k] = rng.laplace(e[k - 1] * prm["phi"] + prm["ag"], prm["bg"])
    return e


def mean_filter3(data: np.ndarray) -> np.ndarray:
    """BOPTEST's 3-point moving mean of the interior non-zero points (ends untouched)."""
    out = np.array(data, dtype=float, copy=True)
    for i in range(1, len(data) - 1):
        if data[i] == 0:
            continue
        out[i] = (data[i - 1] + data[i] + data[i + 1]) / 3
    return out


def uncertain_forecast(
    point: str, level: str, deterministic: np.ndarray, horizon: float, seed: int | None,
    rng: np.random.RandomState | None = None,
) -> np.ndarray:
    """Hourly uncertain forecast of ``TDryBul`` or ``HGloHor`` (docs/boptest.md §1.5.7).

    ``forecast = deterministic - e`` at the hourly points ``t_h, t_h + 3600, ...`` (t_h = current
    time floored to the hour, ``len = int((horizon + 3600)/3600 + 1)``):

    * temperature: ``e_0 ~ N(F0, K0)``, ``e_k ~ N(F e_{k-1} + mu, K)``, one draw sequence seeded
      with ``seed``;
    * solar: ``e_0 ~ Laplace(ag0, bg0)``, ``e_k ~ Laplace(phi e_{k-1} + ag, bg)``, attempt i
      (i = 0..199) seeded with ``seed + i**2`` until no hour with deterministic > 50 W/m2 lies
      outside ``[0.2, 2] x deterministic``; then the 3-point mean filter of the interior
      non-zero points and clipping to ``[0.2, 2] x deterministic`` (night stays 0).

    ``numpy.random.RandomState(s)`` draws the same numbers as BOPTEST's
    ``numpy.random.seed(s)`` followed by ``numpy.random.normal`` / ``laplace``.

    Parameters
    ----------
    point : {"TDryBul", "HGloHor"}
    level : {"low", "medium", "high"}
    deterministic : numpy.ndarray
        Deterministic forecast at the hourly points.
    horizon : float
        Requested horizon (s); sets the error length.
    seed : int or None
        ``int(scenario seed + current time)``, or ``None`` for an unseeded draw.
    rng : numpy.random.RandomState, optional
        Generator used when ``seed`` is ``None`` (default: a fresh, entropy-seeded one).

    Returns
    -------
    numpy.ndarray
        Uncertain forecast at the hourly points (same shape as ``deterministic``).

    Examples
    --------
    >>> import numpy as np
    >>> det = np.full(4, 280.0)
    >>> a = uncertain_forecast("TDryBul", "low", det, 7200.0, seed=7)
    >>> bool(np.all(a == uncertain_forecast("TDryBul", "low", det, 7200.0, seed=7)))
    True
    """
    if level not in UNCERTAINTY_PARAMS:
        raise ValueError(f"level: expected one of {list(UNCERTAINTY_PARAMS)}, received {level!r}")
    if point not in ("TDryBul", "HGloHor"):
        raise ValueError(f"point: expected 'TDryBul' or 'HGloHor', received {point!r}")
    det = np.asarray(deterministic, dtype=float)
    n = int((horizon + 3600.0) / 3600.0 + 1)
    if det.shape != (n,):
        raise ValueError(f"deterministic: expected shape ({n},) for horizon {horizon}, "
                         f"received {det.shape}")
    unseeded = rng if rng is not None else np.random.RandomState()
    if point == "TDryBul":
        r = unseeded if seed is None else np.random.RandomState(seed)
        return det - temperature_error(level, n, r)
    day = np.where(det > 50)[0]
    fc = det
    for i in range(_SOLAR_TRIES):
        r = unseeded if seed is None else np.random.RandomState(seed + i * i)
        fc = det - solar_error(level, n, r)
        if not np.any((fc[day] > 2 * det[day]) | (fc[day] < 0.2 * det[day])):
            break
    return np.clip(mean_filter3(fc), 0.2 * det, 2 * det)
