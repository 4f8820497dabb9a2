"""The examples in the public docstrings run."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = [
    "qpmpc.qp",
    "qpmpc.arx",
    "qpmpc.problem",
    "qpmpc.build",
    "qpmpc.options",
    "qpmpc.solver",
    "qpmpc.backends",
    "qpmpc.backends.osqp_",
    "qpmpc.backends.clarabel_",
    "qpmpc.backends.piqp_",
    "qpmpc.backends.daqp_",
    "qpmpc.demo",
    "qpmpc.bench",
    "qpmpc.backends.qpsolvers_",
    "qpmpc.reference",
    "qpmpc.controller",
    "qpmpc.sqp",
    "qpmpc.prediction",
    "qpmpc.baselines",
    "qpmpc.export",
    "qpmpc.examples",
    "qpmpc.loop.formulation",
    "qpmpc.loop.planners",
    "qpmpc.loop.runner",
    "qpmpc.loop.scaling",
]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name: str) -> None:
    mod = importlib.import_module(name)
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0


def test_public_names_exist() -> None:
    import qpmpc

    assert sorted(qpmpc.__all__) == qpmpc.__all__
    for name in qpmpc.__all__:
        assert hasattr(qpmpc, name), name
