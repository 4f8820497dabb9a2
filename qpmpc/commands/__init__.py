"""Subcommands of the ``qpmpc`` command line, one module per group.

Every module has ``register(subparsers)``, which adds its parsers and sets ``handler`` (called
with the parsed arguments, returns the exit code) and ``parser`` (for ``parser.error``) as
defaults. Parsers are built without importing torch, cvxpy, clarabel, requests, flask,
``surrogates`` or ``cases``: handlers import what they need, so ``qpmpc --help`` stays fast.

Commands that own their argument parsing elsewhere (``bench``, ``serve``, ``run``) are
*forwarded*: :data:`qpmpc.commands.forward.FORWARDED` maps their names to functions of the
remaining argv.
"""

from __future__ import annotations

import argparse
import math
import textwrap
from collections.abc import Callable
from typing import Any

__all__ = ["Formatter", "add_command", "finite_float", "nonnegative_float", "nonnegative_int",
           "positive_float", "positive_int"]


class Formatter(argparse.RawDescriptionHelpFormatter):
    """Defaults shown after each option's help; description and epilog (examples) kept verbatim.

    A help text that states its default itself (``(default: ...)``), a flag (``store_true``) and
    an option without a default get nothing appended; list defaults print as ``1 1 1``.
    """

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if ("(default" in text or default is None or default is False or default is argparse.SUPPRESS
                or not action.option_strings):
            return text
        shown = " ".join(str(v) for v in default) if isinstance(default, (list, tuple)) else str(default)
        return f"{text} (default: {shown.replace('%', '%%')})"


def add_command(sub: Any, name: str, *, help: str, description: str, epilog: str,
                handler: Callable[[argparse.Namespace], int]) -> argparse.ArgumentParser:
    """Add subcommand ``name`` with the common formatter; its handler and parser become defaults."""
    text = textwrap.fill(description, 92) if "\n" not in description else description
    p = sub.add_parser(name, help=help, description=text, epilog=epilog, formatter_class=Formatter)
    p.set_defaults(handler=handler, parser=p)
    return p


def _checked(kind: Callable[[str], Any], ok: Callable[[Any], bool], expected: str) -> Callable[[str], Any]:
    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {expected}, received {text!r}") from None
        if not ok(value):
            raise argparse.ArgumentTypeError(f"expected {expected}, received {text!r}")
        return value

    parse.__name__ = expected  # argparse names the type in some messages
    return parse


#: argparse ``type=`` converters whose errors say what was expected and what was received
#: (argparse prefixes the flag: ``argument --steps: expected an integer >= 1, received '0'``).
positive_int = _checked(int, lambda v: v >= 1, "an integer >= 1")
nonnegative_int = _checked(int, lambda v: v >= 0, "an integer >= 0")
finite_float = _checked(float, math.isfinite, "a finite number")
positive_float = _checked(float, lambda v: math.isfinite(v) and v > 0, "a positive number")
nonnegative_float = _checked(float, lambda v: math.isfinite(v) and v >= 0, "a non-negative number")
