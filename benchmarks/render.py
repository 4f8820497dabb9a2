"""Markdown tables generated from the committed CSV results.

Every table of the results Markdown under ``benchmarks/`` is generated from a CSV file of
``benchmarks/results/``. A generated table sits between two marker lines::

    <!-- table: results/qp.csv -->
    | size | configuration | ... |
    |---|---|---|
    ...
    <!-- end table -->

The path is relative to ``benchmarks/``. ``<!-- table: results/x.csv case=bestest_air -->`` keeps
the rows whose column ``case`` equals ``bestest_air`` and leaves that column out;
``call~numpy`` keeps the rows whose column ``call`` contains ``numpy`` (the column stays). Cells
are copied as they are (the CSV holds the numbers as the benchmark printed them).

Usage (from the repository root)::

    python benchmarks/render.py                        # rewrite every generated table from its CSV
    python benchmarks/render.py --check                # exit 1 if a committed table differs from its CSV
    python benchmarks/render.py import TABLE.md OUT.csv [--table N]  # a printed Markdown table to CSV

Scripts write their results with :func:`write_table`: ``--output FILE.csv`` gives CSV, any other
suffix the Markdown table.
"""

from __future__ import annotations

import argparse
import csv
import io
import re
import sys
from collections.abc import Sequence
from pathlib import Path

#: ``benchmarks/``: the base of the paths in the markers.
BENCHMARKS = Path(__file__).resolve().parent

_BEGIN = re.compile(r"^<!-- table: (?P<path>\S+)(?P<filters>(?: \w+[=~]\S+)*) -->$")
_END = "<!-- end table -->"

Table = tuple[list[str], list[list[str]]]


def markdown(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """The Markdown table of ``header`` and ``rows``.

    Parameters
    ----------
    header : sequence of str
        Column names.
    rows : sequence of sequence of str
        Cells, one sequence per row, each as long as ``header``.

    Returns
    -------
    str
        The table, one line per row, without a trailing newline.
    """
    for i, row in enumerate(rows):
        if len(row) != len(header):
            raise ValueError(f"row {i}: expected {len(header)} cells (the header's), got {len(row)}: {list(row)}")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def parse_markdown(text: str, index: int = 0) -> Table:
    """Header and rows of a Markdown table in ``text`` (the inverse of :func:`markdown`).

    Parameters
    ----------
    text : str
        Text holding one or more Markdown tables.
    index : int, default 0
        Which table: 0 the first, 1 the second, and so on.

    Returns
    -------
    tuple of (list of str, list of list of str)
        The header and the rows.
    """
    lines = [ln.strip() for ln in text.splitlines()]
    starts = [i for i, ln in enumerate(lines)
              if ln.startswith("|") and (i == 0 or not lines[i - 1].startswith("|"))]
    if index >= len(starts):
        raise ValueError(f"expected at least {index + 1} Markdown table(s), found {len(starts)}")
    start = starts[index]
    if start + 1 >= len(lines) or not set(lines[start + 1]) <= set("|-: "):
        raise ValueError(f"table {index}: expected a '|---|' line under the header {lines[start]!r}")
    table = []
    for ln in lines[start:]:
        if not ln.startswith("|"):
            break
        if not ln.endswith("|") or len(ln) < 2:
            raise ValueError(f"expected a table line that starts and ends with '|', got {ln!r}")
        table.append([c.strip() for c in ln[1:-1].split("|")])
    return table[0], table[2:]


def read_csv(path: str | Path) -> Table:
    """Header and rows of a CSV file (every cell a string)."""
    with Path(path).open(newline="", encoding="utf-8") as fh:
        records = list(csv.reader(fh))
    if not records:
        raise ValueError(f"{path}: expected a header line, the file is empty")
    return records[0], records[1:]


def to_csv(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """The CSV text of ``header`` and ``rows`` (``\\n`` line ends)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buf.getvalue()


def write_table(path: str | Path, header: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
    """Write a result table: CSV if ``path`` ends in ``.csv``, the Markdown table otherwise."""
    path = Path(path)
    text = to_csv(header, rows) if path.suffix == ".csv" else markdown(header, rows) + "\n"
    path.write_text(text, encoding="utf-8")


def render(path: str | Path, filters: dict[str, str] | None = None, contains: dict[str, str] | None = None) -> str:
    """The Markdown table of a CSV file, restricted to the rows that match ``filters`` and ``contains``.

    Parameters
    ----------
    path : str or Path
        The CSV file.
    filters : dict, optional
        Column name -> value: keep the rows with that value; the filtered columns are left out.
    contains : dict, optional
        Column name -> text: keep the rows whose cell contains the text; the columns stay.

    Returns
    -------
    str
        The Markdown table.
    """
    header, rows = read_csv(path)
    filters, contains = filters or {}, contains or {}
    for col in [*filters, *contains]:
        if col not in header:
            raise ValueError(f"{path}: filter column {col!r} is not in the header {header}")
    keep = [i for i, c in enumerate(header) if c not in filters]
    rows = [r for r in rows if all(r[header.index(c)] == v for c, v in filters.items())
            and all(v in r[header.index(c)] for c, v in contains.items())]
    if not rows:
        raise ValueError(f"{path}: no row matches {filters} {contains}")
    return markdown([header[i] for i in keep], [[r[i] for i in keep] for r in rows])


def render_document(text: str, base: Path = BENCHMARKS) -> str:
    """``text`` with every generated table replaced by the rendering of its CSV."""
    out: list[str] = []
    lines = text.split("\n")
    i = 0
    while i < len(lines):
        out.append(lines[i])
        m = _BEGIN.match(lines[i])
        i += 1
        if m is None:
            continue
        end = next((j for j in range(i, len(lines)) if lines[j] == _END), None)
        if end is None:
            raise ValueError(f"line {i}: {lines[i - 1]!r} has no {_END!r} after it")
        terms = [re.match(r"(\w+)([=~])(\S+)$", t).groups() for t in m["filters"].split()]
        filters = {c: v for c, op, v in terms if op == "="}
        contains = {c: v for c, op, v in terms if op == "~"}
        out += render(base / m["path"], filters, contains).split("\n")
        out.append(_END)
        i = end + 1
    return "\n".join(out)


def documents(base: Path = BENCHMARKS) -> list[Path]:
    """The Markdown files under ``base`` that hold at least one generated table."""
    return sorted(p for p in base.rglob("*.md") if "<!-- table: " in p.read_text(encoding="utf-8"))


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: rewrite, check, or import tables (see the module docstring)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["import"]:
        ap = argparse.ArgumentParser(prog="render.py import", description="a Markdown table to CSV")
        ap.add_argument("table", type=Path, help="Markdown file whose first table is read")
        ap.add_argument("output", type=Path, help="CSV file to write")
        ap.add_argument("--table", dest="table_index", type=int, default=0, metavar="N",
                        help="the N-th table of the file, from 0 (default 0)")
        a = ap.parse_args(argv[1:])
        write_table(a.output, *parse_markdown(a.table.read_text(encoding="utf-8"), a.table_index))
        return 0
    ap = argparse.ArgumentParser(prog="render.py", description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only compare; exit 1 on a difference")
    a = ap.parse_args(argv)
    stale = []
    for doc in documents():
        text = doc.read_text(encoding="utf-8")
        new = render_document(text)
        if new != text:
            stale.append(doc)
            if not a.check:
                doc.write_text(new, encoding="utf-8")
    for doc in stale:
        print(f"{'differs from its CSV' if a.check else 'rewritten'}: {doc.relative_to(BENCHMARKS.parent)}")
    return 1 if a.check and stale else 0


if __name__ == "__main__":
    raise SystemExit(main())
