"""The public case registry: bring your own building.

A *case* is a :class:`~cases.specs.CaseSpec` (what the signals are called, their units and bounds,
which powers are priced, where the comfort band comes from) and, optionally, an *emulator
factory* (a callable of no arguments returning a fresh emulator that honours the contract of
docs/emulator-contract.md, checked by :func:`cases.contract.check_emulator`).

Registered cases are read by everything that takes a case name: :func:`cases.specs.get_spec`,
:func:`cases.specs.list_cases`, :func:`cases.emulators.make_emulator`, the BOPTEST-compatible
server, data generation (:mod:`surrogates.data`), the formulation (:mod:`qpmpc.loop.formulation`)
and every ``--case`` flag of the ``qpmpc`` command line (``--case-file FILE.toml``,
``--emulator module:factory``).

A case is registered from Python (:func:`register_case`, with a :class:`CaseSpec` or a plain
mapping) or from a TOML *case file* (:func:`load_case_file`); the file format is the mapping
format of :func:`spec_from_mapping` (docs/bring-your-own-building.md has a complete example).

Cases loaded from files are also recorded in the environment variable ``QPMPC_CASE_FILES``
(paths separated by ``os.pathsep``) so that worker processes started by ``spawn`` or
``forkserver`` (data generation) see them: this module loads those files when imported.

Example
-------
>>> from cases.registry import register_case, spec_from_mapping, unregister_case
>>> spec = spec_from_mapping({
...     "name": "one_zone", "area_m2": 100.0, "step_s": 900.0,
...     "inputs": {"oveTSet_u": {"unit": "K", "min": 288.15, "max": 299.15}},
...     "measurements": {"reaTZon_y": {"unit": "K"}, "reaPEle_y": {"unit": "W"}},
...     "forecast_points": {"TDryBul": {"unit": "K"}, "HGloHor": {"unit": "W/m2"}, "LowerSetp[z]": {"unit": "K"},
...                         "UpperSetp[z]": {"unit": "K"}, "PriceElectricPowerConstant": {"unit": "EUR/kWh"}},
...     "control_inputs": ["oveTSet_u"], "disturbances": ["TDryBul"],
...     "powers": {"ElectricPower": ["reaPEle_y"]},
...     "prices": {"ElectricPower": "PriceElectricPowerConstant"},
...     "comfort": [{"zone": "z", "measurement": "reaTZon_y", "lower_bound": "LowerSetp[z]",
...                  "upper_bound": "UpperSetp[z]"}],
... })
>>> _ = register_case(spec)
>>> from cases.specs import get_spec, list_cases
>>> get_spec("one_zone").outputs, list_cases()[-1]
(('reaTZon_y', 'reaPEle_y'), 'one_zone')
>>> get_spec("one_zone").price_point("ElectricPower", "dynamic")
'PriceElectricPowerConstant'
>>> unregister_case("one_zone")
"""

from __future__ import annotations

import math
import os
import threading
import warnings
from collections.abc import Callable, Mapping, Sequence
from importlib import import_module
from pathlib import Path
from types import MappingProxyType
from typing import Any

from cases.specs import YEAR_S, CaseSpec, ComfortSignal, InputSpec, PointSpec

__all__ = [
    "CASE_FILES_ENV",
    "CaseError",
    "emulator_factory",
    "has_emulator_factory",
    "load_case_file",
    "register_case",
    "registered_cases",
    "registered_spec",
    "resolve_factory",
    "spec_from_mapping",
    "unregister_case",
]

#: Environment variable listing the case files loaded in this process (read at import).
CASE_FILES_ENV = "QPMPC_CASE_FILES"

#: Units the formulation relies on: comfort temperatures and their bounds in kelvin, priced powers
#: in watts (priced per kWh), CO2 in ppm.
TEMPERATURE_UNIT, POWER_UNIT, CO2_UNIT = "K", "W", "ppm"

_BUILTIN = ("bestest_air", "multizone_office_simple_air")
#: Weather forecast points every closed loop records next to its trajectories (qpmpc.loop.runner).
_LOOP_POINTS = ("TDryBul", "HGloHor")
_SCENARIOS = ("constant", "dynamic", "highly_dynamic")
_LOCK = threading.RLock()
_SPECS: dict[str, CaseSpec] = {}
_FACTORIES: dict[str, Callable[[], Any] | str | None] = {}  # a "module:factory" string until first use
_FILES: dict[str, str] = {}


class CaseError(ValueError):
    """A case specification, case file or emulator factory is malformed (the message names the field)."""


# ------------------------------------------------------------------------------------ registry
def register_case(spec: CaseSpec | Mapping[str, Any], emulator_factory: Callable[[], Any] | str | None = None, *,
                  replace: bool = False) -> CaseSpec:
    """Register a test case under ``spec.name``.

    Parameters
    ----------
    spec : CaseSpec or mapping
        The case; a mapping is read by :func:`spec_from_mapping`.
    emulator_factory : callable or str, optional
        Callable of no arguments returning a fresh emulator of the case, or its
        ``"module:attribute"``; default the spec's own ``emulator`` entry (may be absent: a case
        without an emulator still serves the formulation, e.g. against a remote service).
        Strings are imported when the first emulator is made.
    replace : bool
        Replace a registered case of the same name (default: an error).

    Returns
    -------
    CaseSpec
        The registered spec.

    Raises
    ------
    CaseError
        A malformed spec or factory, a built-in case's name, or a name already registered.
    """
    if isinstance(spec, Mapping):
        spec = spec_from_mapping(spec)
    if not isinstance(spec, CaseSpec):
        raise CaseError(f"spec: expected a cases.specs.CaseSpec or a mapping, received {type(spec).__name__}")
    if spec.name in _BUILTIN:
        raise CaseError(f"name: {spec.name!r} is a built-in BOPTEST case; expected another name")
    factory = emulator_factory if emulator_factory is not None else spec.emulator
    if factory is not None and not (callable(factory) or isinstance(factory, str)):
        raise CaseError(f"emulator_factory: expected a callable of no arguments or 'module:factory', "
                        f"received {type(factory).__name__}")
    if isinstance(factory, str):
        _split_target(factory, "emulator_factory")
    with _LOCK:
        if spec.name in _SPECS and not replace:
            raise CaseError(f"name: a case {spec.name!r} is already registered (pass replace=True to replace it)")
        _SPECS[spec.name] = spec
        _FACTORIES[spec.name] = factory
    return spec


def unregister_case(name: str) -> None:
    """Remove a registered case (no error when it is not registered).

    Its case file, if it came from one, leaves ``QPMPC_CASE_FILES``.
    """
    with _LOCK:
        _SPECS.pop(name, None)
        _FACTORIES.pop(name, None)
        path = _FILES.pop(name, None)
    if path is not None:
        known = [s for s in os.environ.get(CASE_FILES_ENV, "").split(os.pathsep) if s and s != path]
        if known:
            os.environ[CASE_FILES_ENV] = os.pathsep.join(known)
        else:
            os.environ.pop(CASE_FILES_ENV, None)


def registered_cases() -> tuple[str, ...]:
    """Names of the registered cases, in registration order (the built-in ones are not listed)."""
    with _LOCK:
        return tuple(_SPECS)


def registered_spec(name: str) -> CaseSpec | None:
    """Return the spec of a registered case, ``None`` when ``name`` is not registered."""
    with _LOCK:
        return _SPECS.get(name)


def emulator_factory(name: str) -> Callable[[], Any] | None:
    """Return the emulator factory of a registered case (strings imported now), ``None`` without one.

    Raises
    ------
    KeyError
        ``name`` is not registered.
    CaseError
        The ``"module:factory"`` cannot be imported or is not callable.
    """
    with _LOCK:
        if name not in _SPECS:
            raise KeyError(name)
        factory = _FACTORIES[name]
    if isinstance(factory, str):
        factory = resolve_factory(factory)
        with _LOCK:
            _FACTORIES[name] = factory
    return factory


def has_emulator_factory(name: str) -> bool:
    """Whether a registered case has an emulator factory (``False`` for an unregistered name)."""
    with _LOCK:
        return _FACTORIES.get(name) is not None


def _split_target(text: str, field: str) -> tuple[str, str]:
    module, sep, attr = text.partition(":")
    if not sep or not module or not attr or not all(p.isidentifier() for p in module.split(".") + attr.split(".")):
        raise CaseError(f"{field}: expected 'package.module:factory', received {text!r}")
    return module, attr


def resolve_factory(text: str, field: str = "emulator") -> Callable[..., Any]:
    """Import ``"package.module:attribute"`` and return it (it must be callable).

    Raises
    ------
    CaseError
        A malformed target, a module that does not import, a missing or non-callable attribute.
    """
    if not isinstance(text, str):
        raise CaseError(f"{field}: expected 'package.module:factory', received {type(text).__name__}")
    module, attr = _split_target(text, field)
    try:
        obj: Any = import_module(module)
    except ImportError as exc:
        raise CaseError(f"{field}: module {module!r} of {text!r} does not import: {exc}") from exc
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise CaseError(f"{field}: {module!r} has no attribute {attr!r} (from {text!r})")
        obj = getattr(obj, part)
    if not callable(obj):
        raise CaseError(f"{field}: expected {text!r} to be callable, received a {type(obj).__name__}")
    return obj


# ---------------------------------------------------------------------------------- case files
def load_case_file(path: str | os.PathLike[str], *, replace: bool = True) -> CaseSpec:
    """Read a TOML case file (:func:`spec_from_mapping` format), register the case, return its spec.

    Relative paths of the file (none at present) would be read from the file's folder. The file
    is recorded in ``QPMPC_CASE_FILES`` for worker processes.

    Raises
    ------
    CaseError
        Missing or unreadable file, invalid TOML (with its line), or a malformed spec.
    """
    import tomllib

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise CaseError(f"case file: expected a readable TOML file, received {str(p)!r} ({exc.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"case file {str(p)!r}: invalid TOML: {exc}") from None
    try:
        spec = spec_from_mapping(data)
    except CaseError as exc:
        raise CaseError(f"case file {str(p)!r}: {exc}") from None
    register_case(spec, replace=replace)
    _remember(p.resolve())
    with _LOCK:
        _FILES[spec.name] = str(p.resolve())
    return spec


def _remember(path: Path) -> None:
    known = [s for s in os.environ.get(CASE_FILES_ENV, "").split(os.pathsep) if s]
    if str(path) not in known:
        os.environ[CASE_FILES_ENV] = os.pathsep.join([*known, str(path)])


def _load_from_environment() -> None:
    for s in [s for s in os.environ.get(CASE_FILES_ENV, "").split(os.pathsep) if s]:
        try:
            load_case_file(s)
        except CaseError as exc:
            warnings.warn(f"{CASE_FILES_ENV}: {exc}", RuntimeWarning, stacklevel=2)


# ------------------------------------------------------------------------------ spec from a dict
_TOP_KEYS = {"name", "area_m2", "step_s", "description", "emulator", "inputs", "measurements", "forecast_points",
             "control_inputs", "outputs", "disturbances", "powers", "prices", "comfort", "output_bounds", "days",
             "start_window_days", "start_time_s", "warmup_period_s"}


def _text(v: Any, field: str) -> str:
    if not isinstance(v, str) or not v:
        raise CaseError(f"{field}: expected a non-empty string, received {v!r}")
    return v


def _number(v: Any, field: str, *, positive: bool = False, low: float | None = None) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise CaseError(f"{field}: expected a finite number, received {v!r}")
    if positive and v <= 0:
        raise CaseError(f"{field}: expected a positive number, received {v!r}")
    if low is not None and v < low:
        raise CaseError(f"{field}: expected a number >= {low:g}, received {v!r}")
    return float(v)


def _table(v: Any, field: str) -> Mapping[str, Any]:
    if not isinstance(v, Mapping):
        raise CaseError(f"{field}: expected a table (mapping), received {type(v).__name__}")
    return v


def _names(v: Any, field: str, pool: Mapping[str, Any], what: str) -> tuple[str, ...]:
    if isinstance(v, str) or not isinstance(v, Sequence):
        raise CaseError(f"{field}: expected a list of names, received {v!r}")
    out = tuple(_text(x, f"{field}[{i}]") for i, x in enumerate(v))
    bad = [n for n in out if n not in pool]
    if bad:
        raise CaseError(f"{field}: expected names of the case's {what}, received unknown {bad}")
    if len(set(out)) != len(out):
        raise CaseError(f"{field}: expected distinct names, received {list(out)}")
    return out


def _points(v: Any, field: str) -> dict[str, PointSpec]:
    out = {}
    for name, meta in _table(v, field).items():
        m = _table(meta, f"{field}.{name}")
        extra = set(m) - {"unit", "description"}
        if extra:
            raise CaseError(f"{field}.{name}: expected keys unit, description; received unknown {sorted(extra)}")
        out[name] = PointSpec(name, _text(m.get("unit"), f"{field}.{name}.unit"), str(m.get("description", "")))
    return out


def _unit(points: Mapping[str, PointSpec], name: str, want: str, field: str, why: str) -> None:
    if points[name].unit != want:
        raise CaseError(f"{field}: expected {name!r} in {want!r} ({why}), received unit {points[name].unit!r}")


def spec_from_mapping(data: Mapping[str, Any]) -> CaseSpec:
    """Build a :class:`CaseSpec` from a plain mapping (a parsed TOML case file).

    Keys (``*`` required)::

        name*            case name (not a built-in one)
        area_m2*         floor area (m2) that normalises the KPIs
        step_s           default control step (s), default 900
        emulator         "package.module:factory" (a callable of no arguments -> emulator)
        inputs*          {<stem>_u: {unit, min, max, description}}: every input the emulator takes;
                         each has an <stem>_activate partner (1: override, 0: the building's own control)
        measurements*    {name: {unit, description}}: what advance/initialize return
        forecast_points* {name: {unit, description}}: what get_forecast serves; TDryBul (K) and
                         HGloHor (W/m2) among them (every closed loop records them)
        control_inputs*  the inputs the MPC plans
        powers*          {source: [measurements in W]}: the priced powers by source label
        prices*          {source: point} or {source: {constant|dynamic|highly_dynamic: point}}:
                         the forecast point of each source's price (currency/kWh); one point serves
                         every scenario
        comfort*         [{zone, measurement (K), lower_bound, upper_bound (forecast points, K),
                           co2_measurement (ppm), co2_upper_bound (forecast point, ppm)}]; CO2 optional
        outputs          model outputs, default the comfort measurements then the powers
        disturbances*    forecast points (or tod_sin, tod_cos) the model takes
        output_bounds    {measurement: [low, high]} constant soft bounds
        days             {time_period: day of year} scenario periods (optional)
        start_window_days [first, last] days of the year (1-based, inclusive) within which data
                         generation and closed loops start; default the whole year

    Units are declared per signal; the formulation requires comfort temperatures and their bounds
    in ``K`` and priced powers in ``W`` (CO2 in ``ppm``) and says so when they are not.

    Raises
    ------
    CaseError
        A missing or malformed key (the message names it, with what was expected and received).
    """
    from cases.clock import CLOCK_SIGNALS

    d = _table(data, "case")
    unknown = set(d) - _TOP_KEYS
    if unknown:
        raise CaseError(f"case: expected keys among {sorted(_TOP_KEYS)}, received unknown {sorted(unknown)}")
    for key in ("name", "area_m2", "inputs", "measurements", "forecast_points", "control_inputs", "powers", "prices",
                "comfort", "disturbances"):
        if key not in d:
            raise CaseError(f"{key}: expected a value (required key), received none")
    name = _text(d["name"], "name")
    if name in _BUILTIN:
        raise CaseError(f"name: {name!r} is a built-in BOPTEST case; expected another name")
    area = _number(d["area_m2"], "area_m2", positive=True)
    step = _number(d.get("step_s", 900.0), "step_s", positive=True)
    emulator = d.get("emulator")
    if emulator is not None:
        _split_target(_text(emulator, "emulator"), "emulator")

    inputs: dict[str, InputSpec] = {}
    payload: dict[str, dict[str, Any]] = {}
    for iname, meta in _table(d["inputs"], "inputs").items():
        f = f"inputs.{iname}"
        if not iname.endswith("_u") or len(iname) < 3:
            raise CaseError(f"{f}: expected an input name '<stem>_u' (its override flag is '<stem>_activate'), "
                            f"received {iname!r}")
        m = _table(meta, f)
        extra = set(m) - {"unit", "min", "max", "description"}
        if extra:
            raise CaseError(f"{f}: expected keys unit, min, max, description; received unknown {sorted(extra)}")
        lo = _number(m.get("min"), f"{f}.min")
        hi = _number(m.get("max"), f"{f}.max")
        if not hi > lo:
            raise CaseError(f"{f}: expected min < max, received min {lo!r}, max {hi!r}")
        desc = str(m.get("description", ""))
        spec_in = InputSpec(iname, _text(m.get("unit"), f"{f}.unit"), lo, hi, desc)
        inputs[iname] = spec_in
        payload[iname] = {"Unit": spec_in.unit, "Description": desc, "Minimum": lo, "Maximum": hi}
        payload[spec_in.activate] = {"Unit": None, "Description": "Activation for " + desc, "Minimum": None,
                                     "Maximum": None}
    if not inputs:
        raise CaseError("inputs: expected at least one input, received none")
    measurements = _points(d["measurements"], "measurements")
    forecast = _points(d["forecast_points"], "forecast_points")
    gone = [n for n in _LOOP_POINTS if n not in forecast]
    if gone:
        raise CaseError(f"forecast_points: expected {list(_LOOP_POINTS)} (outdoor temperature in K and global "
                        f"horizontal radiation, recorded by every closed loop), missing {gone}")
    _unit(forecast, "TDryBul", TEMPERATURE_UNIT, "forecast_points.TDryBul", "the outdoor temperature is in K")
    control = _names(d["control_inputs"], "control_inputs", inputs, "inputs")
    if not control:
        raise CaseError("control_inputs: expected at least one input, received none")

    powers: dict[str, tuple[str, ...]] = {}
    for src, sigs in _table(d["powers"], "powers").items():
        names = _names(sigs, f"powers.{src}", measurements, "measurements")
        for n in names:
            _unit(measurements, n, POWER_UNIT, f"powers.{src}", "priced powers are in W, priced per kWh")
        powers[src] = names
    if not powers:
        raise CaseError("powers: expected at least one priced power source, received none")
    prices: dict[str, Mapping[str, str]] = {}
    raw_prices = _table(d["prices"], "prices")
    for src in powers:
        if src not in raw_prices:
            raise CaseError(f"prices: expected a price point for every power source {list(powers)}, missing {src!r}")
    for src, v in raw_prices.items():
        if src not in powers:
            raise CaseError(f"prices.{src}: expected a source among powers {list(powers)}, received {src!r}")
        by = {sc: v for sc in _SCENARIOS} if isinstance(v, str) else dict(_table(v, f"prices.{src}"))
        if not by:
            raise CaseError(f"prices.{src}: expected at least one scenario, received none")
        for sc, point in by.items():
            if sc not in _SCENARIOS:
                raise CaseError(f"prices.{src}: expected scenarios among {list(_SCENARIOS)}, received {sc!r}")
            if _text(point, f"prices.{src}.{sc}") not in forecast:
                raise CaseError(f"prices.{src}.{sc}: expected a forecast point of the case, received {point!r}")
        prices[src] = MappingProxyType(by)

    comfort_raw = d["comfort"]
    if isinstance(comfort_raw, (str, Mapping)) or not isinstance(comfort_raw, Sequence) or not comfort_raw:
        raise CaseError(f"comfort: expected a non-empty list of zone tables, received {comfort_raw!r}")
    comfort = []
    for i, z in enumerate(comfort_raw):
        f = f"comfort[{i}]"
        zt = _table(z, f)
        extra = set(zt) - {"zone", "measurement", "lower_bound", "upper_bound", "co2_measurement", "co2_upper_bound"}
        if extra:
            raise CaseError(f"{f}: expected keys zone, measurement, lower_bound, upper_bound, co2_measurement, "
                            f"co2_upper_bound; received unknown {sorted(extra)}")
        meas = _text(zt.get("measurement"), f"{f}.measurement")
        if meas not in measurements:
            raise CaseError(f"{f}.measurement: expected a measurement of the case, received {meas!r}")
        _unit(measurements, meas, TEMPERATURE_UNIT, f"{f}.measurement", "comfort bands are in K")
        bounds = []
        for key in ("lower_bound", "upper_bound"):
            b = _text(zt.get(key), f"{f}.{key}")
            if b not in forecast:
                raise CaseError(f"{f}.{key}: expected a forecast point of the case, received {b!r}")
            _unit(forecast, b, TEMPERATURE_UNIT, f"{f}.{key}", "comfort bands are in K")
            bounds.append(b)
        co2m, co2b = zt.get("co2_measurement"), zt.get("co2_upper_bound")
        if (co2m is None) != (co2b is None):
            raise CaseError(f"{f}: expected both co2_measurement and co2_upper_bound or neither, received "
                            f"{co2m!r} and {co2b!r}")
        if co2m is not None:
            if _text(co2m, f"{f}.co2_measurement") not in measurements:
                raise CaseError(f"{f}.co2_measurement: expected a measurement of the case, received {co2m!r}")
            if _text(co2b, f"{f}.co2_upper_bound") not in forecast:
                raise CaseError(f"{f}.co2_upper_bound: expected a forecast point of the case, received {co2b!r}")
            _unit(measurements, co2m, CO2_UNIT, f"{f}.co2_measurement", "CO2 discomfort is in ppm·h")
        comfort.append(ComfortSignal(_text(zt.get("zone"), f"{f}.zone"), meas, bounds[0], bounds[1], co2m, co2b))
    zones = [c.zone for c in comfort]
    if len(set(zones)) != len(zones):
        raise CaseError(f"comfort: expected distinct zone ids, received {zones}")

    default_outputs = tuple(c.measurement for c in comfort) + tuple(s for v in powers.values() for s in v)
    outputs = (_names(d["outputs"], "outputs", measurements, "measurements") if "outputs" in d
               else tuple(dict.fromkeys(default_outputs)))
    pool = {**forecast, **{c: None for c in CLOCK_SIGNALS}}
    disturbances = _names(d["disturbances"], "disturbances", pool, f"forecast points or clock signals "
                          f"{list(CLOCK_SIGNALS)}")
    output_bounds = {}
    for oname, pair in _table(d.get("output_bounds", {}), "output_bounds").items():
        if oname not in measurements:
            raise CaseError(f"output_bounds: expected measurements of the case, received unknown {oname!r}")
        if isinstance(pair, str) or not isinstance(pair, Sequence) or len(pair) != 2:
            raise CaseError(f"output_bounds.{oname}: expected [low, high], received {pair!r}")
        lo, hi = (_number(x, f"output_bounds.{oname}") for x in pair)
        if not hi > lo:
            raise CaseError(f"output_bounds.{oname}: expected low < high, received {list(pair)}")
        output_bounds[oname] = (lo, hi)
    days = {}
    for period, day in _table(d.get("days", {}), "days").items():
        dv = _number(day, f"days.{period}", low=1)
        if dv != int(dv) or dv > 365:
            raise CaseError(f"days.{period}: expected a day of the year in 1..365, received {day!r}")
        days[period] = int(dv)
    window = d.get("start_window_days", [1, 365])
    if isinstance(window, str) or not isinstance(window, Sequence) or len(window) != 2:
        raise CaseError(f"start_window_days: expected [first, last] days of the year, received {window!r}")
    first, last = (_number(x, "start_window_days", low=1) for x in window)
    if not (first <= last <= 365):
        raise CaseError(f"start_window_days: expected 1 <= first <= last <= 365, received {list(window)}")
    kpi_signals: dict[str, tuple[str, ...]] = {}
    for c in comfort:
        kpi_signals[f"AirZoneTemperature[{c.zone}]"] = (c.measurement,)
        if c.co2_measurement is not None:
            kpi_signals[f"CO2Concentration[{c.zone}]"] = (c.co2_measurement,)
    kpi_signals.update(powers)

    def _payload(points: Mapping[str, PointSpec]) -> Mapping[str, Mapping[str, Any]]:
        return MappingProxyType({k: {"Unit": p.unit, "Description": p.description} for k, p in points.items()})

    return CaseSpec(
        name=name, area_m2=area, step_s=step,
        start_time_s=_number(d.get("start_time_s", 0.0), "start_time_s", low=0),
        warmup_period_s=_number(d.get("warmup_period_s", 0.0), "warmup_period_s", low=0),
        days=MappingProxyType(days), inputs=MappingProxyType(inputs), measurements=MappingProxyType(measurements),
        forecast_points=MappingProxyType(forecast), inputs_payload=MappingProxyType(payload),
        measurements_payload=_payload(measurements), forecast_points_payload=_payload(forecast),
        kpi_signals=MappingProxyType(kpi_signals), control_inputs=control, power_signals=MappingProxyType(powers),
        comfort=tuple(comfort), weather_prefix="", outputs=outputs, disturbances=disturbances,
        output_bounds=MappingProxyType(output_bounds), price_points=MappingProxyType(prices),
        start_window_s=((first - 1) * 86400.0, min(last * 86400.0, YEAR_S)), emulator=emulator,
    )


_load_from_environment()
