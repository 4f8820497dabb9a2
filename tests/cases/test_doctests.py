"""The docstring examples of the cases modules that have them run as written."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["cases.clock", "cases.emulators.multizone_office_simple_air"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name: str) -> None:
    mod = importlib.import_module(name)
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
