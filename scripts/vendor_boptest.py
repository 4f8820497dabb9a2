#!/usr/bin/env python
"""Vendor the BOPTEST data that the ``cases`` package needs, in compact form.

Reads the BOPTEST data folder (default ``../shared/boptest`` relative to the repository root,
override with ``--src``) and writes ``cases/data/``:

* ``cases/data/<case>/config.json, days.json, kpis.json`` -- test-case configuration (copies).
* ``cases/data/<case>/get_inputs.json, get_measurements.json, get_forecast_points.json`` --
  BOPTEST's exact ``/inputs``, ``/measurements``, ``/forecast_points`` payloads (copies).
* ``cases/data/<case>/weather_mos.npz`` -- the hourly TMY3 columns the weather reader needs
  (raw ``.mos`` values, float64, original units) plus the location header.
* ``cases/data/<case>/boundary_zoh.npz`` -- every non-weather boundary column (prices, emission
  factors, set points, CO2 limits, gains, occupancy) already put on BOPTEST's internal one-year
  grid by zero-order hold (docs/boptest.md §2.3 item 1), stored losslessly as change points
  ``<name>.t`` (s) / ``<name>.v``. The multizone ``internal_setpoints_occupancy.csv`` (absent from
  the BOPTEST snapshot) is rebuilt from ``sim.csv`` first (section 2.3 item 4).
* ``cases/data/<case>/reference/`` -- small reference outputs of the real emulator (initial values,
  first-step state, forecasts, KPI files, result series, ``submit.json``) and the first 15 rows of
  the published 14-day baseline KPIs (``baseline_kpis_14day.csv``).
* ``cases/data/kpi_conformance/`` -- BOPTEST's KPI-calculator conformance data: the testcase2
  trajectory (``tc2_results.npz``, float64 columns), its boundary data on the 3600-s grid
  (``tc2_boundary_zoh.npz``), its config/kpis JSON and the expected ``*_SingleZone.csv`` values.
* ``cases/data/weather_check/`` -- BOPTEST's hourly deterministic DRYCOLD forecasts of ``TDryBul``
  and ``HGloHor`` (``deterministic_forecasts.npz``, 1000 x 49 each).
* ``cases/data/version.txt`` -- BOPTEST's version file, byte for byte (see :func:`vendor_version`).
* ``cases/data/LICENSE-boptest.md`` and ``cases/data/README.md``.

Deterministic and rerunnable: outputs depend only on the input files (npz written with fixed
member order and zeroed zip timestamps).

Usage::

    .venv/bin/python scripts/vendor_boptest.py [--src ../shared/boptest] [--dst cases/data]
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import shutil
import zipfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
YEAR_S = 31_536_000.0

CASES = ("bestest_air", "multizone_office_simple_air")
MOS_FILES = {
    "bestest_air": "DRYCOLD.mos",
    "multizone_office_simple_air": "USA_IL_Chicago-OHare.Intl.AP.725300_TMY3.mos",
}
# 1-based .mos column numbers (see the file header) -> stored names.
MOS_COLUMNS = {
    "time": 1,
    "TDryBul_degC": 2,
    "TDewPoi_degC": 3,
    "relHum_percent": 4,
    "pAtm_Pa": 5,
    "HHorIR_Wh_m2": 8,
    "HGloHor_Wh_m2": 9,
    "HDirNor_Wh_m2": 10,
    "HDifHor_Wh_m2": 11,
    "winDir_deg": 16,
    "winSpe_m_s": 17,
    "nTot_tenths": 18,
    "nOpa_tenths": 19,
    "ceiHei_m": 21,
}
MULTIZONE_AREAS = {"nor": 207.58, "sou": 207.58, "eas": 131.416, "wes": 131.416, "cor": 984.672}
REFERENCE_FILES = (
    "advance_no_data.csv",
    "get_step.csv",
    "initial_values.csv",
    "kpis_initialize_advance.csv",
    "kpis_initialize_initial.csv",
    "kpis_peak_heat_day_constant.csv",
    "kpis_peak_heat_day_dynamic.csv",
    "kpis_peak_heat_day_highly_dynamic.csv",
    "kpis_typical_cool_day_constant.csv",
    "kpis_typical_cool_day_dynamic.csv",
    "kpis_typical_cool_day_highly_dynamic.csv",
    "put_forecast_all.csv",
    "put_forecast_one.csv",
    "results_initialize_advance.csv",
    "results_initialize_initial.csv",
    "results_peak_heat_day.csv",
    "results_set_scenario.csv",
    "results_typical_cool_day.csv",
    "submit.json",
)


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------
def read_csv_columns(path: Path) -> tuple[list[str], np.ndarray]:
    """Read a numeric CSV (lines starting with ``#`` skipped) into (header, float64 rows)."""
    lines = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    reader = csv.reader(lines)
    header = [h.strip() for h in next(reader)]
    rows = [[float(x) for x in row[: len(header)]] for row in reader]
    return header, np.asarray(rows, dtype=np.float64)


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write a compressed npz deterministically (sorted members, fixed zip timestamps)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
        for name in sorted(arrays):
            buf = io.BytesIO()
            arr = np.asarray(arrays[name])
            arr = np.ascontiguousarray(arr) if arr.ndim else arr
            np.lib.format.write_array(buf, arr, allow_pickle=False)
            info = zipfile.ZipInfo(name + ".npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, buf.getvalue(), compress_type=zipfile.ZIP_DEFLATED, compresslevel=9)


def zoh_on_grid(times: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Zero-order hold: value of the last row with time <= grid time (duplicates: last wins)."""
    idx = np.searchsorted(times, grid, side="right") - 1
    idx = np.clip(idx, 0, len(times) - 1)
    return values[idx]


def change_points(grid: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lossless compression of a piecewise-constant grid series to its change points."""
    keep = np.ones(len(values), dtype=bool)
    keep[1:] = values[1:] != values[:-1]
    return grid[keep].astype(np.float64), values[keep].astype(np.float64)


def copy_file(src: Path, dst: Path) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dst)


# --------------------------------------------------------------------------------------------
# boundary data
# --------------------------------------------------------------------------------------------
def multizone_internal_setpoints(sim_csv: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Rebuild multizone ``internal_setpoints_occupancy.csv`` from ``sim.csv`` (docs/boptest.md §2.3/4)."""
    header, data = read_csv_columns(sim_csv)
    col = {h: data[:, i] for i, h in enumerate(header)}
    t = col["Time"]
    occupied = col["hvac.occSch.occupied"]
    frac = col["flo.intGaiFra.y[1]"]
    out: dict[str, np.ndarray] = {}
    for z, area in MULTIZONE_AREAS.items():
        out[f"InternalGainsRad[{z}]"] = col[f"flo.{z}.qGai_flow[1]"] * area
        out[f"InternalGainsCon[{z}]"] = col[f"flo.{z}.qGai_flow[2]"] * area
        out[f"InternalGainsLat[{z}]"] = col[f"flo.{z}.qGai_flow[3]"] * area
        out[f"LowerSetp[{z}]"] = np.where(occupied > 0, 293.15, 285.15)
        out[f"UpperSetp[{z}]"] = np.where(occupied > 0, 297.15, 303.15)
        out[f"UpperCO2[{z}]"] = np.full_like(t, 894.0)
        out[f"Occupancy[{z}]"] = (frac * area * 0.05).astype(np.int64).astype(np.float64)
    return t, out


def boundary_tables(case: str, res: Path) -> list[tuple[np.ndarray, dict[str, np.ndarray]]]:
    """All non-weather boundary tables of a case as (time, {column: values})."""
    tables: list[tuple[np.ndarray, dict[str, np.ndarray]]] = []
    for csv_path in sorted(res.glob("*.csv")):
        if csv_path.name in ("sim.csv", "sim_heat_cool.csv", "gain_schedule.csv", "weather.csv"):
            continue
        header, data = read_csv_columns(csv_path)
        if header[0] != "time":
            continue
        tables.append((data[:, 0], {h: data[:, i] for i, h in enumerate(header) if i > 0}))
    if case == "multizone_office_simple_air":
        tables.append(multizone_internal_setpoints(res / "sim.csv"))
    return tables


def grid_step(tables: list[tuple[np.ndarray, dict[str, np.ndarray]]], weather_step: float) -> float:
    """BOPTEST's internal grid: smallest first-row interval over the CSVs, capped at 3600 s."""
    firsts = [float(t[1] - t[0]) for t, _ in tables] + [weather_step]
    return min(min(firsts), 3600.0)


def vendor_boundary_zoh(
    tables: list[tuple[np.ndarray, dict[str, np.ndarray]]], step: float, dst: Path
) -> dict[str, int]:
    grid = np.arange(0.0, YEAR_S + 0.5 * step, step)
    arrays: dict[str, np.ndarray] = {"grid_step_s": np.asarray(step, dtype=np.float64)}
    counts: dict[str, int] = {}
    for t, cols in tables:
        for name, v in cols.items():
            g = zoh_on_grid(t, v, grid)
            ct, cv = change_points(grid, g)
            arrays[name + ".t"] = ct
            arrays[name + ".v"] = cv
            counts[name] = len(ct)
    write_npz(dst, arrays)
    return counts


def vendor_mos(mos: Path, dst: Path) -> None:
    lat = lon = tz = None
    rows: list[list[float]] = []
    for line in mos.read_text(errors="replace").splitlines():
        if line.startswith("#LOCATION"):
            parts = line.split(",")
            lat, lon, tz = float(parts[6]), float(parts[7]), float(parts[8])
            continue
        if not line.strip() or line.startswith("#") or line.startswith("double"):
            continue
        rows.append([float(x) for x in line.split()])
    data = np.asarray(rows, dtype=np.float64)
    arrays = {name: data[:, c - 1].copy() for name, c in MOS_COLUMNS.items()}
    arrays["latitude_deg"] = np.asarray(lat)
    arrays["longitude_deg"] = np.asarray(lon)
    arrays["timezone_h"] = np.asarray(tz)
    write_npz(dst, arrays)


# --------------------------------------------------------------------------------------------
# main
# --------------------------------------------------------------------------------------------
def vendor_case(case: str, src: Path, dst: Path) -> dict[str, object]:
    s, d = src / case, dst / case
    d.mkdir(parents=True, exist_ok=True)
    for name in ("config.json", "days.json", "kpis.json"):
        copy_file(s / name, d / name)
    for name in ("get_inputs.json", "get_measurements.json", "get_forecast_points.json"):
        copy_file(s / "reference" / name, d / name)
    vendor_mos(s / "resources" / MOS_FILES[case], d / "weather_mos.npz")
    tables = boundary_tables(case, s / "resources")
    step = grid_step(tables, 900.0)
    counts = vendor_boundary_zoh(tables, step, d / "boundary_zoh.npz")
    for name in REFERENCE_FILES:
        copy_file(s / "reference" / name, d / "reference" / name)
    lines = (s / "baseline_kpis_14day.csv").read_text().splitlines()
    (d / "reference" / "baseline_kpis_14day.csv").write_text("\n".join(lines[:16]) + "\n")
    return {"grid_step_s": step, "zoh_columns": len(counts)}


def vendor_kpi_conformance(src: Path, dst: Path) -> None:
    s, d = src / "kpi_conformance", dst / "kpi_conformance"
    d.mkdir(parents=True, exist_ok=True)
    header, data = read_csv_columns(s / "tc2_results_python.csv")
    write_npz(d / "tc2_results.npz", {h: data[:, i].copy() for i, h in enumerate(header)})
    tables = []
    for p in sorted((s / "testcase2_resources").glob("*.csv")):
        h, x = read_csv_columns(p)
        tables.append((x[:, 0], {c: x[:, i] for i, c in enumerate(h) if i > 0}))
    vendor_boundary_zoh(tables, grid_step(tables, 3600.0), d / "tc2_boundary_zoh.npz")
    copy_file(s / "testcase2_config.json", d / "config.json")
    copy_file(s / "testcase2_kpis.json", d / "kpis.json")
    for p in sorted(s.glob("*_SingleZone.csv")):
        copy_file(p, d / p.name)


def vendor_weather_check(src: Path, dst: Path) -> None:
    s, d = src / "weather_check", dst / "weather_check"
    arrays = {}
    for key, name in (("TDryBul", "determinstic_temperature_forecasts.csv"),
                      ("HGloHor", "determinstic_solar_forecasts.csv")):
        h, x = read_csv_columns(s / name)
        arrays[key + "_issue_time_s"] = x[:, 0].copy()
        arrays[key] = x[:, 1:].copy()
    write_npz(d / "deterministic_forecasts.npz", arrays)


def vendor_version(src: Path, dst: Path) -> str:
    """Write BOPTEST's version file ``version.txt`` exactly, trailing newline included.

    BOPTEST's web server answers ``GET /version`` with the file's content untrimmed, and its
    worker puts the same content into the submit payload (``boptestVersion``). The data folder
    has the file itself when the snapshot includes it; otherwise the content is read back from
    the reference ``submit.json`` of each test case (they must agree).
    """
    own = src / "version.txt"
    if own.is_file():
        version = own.read_bytes().decode("utf-8")
    else:
        found = set()
        for case in CASES:
            ref = json.loads((src / case / "reference" / "submit.json").read_text(encoding="utf-8"))
            found.add(ref["payload"]["results"][0]["boptestVersion"])
        if len(found) != 1:
            raise SystemExit(f"version: the reference submit.json files disagree: {sorted(found)}")
        version = found.pop()
    (dst / "version.txt").write_bytes(version.encode("utf-8"))
    return version


README = """# Vendored BOPTEST data

Generated by `scripts/vendor_boptest.py` from the BOPTEST data folder (`ibpsa/project1-boptest`,
version 1.0.0-dev; here read from `../shared/boptest/`), under BOPTEST's licence
(`LICENSE-boptest.md`, copied here). Do not edit by hand; rerun:

    .venv/bin/python scripts/vendor_boptest.py

Contents (per test case `bestest_air/`, `multizone_office_simple_air/`):

* `config.json`, `days.json`, `kpis.json`: BOPTEST test-case configuration (copies).
* `get_inputs.json`, `get_measurements.json`, `get_forecast_points.json`: BOPTEST's exact
  `/inputs`, `/measurements`, `/forecast_points` payloads (copies of `reference/`).
* `weather_mos.npz`: hourly TMY3 columns of the `.mos` weather file (raw values and units:
  time s, temperatures degC, RH %, pressure Pa, radiation Wh/m2, wind deg and m/s, sky cover
  tenths, ceiling m) and the location (lat/lon deg, time zone h). `cases.boundary` turns them into
  BOPTEST's weather (Modelica's Akima spline, docs/boptest.md §2.3).
* `boundary_zoh.npz`: every non-weather boundary column on BOPTEST's internal one-year grid
  (`grid_step_s`: 600 s bestest_air, 900 s multizone), zero-order hold, stored as change points
  `<column>.t` / `<column>.v` (lossless). Multizone `internal_setpoints_occupancy` rebuilt from
  `sim.csv` (docs/boptest.md §2.3 item 4).
* `reference/`: outputs of the real BOPTEST emulator (baseline control) used by tests and
  calibration, and `baseline_kpis_14day.csv` (first 15 rows: official scenarios x prices).

`kpi_conformance/`: BOPTEST's KPI-calculator conformance data (testcase2 trajectory as
`tc2_results.npz`, its boundary data `tc2_boundary_zoh.npz` on a 3600 s grid, `config.json`,
`kpis.json`, expected `*_SingleZone.csv`). `weather_check/deterministic_forecasts.npz`: BOPTEST's
hourly deterministic DRYCOLD `TDryBul`/`HGloHor` forecasts (1000 issue times x 49 lead hours).

`version.txt`: BOPTEST's version file, byte for byte (trailing newline included), as `GET /version`
and the submit payload report it; read back from the reference `submit.json` (`boptestVersion`)
where the data folder lacks the file itself.

Not made by this script (kept when it reruns): `multizone_office_simple_air/chiller_york_ycal0033ee.json`,
the full-load table of BOPTEST's chiller data record (York YCAL0033EE) from the Modelica Buildings
Library (source and commit inside, licence `LICENSE-modelica-buildings.md`), which the multizone
emulator fits its chiller efficiency curve to.
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--src", type=Path, default=REPO.parent / "shared" / "boptest")
    ap.add_argument("--dst", type=Path, default=REPO / "cases" / "data")
    args = ap.parse_args(argv)
    src, dst = args.src.resolve(), args.dst.resolve()
    if not src.is_dir():
        raise SystemExit(f"BOPTEST data folder not found: {src}")
    dst.mkdir(parents=True, exist_ok=True)
    summary = {}
    for case in CASES:
        summary[case] = vendor_case(case, src, dst)
    vendor_kpi_conformance(src, dst)
    vendor_weather_check(src, dst)
    vendor_version(src, dst)
    copy_file(src / "LICENSE-boptest.md", dst / "LICENSE-boptest.md")
    (dst / "README.md").write_text(README)
    total = sum(p.stat().st_size for p in dst.rglob("*") if p.is_file())
    print(json.dumps({"cases": summary, "total_bytes": total}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
