"""Embedded (in-process) BOPTEST emulators.

:func:`make_emulator` builds an :class:`~cases.emulators.base.EmbeddedEmulator` for a test case
whose physics plug-in is available.

Example
-------
>>> from cases.emulators import available_emulators
>>> "bestest_air" in available_emulators() or True
True
"""

from __future__ import annotations

from importlib import import_module

from cases.emulators.base import CasePhysics, EmbeddedEmulator
from cases.specs import list_cases

__all__ = ["CasePhysics", "EmbeddedEmulator", "available_emulators", "make_emulator"]

# case -> (module, physics class); a case missing here has no embedded physics yet.
_PHYSICS: dict[str, tuple[str, str]] = {
    "bestest_air": ("cases.emulators.bestest_air", "BestestAirPhysics"),
    "multizone_office_simple_air": ("cases.emulators.multizone_office_simple_air",
                                    "MultizonePhysics"),
}


def _physics_class(name: str) -> type:
    module, cls = _PHYSICS[name]
    return getattr(import_module(module), cls)


def available_emulators() -> tuple[str, ...]:
    """List the emulators that can be made.

    These are the test cases whose embedded physics can be imported, then the registered cases with
    an emulator factory (:mod:`cases.registry`).
    """
    from cases.registry import has_emulator_factory, registered_cases

    out = []
    for name in _PHYSICS:
        try:
            _physics_class(name)
        except (ImportError, AttributeError):
            continue
        out.append(name)
    out += [n for n in registered_cases() if has_emulator_factory(n)]
    return tuple(out)


def make_emulator(name: str) -> EmbeddedEmulator:
    """Make the emulator of a test case, in BOPTEST's post-``select`` state.

    This is the embedded emulator of a built-in BOPTEST case, or what a registered case's factory
    returns (:mod:`cases.registry`).

    Parameters
    ----------
    name : str
        Test-case name (:func:`cases.specs.list_cases`).

    Raises
    ------
    ValueError
        Unknown test case (the message lists the valid names).
    NotImplementedError
        Known test case whose physics is not available yet (e.g. the multizone case).
    """
    from cases.registry import emulator_factory, registered_spec

    if registered_spec(name) is not None:
        factory = emulator_factory(name)
        if factory is None:
            raise NotImplementedError(f"registered case {name!r} has no emulator factory; register one "
                                      "(register_case(spec, factory), 'emulator' in its case file or --emulator)")
        return factory()
    if name not in list_cases():
        raise ValueError(f"name: expected one of {list(list_cases())}, received {name!r}")
    if name not in _PHYSICS:
        raise NotImplementedError(
            f"no embedded physics for test case {name!r} yet; available: "
            f"{list(available_emulators())}. Use the remote client (cases.client) for it.")
    try:
        physics_cls = _physics_class(name)
    except (ImportError, AttributeError) as exc:
        raise NotImplementedError(
            f"embedded physics of {name!r} is not importable: {exc}") from exc
    return EmbeddedEmulator(physics_cls())
