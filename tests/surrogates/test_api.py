"""Public API, docstring examples and the dependency rule (qpmpc and cases never import torch)."""

from __future__ import annotations

import doctest
import importlib
import subprocess
import sys

import pytest

MODULES = ["surrogates.models", "surrogates.data", "surrogates.dataset", "surrogates.training", "surrogates.surrogate",
           "surrogates.persist", "surrogates.evaluate", "surrogates.linearize", "surrogates.ensemble"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name: str) -> None:
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0


def test_public_names_exist_and_sorted() -> None:
    import surrogates

    assert len(set(surrogates.__all__)) == len(surrogates.__all__)  # order: ruff RUF022 (constants first)
    for name in surrogates.__all__:
        assert hasattr(surrogates, name), name


def test_qpmpc_and_cases_stay_torch_free() -> None:
    code = ("import sys, qpmpc, cases, cases.specs, cases.emulators; "
            "cases.emulators.make_emulator('bestest_air'); print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_linearization_hands_qpmpc_numpy(fitted, tiny_ds) -> None:
    import numpy as np

    from qpmpc import ARXModel
    from tests.surrogates.conftest import history

    m = fitted["mlp"]
    lin = m.linearize(*history(tiny_ds, 0, 5, m.config.lags, 3))
    assert isinstance(lin.model, ARXModel) and lin.model.time_varying and lin.model.horizon == 3
    for a in (lin.model.A, lin.model.B, lin.model.C, lin.model.e, lin.y_bar, lin.u_bar):
        assert type(a) is np.ndarray and a.dtype == np.float64
