"""Property test: random feasible MPC problems of every family, every installed backend in both
forms, judged against the independent cvxpy formulation. A "solved" outside tolerance fails.

The CI part runs a few seeded problems per family; the ≥1,000-problem sweep per backend and form
is ``benchmarks/property_sweep.py`` (results in ``benchmarks/RESULTS.md``).
"""

from __future__ import annotations

import pytest

from .conftest import needs_cvxpy
from .problems import FAMILIES, judge, property_configs, property_problem, property_reference

SEEDS = range(2)
_CASES: dict[tuple[str, int], object] = {}


def _case(family: str, seed: int):  # type: ignore[no-untyped-def]
    key = (family, seed)
    if key not in _CASES:
        pb, data = property_problem(seed, family, max_horizon=10)
        _CASES[key] = (pb, data, property_reference(pb, data))
    return _CASES[key]


@needs_cvxpy
@pytest.mark.parametrize("family", FAMILIES)
def test_no_wrong_solved(family: str) -> None:
    wrong = []
    for seed in SEEDS:
        pb, data, ref = _case(family, seed)
        if ref is None:
            continue
        for backend, form in property_configs():
            if backend == "qpsolvers:scs" or (backend == "qpsolvers:proxqp" and form == "condensed"):
                continue  # slow at 1e-6; in the sweep
            verdict, detail = judge(pb, data, backend, form, ref)
            if verdict in ("wrong", "false_infeasible"):
                wrong.append(f"{family} seed {seed} {backend}/{form}: {verdict} {detail}")
    assert not wrong, "\n".join(wrong)


def test_the_judge_catches_a_wrong_solved() -> None:
    """The judge itself can fail: a plan off by 1e-3 in objective is wrong at eps 1e-6."""
    from types import SimpleNamespace

    pb, data = property_problem(0, "definite")
    ref = property_reference(pb, data)
    if ref is None:
        pytest.skip("reference failed")
    fake = SimpleNamespace(objective=ref.objective + 1e-3 * max(1.0, abs(ref.objective)))
    verdict, _ = judge(pb, data, "clarabel", "sparse", fake)
    assert verdict == "wrong"
