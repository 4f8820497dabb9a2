"""The emulator contract, checked: what the closed loop and data generation need of an emulator.

:class:`cases.interface.Emulator` lists the method names; docs/emulator-contract.md writes down the
rest, and :func:`check_emulator` tries it on a live emulator and says what is missing or
malformed, one problem per line. It drives the emulator briefly (``set_step``, ``set_scenario``,
``initialize`` at the start of the case's window, two ``advance`` calls: one overriding every
control input at the middle of its range, one handing them back), then ``get_forecast``,
``get_kpis`` and ``stop``.

Example
-------
>>> from cases.contract import check_emulator
>>> from cases.emulators import make_emulator
>>> report = check_emulator(make_emulator("bestest_air"))
>>> report.ok, report.problems
(True, ())
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, TypeGuard

from cases.interface import BoptestError

__all__ = ["ContractReport", "REQUIRED_METHODS", "check_emulator"]

#: Methods every emulator has (BOPTEST's API, :class:`cases.interface.Emulator`).
REQUIRED_METHODS: tuple[str, ...] = (
    "get_name", "get_version", "get_step", "set_step", "initialize", "advance", "get_inputs", "get_measurements",
    "get_forecast_points", "get_forecast", "get_results", "get_scenario", "set_scenario", "get_kpis", "stop",
)

#: KPIs the closed loop reports (values may be ``None`` when a case has no such quantity).
REQUIRED_KPIS: tuple[str, ...] = ("ener_tot", "cost_tot", "tdis_tot")


@dataclass(frozen=True)
class ContractReport:
    """Outcome of :func:`check_emulator`.

    Attributes
    ----------
    case : str
        The case checked against (its spec's name).
    problems : tuple of str
        What is missing or malformed, each naming the method or field; empty when the emulator
        honours the contract.
    """

    case: str
    problems: tuple[str, ...]

    @property
    def ok(self) -> bool:
        """``True`` when there is no problem."""
        return not self.problems

    def __str__(self) -> str:
        if self.ok:
            return f"{self.case}: the emulator honours the contract"
        return f"{self.case}: {len(self.problems)} problem(s)\n" + "\n".join(f"  - {p}" for p in self.problems)


def _finite(v: Any) -> TypeGuard[float]:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _call(problems: list[str], label: str, fn: Any, *args: Any) -> Any:
    try:
        return fn(*args)
    except Exception as exc:  # noqa: BLE001 - every failure is a finding of the check
        problems.append(f"{label}: raised {type(exc).__name__}: {exc}")
        return None


def _check_state(problems: list[str], label: str, state: Any, t_expected: float, outputs: tuple[str, ...],
                 echoed: Mapping[str, float] | None, bounds: Mapping[str, tuple[float, float]]) -> None:
    if not isinstance(state, Mapping):
        problems.append(f"{label}: expected a mapping of measurements (with 'time'), received {type(state).__name__}")
        return
    t = state.get("time")
    if not _finite(t):
        problems.append(f"{label}: expected key 'time' (s of the year, a finite number), received {t!r}")
    elif abs(float(t) - t_expected) > 1e-6 * max(1.0, abs(t_expected)) + 1e-3:
        problems.append(f"{label}: expected 'time' = {t_expected:g} s, received {float(t):g}")
    missing = [n for n in outputs if n not in state]
    if missing:
        problems.append(f"{label}: expected every measurement of the spec's outputs, missing {missing}")
    bad = [n for n in outputs if n in state and not _finite(state[n])]
    if bad:
        problems.append(f"{label}: expected finite values, received non-finite {[(n, state[n]) for n in bad]}")
    for name, (lo, hi) in bounds.items():
        if name not in state:
            problems.append(f"{label}: expected the active input {name!r} echoed back with its applied value, "
                            "missing")
            continue
        v = state[name]
        if not _finite(v) or not lo - 1e-9 <= float(v) <= hi + 1e-9:
            problems.append(f"{label}: expected {name!r} echoed back within [{lo:g}, {hi:g}], received {v!r}")
        elif echoed is not None and name in echoed and abs(float(v) - echoed[name]) > 1e-6 * max(1.0, abs(v)):
            problems.append(f"{label}: expected {name!r} = {echoed[name]:g} (the value sent), received {float(v):g}")


def check_emulator(emulator: Any, spec: Any = None, *, start_time: float | None = None,
                   warmup_period: float = 0.0, step: float | None = None) -> ContractReport:
    """Check an emulator against the contract of docs/emulator-contract.md.

    Parameters
    ----------
    emulator : object
        The emulator (embedded, remote client, adapter of your own). It is driven for two steps
        and stopped.
    spec : CaseSpec, optional
        The case to check against; default ``cases.specs.get_spec(emulator.get_name()["name"])``.
    start_time : float, optional
        ``initialize`` start (s of the year); default one day into the spec's start window.
    warmup_period : float
        ``initialize`` warmup (s).
    step : float, optional
        Control step (s); default the spec's.

    Returns
    -------
    ContractReport
        ``report.ok`` and the problems found, each naming the method or field.
    """
    problems: list[str] = []
    missing = [m for m in REQUIRED_METHODS if not callable(getattr(emulator, m, None))]
    if missing:
        problems.append(f"methods: expected every method of cases.interface.Emulator, missing {missing}")
    if not isinstance(getattr(emulator, "last_message", ""), str):
        problems.append("last_message: expected a string attribute (BOPTEST's message of the last call)")
    if spec is None:
        name = _call(problems, "get_name()", emulator.get_name) if "get_name" not in missing else None
        if not (isinstance(name, Mapping) and isinstance(name.get("name"), str)):
            problems.append(f"get_name(): expected {{'name': <case>}}, received {name!r}")
            return ContractReport("?", tuple(problems))
        from cases.specs import get_spec

        try:
            spec = get_spec(name["name"])
        except ValueError as exc:
            problems.append(f"get_name(): the emulator's case is not registered: {exc}")
            return ContractReport(name["name"], tuple(problems))
    case = spec.name
    if missing:
        return ContractReport(case, tuple(problems))

    inputs = _call(problems, "get_inputs()", emulator.get_inputs)
    if isinstance(inputs, Mapping):
        for u in spec.control_inputs:
            if u not in inputs:
                problems.append(f"get_inputs(): expected control input {u!r} of the spec, missing")
            if u[:-2] + "_activate" not in inputs:
                problems.append(f"get_inputs(): expected the override flag {u[:-2] + '_activate'!r} of {u!r}, missing")
        for u in [u for u in spec.control_inputs if u in inputs]:
            meta = inputs[u]
            if not (isinstance(meta, Mapping) and {"Unit", "Minimum", "Maximum"} <= set(meta)):
                problems.append(f"get_inputs()[{u!r}]: expected a mapping with Unit, Minimum, Maximum, "
                                f"received {meta!r}")
    elif inputs is not None:
        problems.append(f"get_inputs(): expected a mapping name -> metadata, received {type(inputs).__name__}")
    meas = _call(problems, "get_measurements()", emulator.get_measurements)
    if isinstance(meas, Mapping):
        gone = [n for n in spec.outputs if n not in meas]
        if gone:
            problems.append(f"get_measurements(): expected every output of the spec, missing {gone}")
    points_needed = list(dict.fromkeys(
        ["TDryBul", "HGloHor"] + [d for d in spec.disturbances if d not in ("tod_sin", "tod_cos")]
        + [b for c in spec.comfort for b in (c.lower_bound, c.upper_bound)]
        + [spec.price_point(src, "constant") for src in spec.power_signals if "constant" in spec.price_points[src]]))
    fps = _call(problems, "get_forecast_points()", emulator.get_forecast_points)
    if isinstance(fps, Mapping):
        gone = [n for n in points_needed if n not in fps]
        if gone:
            problems.append(f"get_forecast_points(): expected the points the closed loop reads (TDryBul, HGloHor, "
                            f"disturbances, comfort bounds, prices), missing {gone}")

    dt = float(step if step is not None else spec.step_s)
    got = _call(problems, f"set_step({dt:g})", emulator.set_step, dt)
    if got is not None and not isinstance(got, Mapping):
        problems.append(f"set_step({dt:g}): expected a mapping (BOPTEST payload {{'step': ...}}), received {got!r}")
    now = _call(problems, "get_step()", emulator.get_step)
    if now is not None and (not _finite(now) or abs(float(now) - dt) > 1e-9):
        problems.append(f"get_step(): expected {dt:g} after set_step, received {now!r}")
    scen = _call(problems, "set_scenario({'electricity_price': 'constant'})", emulator.set_scenario,
                 {"electricity_price": "constant"})
    if scen is not None and not isinstance(scen, Mapping):
        problems.append("set_scenario(...): expected a mapping of the scenario set (a 'time_period' entry holds the "
                        f"initial measurements when a period is given), received {type(scen).__name__}")

    t0 = float(start_time) if start_time is not None else math.ceil((spec.start_window_s[0] + 86400.0) / dt) * dt
    state = _call(problems, f"initialize({t0:g}, {warmup_period:g})", emulator.initialize, t0, float(warmup_period))
    if state is None:
        _call(problems, "stop()", emulator.stop)
        return ContractReport(case, tuple(problems))
    _check_state(problems, "initialize(...)", state, t0, spec.outputs, None, {})
    end = getattr(emulator, "end_time", None)
    if not isinstance(end, (int, float)) or isinstance(end, bool) or math.isnan(end):
        problems.append(f"end_time: expected a number attribute (s of the year, inf when open-ended) after "
                        f"initialize, received {end!r}")
    elif end < t0 + 2 * dt:
        problems.append(f"end_time: expected at least two steps after the start {t0:g}, received {end:g}")

    fc = _call(problems, "get_forecast(...)", emulator.get_forecast, points_needed, 2 * dt, dt)
    if isinstance(fc, Mapping):
        times = fc.get("time")
        if not isinstance(times, (list, tuple)) or len(times) < 3 or not all(_finite(x) for x in times[:3]):
            problems.append(f"get_forecast(...): expected key 'time' with the 3 absolute times of the points "
                            f"(horizon 2 steps, interval 1 step), received {times!r}")
        elif abs(float(times[0]) - t0) > 1e-3 or abs(float(times[1]) - float(times[0]) - dt) > 1e-3:
            problems.append(f"get_forecast(...): expected 'time' = [{t0:g}, {t0 + dt:g}, ...], "
                            f"received {list(times[:3])}")
        for n in points_needed:
            v = fc.get(n)
            if not isinstance(v, (list, tuple)) or len(v) < 3 or not all(_finite(x) for x in v[:3]):
                problems.append(f"get_forecast(...)[{n!r}]: expected 3 finite values, received {v!r}")
    elif fc is not None:
        problems.append(f"get_forecast(...): expected a mapping point -> values, received {type(fc).__name__}")

    bounds = {u: (spec.inputs[u].minimum, spec.inputs[u].maximum) for u in spec.control_inputs}
    sent = {u: 0.5 * (lo + hi) for u, (lo, hi) in bounds.items()}
    cmd = {**sent, **{u[:-2] + "_activate": 1.0 for u in sent}}
    st = _call(problems, "advance(<every control input overridden>)", emulator.advance, cmd)
    if st is not None:
        _check_state(problems, "advance(<overrides>)", st, t0 + dt, spec.outputs, sent, bounds)
    st = _call(problems, "advance(<overrides released>)", emulator.advance, {u[:-2] + "_activate": 0.0 for u in sent})
    if st is not None:
        _check_state(problems, "advance(<released>)", st, t0 + 2 * dt, spec.outputs, None, bounds)
    try:
        emulator.advance({"qpmpc_contract_probe_u": 0.0})
        problems.append("advance({'qpmpc_contract_probe_u': 0}): expected BoptestError(400) for an unknown input, "
                        "nothing raised")
    except BoptestError as exc:
        if exc.status != 400:
            problems.append(f"advance(<unknown input>): expected BoptestError status 400, received {exc.status}")
    except Exception as exc:  # noqa: BLE001 - every failure is a finding of the check
        problems.append(f"advance(<unknown input>): expected BoptestError(400), raised {type(exc).__name__}: {exc}")
    kpis = _call(problems, "get_kpis()", emulator.get_kpis)
    if isinstance(kpis, Mapping):
        gone = [k for k in REQUIRED_KPIS if k not in kpis]
        if gone:
            problems.append(f"get_kpis(): expected keys {list(REQUIRED_KPIS)} (None allowed), missing {gone}")
        bad = [k for k in REQUIRED_KPIS if k in kpis and kpis[k] is not None and not _finite(kpis[k])]
        if bad:
            problems.append(f"get_kpis(): expected numbers or None, received {[(k, kpis[k]) for k in bad]}")
    elif kpis is not None:
        problems.append(f"get_kpis(): expected a mapping of KPIs, received {type(kpis).__name__}")
    _call(problems, "stop()", emulator.stop)
    return ContractReport(case, tuple(problems))
