"""The registry of live tests: one emulator per test id, its lock, start-up, idle reaping and stop."""

from __future__ import annotations

import logging
import threading
import time
import uuid
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from cases.interface import BoptestWarning, Emulator

__all__ = [
    "DEFAULT_TESTCASES",
    "EmulatorFactory",
    "LiveTest",
    "Registry",
    "default_factory",
    "default_testcases",
    "quiet_boptest_warnings",
    "start_emulator",
    "stop_emulator",
]

_log = logging.getLogger("cases.server")

#: Test cases listed by ``GET /testcases`` when none are given explicitly.
DEFAULT_TESTCASES: tuple[str, ...] = ("bestest_air", "multizone_office_simple_air")

EmulatorFactory = Callable[[str], Emulator]


def default_factory(name: str) -> Emulator:
    """Build an embedded emulator through ``cases.emulators.make_emulator`` (lazy import)."""
    try:
        from cases.emulators import make_emulator
    except ImportError as exc:  # pragma: no cover - depends on the emulator package state
        raise LookupError(
            "no emulator factory: cases.emulators.make_emulator is not available "
            f"({exc}); pass factory=... to create_app"
        ) from exc
    return make_emulator(name)


def default_testcases() -> tuple[str, ...]:
    """Test cases with embedded physics (``cases.emulators.available_emulators``), if any."""
    try:
        from cases.emulators import available_emulators

        names = tuple(available_emulators())
    except ImportError:  # pragma: no cover - depends on the emulator package state
        return DEFAULT_TESTCASES
    return names or DEFAULT_TESTCASES


_WARN_GATE_LOCK = threading.Lock()
_WARN_GATE_DEPTH = 0
_WARN_GATE_ENTRY: tuple[Any, ...] = ("ignore", None, BoptestWarning, None, 0)


@contextmanager
def quiet_boptest_warnings() -> Iterator[None]:
    """Ignore :class:`BoptestWarning` while hosted emulator calls are running.

    The server reports warnings in the envelope ``message`` (the emulator's ``last_message``);
    emitting them in a server thread would only print them, or, under ``-W error``, abort the
    request halfway.  ``warnings.catch_warnings`` is not thread-safe, so one shared filter is
    installed while at least one call is in flight (process-wide, reference counted).
    """
    global _WARN_GATE_DEPTH
    with _WARN_GATE_LOCK:
        if _WARN_GATE_DEPTH == 0:
            warnings.filterwarnings("ignore", category=BoptestWarning)  # == _WARN_GATE_ENTRY
        _WARN_GATE_DEPTH += 1
    try:
        yield
    finally:
        with _WARN_GATE_LOCK:
            _WARN_GATE_DEPTH -= 1
            if _WARN_GATE_DEPTH == 0:
                try:
                    # typeshed declares ``warnings.filters`` a Sequence; at runtime it is the module's list
                    warnings.filters.remove(_WARN_GATE_ENTRY)  # type: ignore[attr-defined]
                except ValueError:  # filters were replaced meanwhile (catch_warnings elsewhere)
                    pass
                mutated = getattr(warnings, "_filters_mutated", None)  # invalidates caches
                if callable(mutated):
                    mutated()


@dataclass
class LiveTest:
    """One live test: its emulator, lock and bookkeeping."""

    testid: str
    name: str
    emulator: Emulator | None = None
    lock: threading.Lock = field(default_factory=threading.Lock)
    ready: threading.Event = field(default_factory=threading.Event)
    last_used: float = field(default_factory=time.monotonic)
    busy: int = 0
    scenario_end: bool = False
    failed: str | None = None

    @property
    def status(self) -> str:
        return "Running" if self.ready.is_set() and self.emulator is not None else "Queued"


class Registry:
    """Thread-safe map ``testid -> LiveTest`` with a size limit and idle reaping."""

    def __init__(self, max_tests: int, idle_timeout_s: float) -> None:
        self.max_tests = max_tests
        self.idle_timeout_s = idle_timeout_s
        self._tests: dict[str, LiveTest] = {}
        self._lock = threading.Lock()

    def reap(self) -> list[LiveTest]:
        """Remove and stop every idle test; return them."""
        now = time.monotonic()
        with self._lock:
            expired = [
                t
                for t in self._tests.values()
                if t.busy == 0 and t.ready.is_set() and now - t.last_used > self.idle_timeout_s
            ]
            for t in expired:
                del self._tests[t.testid]
        for t in expired:
            _log.info("test %s (%s) stopped after %.0f s idle", t.testid, t.name, now - t.last_used)
            stop_emulator(t)
        return expired

    def add(self, name: str) -> LiveTest | None:
        """Register a new (queued) test, or return ``None`` when ``max_tests`` are live."""
        self.reap()
        with self._lock:
            if len(self._tests) >= self.max_tests:
                return None
            test = LiveTest(testid=str(uuid.uuid4()), name=name)
            self._tests[test.testid] = test
            return test

    def get(self, testid: str) -> LiveTest | None:
        self.reap()
        with self._lock:
            test = self._tests.get(testid)
            if test is not None:
                test.last_used = time.monotonic()
            return test

    @contextmanager
    def using(self, testid: str) -> Iterator[LiveTest | None]:
        """Hold a test as busy (not reapable) for the duration of a request."""
        self.reap()
        with self._lock:
            test = self._tests.get(testid)
            if test is not None:
                test.busy += 1
                test.last_used = time.monotonic()
        try:
            yield test
        finally:
            if test is not None:
                with self._lock:
                    test.busy -= 1
                    test.last_used = time.monotonic()

    def __contains__(self, testid: object) -> bool:
        with self._lock:
            return testid in self._tests

    def pop(self, testid: str) -> LiveTest | None:
        with self._lock:
            return self._tests.pop(testid, None)

    def pop_all(self) -> list[LiveTest]:
        with self._lock:
            tests = list(self._tests.values())
            self._tests.clear()
            return tests


def stop_emulator(test: LiveTest) -> None:
    """Call the emulator's ``stop`` once no request holds the test; never raise."""
    with test.lock:
        emu, test.emulator = test.emulator, None
        if emu is None:
            return
        try:
            with quiet_boptest_warnings():
                emu.stop()
        except Exception:  # noqa: BLE001 - a failing stop must not take the server down
            _log.exception("stop() of test %s (%s) failed", test.testid, test.name)


def start_emulator(test: LiveTest, factory: EmulatorFactory) -> None:
    """Build the emulator of a queued test (the BOPTEST worker's start-up)."""
    try:
        with quiet_boptest_warnings():
            test.emulator = factory(test.name)
    except Exception as exc:  # noqa: BLE001 - reported to the client
        test.failed = f"{type(exc).__name__}: {exc}"
        _log.exception("could not start test case %s", test.name)
    finally:
        test.last_used = time.monotonic()
        test.ready.set()
