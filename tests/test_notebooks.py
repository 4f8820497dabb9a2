"""Every notebook in notebooks/ runs top to bottom (code cells executed in one namespace).

Notebooks read ``QPMPC_NOTEBOOK_CI=1`` in their first code cell and then use tiny settings (each
notebook says which, and what its own settings are); temporary folders they create go under
pytest's ``tmp_path``.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs(path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("QPMPC_NOTEBOOK_CI", "1")
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    nb = json.loads(path.read_text(encoding="utf-8"))
    namespace: dict[str, object] = {"__name__": "__notebook__"}
    for k, cell in enumerate(nb["cells"]):
        if cell["cell_type"] != "code":
            continue
        code = "".join(cell["source"])
        exec(compile(code, f"{path.name}[cell {k}]", "exec"), namespace)  # noqa: S102 - our own notebooks


def test_there_are_notebooks() -> None:
    assert NOTEBOOKS
