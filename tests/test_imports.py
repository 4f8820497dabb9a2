"""The import direction of docs/design.md §2, read from the source (``ast``), lazy imports included.

Layers and what each may import (besides the standard library and third-party packages):

* ``core`` — ``qpmpc`` except :mod:`qpmpc.loop` and :mod:`qpmpc.cli`: the core only;
* ``cases`` — ``cases``: itself only;
* ``surrogates`` — ``surrogates``: the core and ``cases``;
* ``loop`` — :mod:`qpmpc.loop` (formulation, runner, planners, artefacts): the core and
  ``cases``, never ``surrogates`` (models reach it through Protocols);
* ``cli`` — :mod:`qpmpc.cli` and the ``__main__`` entry points: everything.

No package imports the repository's ``benchmarks``, ``tests`` or ``scripts`` (they are not in
the wheel). ``docs/architecture.md`` draws the same graph; the last test keeps the two equal.
"""

from __future__ import annotations

import ast
import re
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("qpmpc", "surrogates", "cases")
NOT_INSTALLED = ("benchmarks", "tests", "scripts")

#: layer -> the layers it may import.
ALLOWED: dict[str, frozenset[str]] = {
    "core": frozenset({"core"}),
    "cases": frozenset({"cases"}),
    "surrogates": frozenset({"surrogates", "core", "cases"}),
    "loop": frozenset({"loop", "core", "cases"}),
    "cli": frozenset({"cli", "loop", "core", "surrogates", "cases"}),
}


def layer(module: str) -> str | None:
    """The layer of a dotted module name of ours, ``None`` for anything else."""
    parts = module.split(".")
    if parts[0] not in PACKAGES:
        return None
    if parts[-1] == "__main__" or parts[:2] == ["qpmpc", "cli"]:
        return "cli"
    if parts[0] == "qpmpc":
        return "loop" if parts[:2] == ["qpmpc", "loop"] else "core"
    return parts[0]


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def imports(module: str, source: str, is_package: bool = False) -> Iterator[tuple[int, str]]:
    """``(line, imported module)`` of every import in ``source``: module level, in functions, and
    ``importlib.import_module("…")`` / ``__import__("…")`` with a constant name."""
    base = module.split(".") if is_package else module.split(".")[:-1]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = base[:len(base) - node.level + 1]
                target = ".".join([*anchor, *([node.module] if node.module else [])])
            else:
                target = node.module or ""
            for alias in node.names:  # ``from qpmpc import loop`` imports the module qpmpc.loop
                sub = f"{target}.{alias.name}"
                yield node.lineno, sub if sub in MODULES else target
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
            if name in ("import_module", "__import__") and isinstance(node.args[0].value, str):
                yield node.lineno, node.args[0].value


def violations(module: str, source: str, is_package: bool = False) -> list[str]:
    """The wrong arrows of ``module``, one message each (module, line, import, rule)."""
    own = layer(module)
    if own is None:
        return []
    out: list[str] = []
    for line, target in dict.fromkeys(imports(module, source, is_package)):
        top = target.split(".")[0]
        if top in NOT_INSTALLED:
            out.append(f"{module}:{line} imports {target}: `{top}` is not part of the installed packages")
            continue
        theirs = layer(target)
        if theirs is not None and theirs not in ALLOWED[own]:
            out.append(f"{module}:{line} imports {target}: {own} ({module}) may import "
                       f"{', '.join(sorted(ALLOWED[own]))}, not {theirs}")
    return out


def test_every_import_follows_the_direction_of_design_section_2() -> None:
    assert len(MODULES) > 50 and "qpmpc.loop.runner" in MODULES and "qpmpc.cli" in MODULES
    wrong = [v for name, path in MODULES.items()
             for v in violations(name, path.read_text(encoding="utf-8"), path.name == "__init__.py")]
    assert not wrong, "imports against docs/design.md §2:\n" + "\n".join(wrong)


def test_the_checker_sees_lazy_relative_and_dynamic_imports() -> None:
    """The rule can fail: a wrong arrow in any spelling is named with its module and line."""
    src = ("import numpy\n"
           "def f():\n"
           "    from surrogates.pipeline import planning_model\n"
           "    import importlib\n"
           "    importlib.import_module('qpmpc.cli.run')\n")
    found = violations("qpmpc.loop.runner", src)
    assert len(found) == 2 and found[0].startswith("qpmpc.loop.runner:3 imports surrogates.pipeline: loop")
    assert "qpmpc.loop.runner:5 imports qpmpc.cli.run" in found[1]
    assert violations("qpmpc.sqp", "from .loop import runner\n") == [
        "qpmpc.sqp:1 imports qpmpc.loop.runner: core (qpmpc.sqp) may import core, not loop"]
    assert violations("qpmpc", "from qpmpc import loop\n", is_package=True)[0].startswith("qpmpc:1 imports qpmpc.loop")
    assert violations("cases.server", "import qpmpc\n") and violations("surrogates.data", "from qpmpc.loop import x\n")
    assert violations("qpmpc.cli.bench", "import benchmarks.bench_closed_loop\n")
    assert violations("qpmpc.cli.run", "from surrogates.pipeline import planning_model\n") == []
    assert violations("cases.__main__", "from qpmpc.cli.serve import main\n") == []


def _documented_graph() -> dict[str, frozenset[str]]:
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    block = re.search(r"<!-- import-graph -->\s*```text\n(.*?)```", text, re.S)
    assert block, "docs/architecture.md: expected the import graph in a ```text block after <!-- import-graph -->"
    graph = {}
    for line in block.group(1).splitlines():
        m = re.match(r"\s*(\w+)\s+->\s+(.*)$", line)
        if m:
            targets = {t.strip() for t in m.group(2).split(",") if t.strip() and t.strip() != "(nothing else)"}
            graph[m.group(1)] = frozenset(targets | {m.group(1)})
    return graph


def test_architecture_page_draws_the_tested_graph() -> None:
    assert _documented_graph() == ALLOWED
