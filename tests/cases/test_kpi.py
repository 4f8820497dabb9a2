"""Conformance of cases.kpi with BOPTEST's own KPI references (vendored in cases/data)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from cases.boundary import BoundaryData, ZohTable
from cases.kpi import CORE_KPIS, ENERGY_FACTOR_KWH_PER_J, compute_kpis, peak_bins
from cases.specs import DATA_DIR, get_spec

CONF = DATA_DIR / "kpi_conformance"
REL = 1e-6


def _keyvals(path: Path) -> dict[str, float | None]:
    with path.open() as fh:
        rows = list(csv.reader(fh))[1:]
    return {r[0]: (float(r[1]) if r[1] else None) for r in rows}


def _close(a: float, b: float) -> bool:
    # relative 1e-6; absolute floor for references that are cancellation noise (~1e-18)
    return abs(a - b) <= REL * abs(b) + 1e-15


@pytest.fixture(scope="module")
def tc2() -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, list[str]], ZohTable]:
    r = np.load(CONF / "tc2_results.npz")
    kpis = json.loads((CONF / "kpis.json").read_text())
    return r["time"], {k: r[k] for k in r.files}, kpis, ZohTable.from_npz(
        CONF / "tc2_boundary_zoh.npz")


def test_area_of_conformance_case() -> None:
    assert json.loads((CONF / "config.json").read_text())["area"] == 48.0


@pytest.mark.parametrize("label", ["tdis", "idis", "ener", "cost", "emis", "pele"])
def test_testcase2_totals_and_dicts(tc2, label: str) -> None:
    """Every ``<label>_tot_SingleZone.csv`` / ``<label>_dict_SingleZone.csv`` of BOPTEST."""
    t, sig, kpis, zoh = tc2
    rep = compute_kpis(t, sig, kpis, zoh, area_m2=48.0)
    tot = _keyvals(CONF / f"{label}_tot_SingleZone.csv")[f"{label}_tot"]
    assert _close(rep.totals[f"{label}_tot"], tot), (rep.totals[f"{label}_tot"], tot)
    ref = _keyvals(CONF / f"{label}_dict_SingleZone.csv")
    got = getattr(rep, f"{label}_dict")
    assert list(got) == list(ref)
    for k, v in ref.items():
        assert _close(got[k], v), (k, got[k], v)


@pytest.mark.parametrize("price", ["constant", "dynamic", "highly_dynamic"])
def test_testcase2_cost_per_price_scenario(tc2, price: str) -> None:
    t, sig, kpis, zoh = tc2
    rep = compute_kpis(t, sig, kpis, zoh, area_m2=48.0, electricity_price=price)
    tot = _keyvals(CONF / f"cost_{price}_tot_SingleZone.csv")[f"cost_{price}_tot"]
    assert _close(rep.totals["cost_tot"], tot)
    for k, v in _keyvals(CONF / f"cost_{price}_dict_SingleZone.csv").items():
        assert _close(rep.cost_dict[k], v), (k, rep.cost_dict[k], v)


@pytest.mark.parametrize("price", ["constant", "dynamic", "highly_dynamic"])
def test_testcase2_cost_with_one_day_warmup(tc2, price: str) -> None:
    """BOPTEST's ``cost_warmup_*`` references: KPI window from the first sample >= 1 day."""
    t, sig, kpis, zoh = tc2
    m = t >= 86400.0
    rep = compute_kpis(t[m], {k: v[m] for k, v in sig.items()}, kpis, zoh, 48.0, price)
    tot = _keyvals(CONF / f"cost_warmup_{price}_tot_SingleZone.csv")[f"cost_warmup_{price}_tot"]
    assert _close(rep.totals["cost_tot"], tot)
    for k, v in _keyvals(CONF / f"cost_warmup_{price}_dict_SingleZone.csv").items():
        assert abs(rep.cost_dict[k] - v) <= REL * abs(v) + 1e-15, (k, rep.cost_dict[k], v)


def test_time_ratio_and_missing_sources(tc2) -> None:
    t, sig, kpis, zoh = tc2
    rep = compute_kpis(t, sig, kpis, zoh, 48.0, elapsed_ratios=[0.1, 0.3])
    assert rep.totals["time_rat"] == pytest.approx(0.2)
    assert rep.totals["pgas_tot"] is None and rep.totals["pdih_tot"] is None
    assert list(rep.totals) == list(CORE_KPIS)
    assert compute_kpis(t, sig, kpis, zoh, 48.0).totals["time_rat"] is None


def test_literal_energy_factor() -> None:
    assert ENERGY_FACTOR_KWH_PER_J == 2.77778e-7


def test_peak_bins_anchored_at_first_sample() -> None:
    t = np.array([100.0, 500.0, 999.0, 1000.0, 1900.0])
    bins, means = peak_bins(t, np.array([1.0, 3.0, 5.0, 7.0, 9.0]))
    assert bins.tolist() == [0, 1, 2]
    assert means.tolist() == [3.0, 7.0, 9.0]


@pytest.mark.parametrize("case", ["bestest_air", "multizone_office_simple_air"])
def test_kpis_after_initialize_match_boptest(case: str) -> None:
    """``kpis_initialize_initial.csv``: ``initialize(43200, 43200)``, no advance.

    The KPI window is the single stored sample at 43200 s (``initial_values.csv``, raw values), so
    the integrals are 0 and the peaks are that sample / A / 1000: an exact check of the window
    start and of the peak rule.
    """
    spec = get_spec(case)
    ref_dir = DATA_DIR / case / "reference"
    iv = _keyvals(ref_dir / "initial_values.csv")
    sig = {k: np.array([v]) for k, v in iv.items() if v is not None}
    rep = compute_kpis(np.array([iv["time"]]), sig, spec.kpi_signals,
                       BoundaryData.for_case(case), spec.area_m2)
    ref = _keyvals(ref_dir / "kpis_initialize_initial.csv")
    for k, v in ref.items():
        if v is None:
            assert rep.totals[k] is None, k
        else:
            assert _close(rep.totals[k], v), (k, rep.totals[k], v)


@pytest.mark.parametrize("case", ["bestest_air", "multizone_office_simple_air"])
def test_kpis_of_resampled_day_roughly_match_boptest(case: str) -> None:
    """``kpis_initialize_advance.csv`` from ``results_initialize_advance.csv``.

    That result file is NOT raw: BOPTEST's test harness re-interpolated the 30-s samples onto
    500 equally spaced times (docs/boptest.md §4.2), so only a loose agreement is possible:
    the energy-type integrals (ener, cost, emis) within 2 %, CO2 discomfort within 1 %. tdis and
    the 15-min peaks are too sensitive to the resampling to be compared. Exact agreement is
    shown on raw data by the testcase2 conformance tests above.
    """
    spec = get_spec(case)
    ref_dir = DATA_DIR / case / "reference"
    with (ref_dir / "results_initialize_advance.csv").open() as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    data = np.array([[float(x) for x in r] for r in rows[1:]])
    sig = {h: data[:, i] for i, h in enumerate(header)}
    rep = compute_kpis(sig["time"], sig, spec.kpi_signals, BoundaryData.for_case(case),
                       spec.area_m2)
    ref = _keyvals(ref_dir / "kpis_initialize_advance.csv")
    for k, tol in (("ener_tot", 0.02), ("cost_tot", 0.02), ("emis_tot", 0.02),
                   ("idis_tot", 0.01)):
        if ref[k] == 0.0:
            assert rep.totals[k] == 0.0
        else:
            assert rep.totals[k] == pytest.approx(ref[k], rel=tol), k


def test_validation_errors(tc2) -> None:
    t, sig, kpis, zoh = tc2
    with pytest.raises(ValueError, match="electricity_price"):
        compute_kpis(t, sig, kpis, zoh, 48.0, electricity_price="cheap")
    with pytest.raises(ValueError, match="area_m2"):
        compute_kpis(t, sig, kpis, zoh, 0.0)
    with pytest.raises(ValueError, match="missing"):
        compute_kpis(t, {"time": t}, kpis, zoh, 48.0)


@pytest.mark.parametrize("period", ["peak_heat_day", "typical_cool_day"])
def test_bestest_two_day_kpis_from_resampled_results(period: str) -> None:
    """``kpis_<period>_<price>.csv`` (first two test days) from ``results_<period>.csv``.

    ``results_<period>.csv`` holds the KPI signals of bestest_air over the 7-day warmup and the
    first 2 test days, but re-interpolated by BOPTEST's harness onto 500 points (~1558 s apart,
    docs/boptest.md §4.2): not raw data, so only ener/cost/emis (5 %), idis (2 %) and the
    price-scenario cost ratios (1 %, which isolate the price look-ups) can be compared.
    """
    spec = get_spec("bestest_air")
    ref_dir = DATA_DIR / "bestest_air" / "reference"
    with (ref_dir / f"results_{period}.csv").open() as fh:
        rows = list(csv.reader(fh))
    data = np.array([[float(x) for x in r] for r in rows[1:]])
    sig = {h: data[:, i] for i, h in enumerate(rows[0])}
    m = sig["time"] >= (spec.days[period] - 7) * 86400.0
    sig = {k: v[m] for k, v in sig.items()}
    bd = BoundaryData.for_case("bestest_air")
    costs = {}
    for price in ("constant", "dynamic", "highly_dynamic"):
        rep = compute_kpis(sig["time"], sig, spec.kpi_signals, bd, 48.0, price)
        ref = _keyvals(ref_dir / f"kpis_{period}_{price}.csv")
        for k, tol in (("ener_tot", 0.05), ("cost_tot", 0.05), ("emis_tot", 0.05),
                       ("idis_tot", 0.02)):
            assert rep.totals[k] == pytest.approx(ref[k], rel=tol), (price, k)
        costs[price] = (rep.totals["cost_tot"], ref["cost_tot"])
    for price in ("dynamic", "highly_dynamic"):
        got = costs[price][0] / costs["constant"][0]
        exp = costs[price][1] / costs["constant"][1]
        assert got == pytest.approx(exp, rel=0.01), price
