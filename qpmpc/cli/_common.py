"""What every command of the ``qpmpc`` command line shares: registration, help format, validators.

Every command module of :mod:`qpmpc.cli` has ``register(subparsers)``, which adds its parsers
with :func:`add_command`: ``handler`` (called with the parsed arguments, returns the exit code)
and ``parser`` (for ``parser.error``) become the parser's defaults. Parsers are built without
importing torch, cvxpy, clarabel, requests, flask, ``surrogates`` or ``cases``: handlers import
what they need, so ``qpmpc --help`` stays fast.
"""

from __future__ import annotations

import argparse
import math
import textwrap
from collections.abc import Callable
from typing import Any

__all__ = ["Formatter", "add_command", "finite_float", "fmt", "nonnegative_float", "nonnegative_int",
           "positive_float", "positive_int", "unit_float"]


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
                handler: Callable[[argparse.Namespace], int] | None) -> argparse.ArgumentParser:
    """Add subcommand ``name`` with the common formatter; its handler and parser become defaults.

    Parameters
    ----------
    sub : argparse subparsers action
        What ``ArgumentParser.add_subparsers`` returned.
    name, help, description, epilog : str
        The command's name, its line in the listing, and its help text (a one-paragraph
        description is wrapped; epilog, usually examples, is kept verbatim).
    handler : callable or None
        Function of the parsed arguments returning the exit code; ``None`` for a command group
        whose subcommands set their own.

    Returns
    -------
    argparse.ArgumentParser
        The command's parser, to add its arguments to.
    """
    text = textwrap.fill(description, 92) if "\n" not in description else description
    p = sub.add_parser(name, help=help, description=text, epilog=epilog, formatter_class=Formatter)
    p.set_defaults(handler=handler, parser=p)
    return p


def fmt(value: Any, missing: str = "\u2014") -> str:
    """A number in four significant digits, ``missing`` for ``None`` or a non-finite float.

    >>> fmt(0.0123456), fmt(None), fmt(float("nan"), missing="-")
    ('0.01235', '\u2014', '-')
    """
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return missing
    return f"{value:.4g}"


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
unit_float = _checked(float, lambda v: 0.0 <= v <= 1.0, "a number in [0, 1]")
