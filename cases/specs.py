"""Test-case specifications of the BOPTEST cases ``bestest_air`` and ``multizone_office_simple_air``.

A :class:`CaseSpec` is built from BOPTEST's own metadata vendored in ``cases/data/<case>/``
(``config.json``, ``days.json``, ``kpis.json`` and the exact ``/inputs``, ``/measurements``,
``/forecast_points`` payloads) plus what the MPC drives (docs/design.md, "The cases").

Further cases (your own building) join through :mod:`cases.registry`: :func:`get_spec` and
:func:`list_cases` read the two built-in cases and every registered one.

Example
-------
>>> from cases.specs import get_spec, list_cases
>>> list_cases()
('bestest_air', 'multizone_office_simple_air')
>>> spec = get_spec("bestest_air")
>>> spec.area_m2, spec.step_s, spec.days["peak_heat_day"]
(48.0, 3600.0, 341)
>>> spec.control_inputs
('fcu_oveTSup_u', 'fcu_oveFan_u')
>>> spec.comfort[0].lower_bound, spec.comfort[0].upper_bound
('LowerSetp[1]', 'UpperSetp[1]')
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from types import MappingProxyType
from typing import Any

__all__ = [
    "CaseSpec",
    "ComfortSignal",
    "InputSpec",
    "PointSpec",
    "DATA_DIR",
    "WEATHER_POINTS",
    "get_spec",
    "list_cases",
    "YEAR_S",
]

#: Seconds of a (non-leap) simulation year: times are seconds since 1 January 00:00.
YEAR_S = 365 * 86400.0

DATA_DIR = Path(__file__).resolve().parent / "data"

#: The 23 weather forecast points (linearly interpolated by BOPTEST, docs/boptest.md §1.5.7).
WEATHER_POINTS: tuple[str, ...] = (
    "TDryBul", "TDewPoi", "TWetBul", "TBlaSky", "relHum", "pAtm", "HGloHor", "HDirNor", "HDifHor",
    "HHorIR", "winSpe", "winDir", "nTot", "nOpa", "ceiHei", "lat", "lon", "cloTim", "solTim",
    "solZen", "solAlt", "solDec", "solHouAng",
)

_CASES: tuple[str, ...] = ("bestest_air", "multizone_office_simple_air")
_MZ_ZONES: tuple[str, ...] = ("cor", "eas", "nor", "sou", "wes")


@dataclass(frozen=True)
class InputSpec:
    """A BOPTEST control input ``<stem>_u`` (its partner is ``<stem>_activate``).

    Attributes
    ----------
    name : str
        ``<stem>_u``.
    unit : str
        BOPTEST unit string (``"K"``, ``"1"``, ``"Pa"``).
    minimum, maximum : float
        Bounds; ``advance`` clips to ``[minimum, maximum]``.
    description : str
        BOPTEST description.
    """

    name: str
    unit: str
    minimum: float
    maximum: float
    description: str

    @property
    def stem(self) -> str:
        """Name without the ``_u`` suffix."""
        return self.name[:-2]

    @property
    def activate(self) -> str:
        """Name of the ``_activate`` partner."""
        return self.stem + "_activate"


@dataclass(frozen=True)
class PointSpec:
    """A measurement (``_y``) or forecast point: name, unit and description."""

    name: str
    unit: str
    description: str


@dataclass(frozen=True)
class ComfortSignal:
    """A comfort-constrained output and the forecast points giving its bounds.

    Attributes
    ----------
    zone : str
        BOPTEST zone id (``"1"``, ``"cor"``...).
    measurement : str
        Zone temperature measurement (K).
    lower_bound, upper_bound : str
        Forecast points of the comfort band (``LowerSetp[z]``, ``UpperSetp[z]``, K).
    co2_measurement : str or None
        Zone CO2 measurement (ppm), bounded above by ``co2_upper_bound``; ``None`` for a case
        without CO2 (a registered case may have none).
    co2_upper_bound : str or None
        Forecast point ``UpperCO2[z]`` (ppm), ``None`` without CO2.
    """

    zone: str
    measurement: str
    lower_bound: str
    upper_bound: str
    co2_measurement: str | None = None
    co2_upper_bound: str | None = None


@dataclass(frozen=True)
class CaseSpec:
    """Specification of one BOPTEST test case (frozen; built by :func:`get_spec`).

    Attributes
    ----------
    name : str
        BOPTEST test-case name.
    area_m2 : float
        Floor area used to normalise KPIs (``config.json``).
    step_s : float
        Default control step (s).
    start_time_s, warmup_period_s : float
        ``config.json`` defaults used by ``select`` (both 0).
    days : Mapping[str, int]
        Scenario ``time_period`` -> day of year (``days.json``).
    inputs : Mapping[str, InputSpec]
        Every ``_u`` input (BOPTEST order).
    inputs_payload, measurements_payload, forecast_points_payload : Mapping
        BOPTEST's exact ``/inputs``, ``/measurements``, ``/forecast_points`` payloads.
    measurements : Mapping[str, PointSpec]
        Every measurement.
    forecast_points : Mapping[str, PointSpec]
        Every forecast point (BOPTEST key order).
    kpi_signals : Mapping[str, tuple[str, ...]]
        ``kpis.json``: source label -> measurement names.
    control_inputs : tuple[str, ...]
        ``_u`` inputs the MPC drives (docs/design.md §7).
    power_signals : Mapping[str, tuple[str, ...]]
        Priced power measurements (W) by source (``ElectricPower``, ``GasPower``).
    comfort : tuple[ComfortSignal, ...]
        Per zone: temperature/CO2 measurements and their bound forecast points.
    weather_prefix : str
        Prefix of the weather-station measurements (``zon_weaSta_`` or ``weaSta_``).
    outputs : tuple[str, ...]
        Default MPC outputs ``y``: zone temperatures, priced powers, plus (multizone) the AHU
        supply-air temperature the paper bounds.
    disturbances : tuple[str, ...]
        Default disturbance forecast points ``d``: TDryBul, the three short-wave radiation
        components, and per zone the internal gains and occupancy.  A model may also take the
        derived clock signals ``tod_sin``, ``tod_cos`` (:mod:`cases.clock`), which are computed
        from the simulation time rather than read as forecast points.
    output_bounds : Mapping[str, tuple[float, float]]
        Constant bounds of non-comfort outputs (K), e.g. multizone ``hvac_reaAhu_TSup_y`` in
        [5, 20] degC as in the paper; comfort bounds come from the forecast points instead.
    price_points : Mapping[str, Mapping[str, str]]
        Power source -> electricity price scenario (``constant``, ``dynamic``,
        ``highly_dynamic``) -> forecast point of its price (currency/kWh); read through
        :meth:`price_point`. BOPTEST's: ``PriceElectricPower<Scenario>``, ``Price<Source>``.
    start_window_s : tuple of float
        ``(first, last)`` times (s of the year) within which data-generation trajectories and
        closed loops without a scenario ``time_period`` run (a season); the whole year for the
        BOPTEST cases.
    emulator : str or None
        ``"module:factory"`` of the case's emulator factory (a registered case from a case
        file); ``None`` for the built-in cases (:func:`cases.emulators.make_emulator`).
    """

    name: str
    area_m2: float
    step_s: float
    start_time_s: float
    warmup_period_s: float
    days: Mapping[str, int]
    inputs: Mapping[str, InputSpec]
    measurements: Mapping[str, PointSpec]
    forecast_points: Mapping[str, PointSpec]
    inputs_payload: Mapping[str, Mapping[str, Any]]
    measurements_payload: Mapping[str, Mapping[str, Any]]
    forecast_points_payload: Mapping[str, Mapping[str, Any]]
    kpi_signals: Mapping[str, tuple[str, ...]]
    control_inputs: tuple[str, ...]
    power_signals: Mapping[str, tuple[str, ...]]
    comfort: tuple[ComfortSignal, ...]
    weather_prefix: str
    outputs: tuple[str, ...]
    disturbances: tuple[str, ...]
    output_bounds: Mapping[str, tuple[float, float]]
    price_points: Mapping[str, Mapping[str, str]] = field(default_factory=lambda: MappingProxyType({}))
    start_window_s: tuple[float, float] = (0.0, YEAR_S)
    emulator: str | None = None

    def price_point(self, source: str, scenario: str = "constant") -> str:
        """Forecast point of the price of power ``source`` under electricity price ``scenario``.

        Raises
        ------
        ValueError
            Unknown source, or a scenario the case has no price for (the message lists both).
        """
        if source not in self.price_points:
            raise ValueError(f"source: expected a priced power source of {self.name} "
                             f"{list(self.price_points)}, received {source!r}")
        by_scenario = self.price_points[source]
        if scenario not in by_scenario:
            raise ValueError(f"electricity_price: expected one of {list(by_scenario)} for {source} of "
                             f"{self.name}, received {scenario!r}")
        return by_scenario[scenario]

    @property
    def data_dir(self) -> Path:
        """Folder of the vendored BOPTEST data of this case."""
        return DATA_DIR / self.name

    @property
    def zones(self) -> tuple[str, ...]:
        """Zone ids in ``comfort`` order."""
        return tuple(c.zone for c in self.comfort)

    @property
    def input_names(self) -> tuple[str, ...]:
        """All ``/advance`` keys: every ``_u`` and ``_activate`` (BOPTEST order)."""
        return tuple(self.inputs_payload)

    def weather_measurement(self, point: str) -> str:
        """Weather-station measurement of a weather forecast point, e.g. ``TDryBul``."""
        if point not in WEATHER_POINTS:
            raise ValueError(f"point: expected one of {WEATHER_POINTS}, received {point!r}")
        key = point[0].upper() + point[1:]
        return f"{self.weather_prefix}reaWea{key}_y"


def _load_json(path: Path) -> Any:
    with path.open() as fh:
        return json.load(fh)


def _freeze(d: Mapping[str, Any]) -> Mapping[str, Any]:
    return MappingProxyType(dict(d))


def _control_inputs(name: str) -> tuple[str, ...]:
    if name == "bestest_air":
        return ("fcu_oveTSup_u", "fcu_oveFan_u")
    zones = [z.capitalize() for z in _MZ_ZONES]
    per_zone = [f"hvac_oveZonAct{z}_{k}_u" for z in zones for k in ("yDam", "yReaHea")]
    return tuple(per_zone) + ("hvac_oveAhu_yHea_u", "hvac_oveAhu_yCoo_u")


def get_spec(name: str) -> CaseSpec:
    """Return the :class:`CaseSpec` of a test case: a built-in BOPTEST case or a registered one.

    Parameters
    ----------
    name : str
        ``"bestest_air"``, ``"multizone_office_simple_air"`` or a case registered with
        :func:`cases.registry.register_case` (or loaded from a case file).

    Returns
    -------
    CaseSpec

    Raises
    ------
    ValueError
        For an unknown name; the message lists the valid names.

    Examples
    --------
    >>> get_spec("multizone_office_simple_air").area_m2
    1662.66
    """
    from cases.registry import registered_spec

    spec = registered_spec(name)
    if spec is not None:
        return spec
    if name not in _CASES:
        raise ValueError(f"name: expected one of {list(list_cases())}, received {name!r}")
    return _builtin_spec(name)


_SCENARIOS: tuple[str, ...] = ("constant", "dynamic", "highly_dynamic")
_SUFFIX = {"constant": "Constant", "dynamic": "Dynamic", "highly_dynamic": "HighlyDynamic"}


def _boptest_prices(sources: tuple[str, ...]) -> dict[str, Mapping[str, str]]:
    """BOPTEST's price points: ``PriceElectricPower<Scenario>``, otherwise ``Price<Source>``."""
    return {src: _freeze({sc: ("PriceElectricPower" + _SUFFIX[sc] if src == "ElectricPower" else "Price" + src)
                          for sc in _SCENARIOS}) for src in sources}


@cache
def _builtin_spec(name: str) -> CaseSpec:
    d = DATA_DIR / name
    config = _load_json(d / "config.json")
    days = _load_json(d / "days.json")
    kpis = _load_json(d / "kpis.json")
    inputs_payload = _load_json(d / "get_inputs.json")
    meas_payload = _load_json(d / "get_measurements.json")
    fc_payload = _load_json(d / "get_forecast_points.json")

    inputs = {
        k: InputSpec(k, str(v["Unit"]), float(v["Minimum"]), float(v["Maximum"]), v["Description"])
        for k, v in inputs_payload.items()
        if k.endswith("_u")
    }
    measurements = {
        k: PointSpec(k, str(v["Unit"]), v["Description"]) for k, v in meas_payload.items()
    }
    forecast_points = {
        k: PointSpec(k, str(v["Unit"]), v["Description"]) for k, v in fc_payload.items()
    }
    kpi_signals = {k: tuple(v) for k, v in kpis.items()}
    power = {k: tuple(kpi_signals[k]) for k in ("ElectricPower", "GasPower", "DistrictHeatingPower")
             if k in kpi_signals}
    temp = {k.split("[")[1][:-1]: v[0] for k, v in kpi_signals.items()
            if k.startswith("AirZoneTemperature")}
    co2 = {k.split("[")[1][:-1]: v[0] for k, v in kpi_signals.items()
           if k.startswith("CO2Concentration")}
    zone_order = ("1",) if name == "bestest_air" else _MZ_ZONES
    comfort = tuple(
        ComfortSignal(z, temp[z], f"LowerSetp[{z}]", f"UpperSetp[{z}]", co2[z], f"UpperCO2[{z}]")
        for z in zone_order
    )
    control = _control_inputs(name)
    zone_outputs = tuple(c.measurement for c in comfort)
    powers = tuple(x for sigs in power.values() for x in sigs)
    extra = ("hvac_reaAhu_TSup_y",) if name == "multizone_office_simple_air" else ()
    disturbances = ("TDryBul", "HGloHor", "HDirNor", "HDifHor") + tuple(
        f"{v}[{z}]" for z in zone_order
        for v in ("InternalGainsRad", "InternalGainsCon", "InternalGainsLat", "Occupancy"))
    output_bounds = ({"hvac_reaAhu_TSup_y": (278.15, 293.15)}
                     if name == "multizone_office_simple_air" else {})
    missing = [u for u in control if u not in inputs]
    if missing:  # data consistency, not user input
        raise RuntimeError(f"vendored inputs of {name} lack {missing}")
    return CaseSpec(
        name=str(config["name"]),
        area_m2=float(config["area"]),
        step_s=float(config["step"]),
        start_time_s=float(config["start_time"]),
        warmup_period_s=float(config["warmup_period"]),
        days=_freeze({k: int(v) for k, v in days.items()}),
        inputs=_freeze(inputs),
        measurements=_freeze(measurements),
        forecast_points=_freeze(forecast_points),
        inputs_payload=_freeze(inputs_payload),
        measurements_payload=_freeze(meas_payload),
        forecast_points_payload=_freeze(fc_payload),
        kpi_signals=_freeze(kpi_signals),
        control_inputs=control,
        power_signals=_freeze(power),
        comfort=comfort,
        weather_prefix="zon_weaSta_" if name == "bestest_air" else "weaSta_",
        outputs=zone_outputs + powers + extra,
        disturbances=disturbances,
        output_bounds=_freeze(output_bounds),
        price_points=_freeze(_boptest_prices(tuple(power))),
    )


def list_cases() -> tuple[str, ...]:
    """Names of the available test cases: the built-in BOPTEST cases, then the registered ones."""
    from cases.registry import registered_cases

    return _CASES + tuple(n for n in registered_cases() if n not in _CASES)
