"""benchmarks/render.py: the committed result tables are the renderings of their CSV files."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / "benchmarks"
#: CSV files of benchmarks/results/ that other benchmarks write and render themselves.
OTHERS = ("builder_", "qp_certificate", "property_sweep")


def _render():
    spec = importlib.util.spec_from_file_location("bench_render", BENCHMARKS / "render.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


render = _render()


def test_a_committed_csv_renders_to_its_rows():
    header, rows = render.read_csv(BENCHMARKS / "results" / "qp.csv")
    text = render.render(BENCHMARKS / "results" / "qp.csv")
    lines = text.split("\n")
    assert lines[0] == "| " + " | ".join(header) + " |"
    assert lines[1] == "|" + "---|" * len(header)
    assert lines[2] == "| S1 | qpmpc osqp (tuned) | 0.175 | 0.753 | 0.099 | 0.676 | 40 | 6.0e-05 | 6.4e-03 | 0 |"
    assert len(lines) == 2 + len(rows)
    assert render.parse_markdown(text) == (header, rows)  # Markdown -> CSV -> Markdown is the identity


@pytest.mark.parametrize("doc", render.documents(), ids=lambda p: str(p.relative_to(BENCHMARKS)))
def test_committed_markdown_equals_the_rendering_of_its_csv(doc):
    text = doc.read_text(encoding="utf-8")
    assert render.render_document(text) == text, f"run: python benchmarks/render.py ({doc.name} is stale)"


def test_every_results_file_has_generated_tables_and_every_csv_is_rendered():
    docs = render.documents()
    names = {p.relative_to(BENCHMARKS).as_posix() for p in docs}
    assert {"RESULTS.md", "RESULTS_closed_loop.md", "RESULTS_emulator.md", "RESULTS_generation.md",
            "RESULTS_paper_tables.md", "RESULTS_surrogates.md", "studies/RESULTS_studies.md"} <= names
    used = set()
    for doc in docs:
        used |= set(re.findall(r"<!-- table: results/(\S+)", doc.read_text(encoding="utf-8")))
    ours = {p.name for p in (BENCHMARKS / "results").glob("*.csv") if not p.name.startswith(OTHERS)}
    assert ours <= used, f"CSV files that no results file renders: {sorted(ours - used)}"


def test_no_tmp_paths_in_the_benchmark_docs():
    for doc in [*BENCHMARKS.rglob("*.md"), *BENCHMARKS.rglob("*.json"), *BENCHMARKS.rglob("*.csv")]:
        assert "/tmp" not in doc.read_text(encoding="utf-8"), doc


def test_filters_select_rows_and_drop_the_filtered_column(tmp_path):
    path = tmp_path / "t.csv"
    render.write_table(path, ["case", "x", "y"], [["a", "1", ""], ["b", "2", "3"], ["a", "4", "5"]])
    assert render.render(path, {"case": "a"}) == "| x | y |\n|---|---|\n| 1 |  |\n| 4 | 5 |"
    doc = "intro\n<!-- table: t.csv case=b -->\nstale\n<!-- end table -->\nend"
    assert render.render_document(doc, tmp_path) == (
        "intro\n<!-- table: t.csv case=b -->\n| x | y |\n|---|---|\n| 2 | 3 |\n<!-- end table -->\nend")
    assert render.render(path, contains={"y": "5"}) == "| case | x | y |\n|---|---|---|\n| a | 4 | 5 |"
    doc = "<!-- table: t.csv case=a x~4 -->\n<!-- end table -->"
    assert render.render_document(doc, tmp_path) == (
        "<!-- table: t.csv case=a x~4 -->\n| x | y |\n|---|---|\n| 4 | 5 |\n<!-- end table -->")
    with pytest.raises(ValueError, match="filter column 'zone' is not in the header"):
        render.render(path, {"zone": "a"})
    with pytest.raises(ValueError, match="no row matches"):
        render.render(path, {"case": "c"})
    with pytest.raises(ValueError, match="has no '<!-- end table -->' after it"):
        render.render_document("<!-- table: t.csv -->\n| x |", tmp_path)


def test_write_table_picks_the_format_by_suffix_and_import_reads_the_nth_table(tmp_path):
    header, rows = ["a", "b"], [["1", "x, y"]]
    render.write_table(tmp_path / "t.csv", header, rows)
    render.write_table(tmp_path / "t.md", header, rows)
    assert (tmp_path / "t.csv").read_text() == 'a,b\n1,"x, y"\n'
    assert (tmp_path / "t.md").read_text() == "| a | b |\n|---|---|\n| 1 | x, y |\n"
    (tmp_path / "two.md").write_text("Title\n\n| a |\n|---|\n| 1 |\n\ntext\n\n| c | d |\n|---|---|\n| 2 | 3 |\n")
    assert render.main(["import", str(tmp_path / "two.md"), str(tmp_path / "second.csv"), "--table", "1"]) == 0
    assert render.read_csv(tmp_path / "second.csv") == (["c", "d"], [["2", "3"]])
    with pytest.raises(ValueError, match="expected 2 cells"):
        render.markdown(["a", "b"], [["1"]])
    with pytest.raises(ValueError, match="expected at least 3 Markdown table"):
        render.parse_markdown((tmp_path / "two.md").read_text(), 2)
