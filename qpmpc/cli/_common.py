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

__all__ = ["Formatter", "add_case_arguments", "add_command", "check_cases", "finite_float", "fmt",
           "load_case_arguments", "nonnegative_float", "nonnegative_int", "positive_float", "positive_int",
           "resolve_case", "unit_float"]

#: The case a command runs when neither ``--case`` nor ``--case-file`` names one.
DEFAULT_CASE = "bestest_air"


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
    """Format a number in four significant digits, ``missing`` for ``None`` or a non-finite float.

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


# --------------------------------------------------------------------------------------- cases
def add_case_arguments(ap: argparse.ArgumentParser, *, cases: bool = False, emulator: bool = True,
                       name: bool = True) -> None:
    """``--case`` (or ``--cases``), ``--case-file`` and ``--emulator``: the one way a command takes a case.

    Parameters
    ----------
    ap : argparse.ArgumentParser
        The command's parser.
    cases : bool
        ``--cases NAME...`` (several) instead of ``--case NAME``.
    emulator : bool
        Also ``--emulator MODULE:FACTORY`` (commands that run an emulator).
    name : bool
        Add ``--case``/``--cases`` (``False``: only ``--case-file``, for commands whose data name the case).
    """
    if not name:
        pass
    elif cases:
        ap.add_argument("--cases", nargs="+", default=None, metavar="NAME",
                        help="test cases: built-in BOPTEST cases or registered ones (default: the BOPTEST cases, "
                             "or the case of --case-file)")
    else:
        ap.add_argument("--case", default=None, metavar="NAME",
                        help=f"test case: a built-in BOPTEST case or a registered one (default: {DEFAULT_CASE}, "
                             "or the case of --case-file)")
    ap.add_argument("--case-file", action="append", default=None, metavar="TOML",
                    help="register the case of a TOML case file (docs/bring-your-own-building.md); repeatable")
    if emulator:
        ap.add_argument("--emulator", default=None, metavar="MODULE:FACTORY",
                        help="emulator factory of the case, a callable of no arguments (default: the case file's "
                             "'emulator', the embedded emulator of a BOPTEST case)")


def load_case_arguments(args: argparse.Namespace, ap: argparse.ArgumentParser) -> tuple[str, ...]:
    """Register the cases of ``--case-file`` (usage error on a malformed file); their names, in order."""
    from cases.registry import CaseError, load_case_file

    names = []
    for path in getattr(args, "case_file", None) or ():
        try:
            names.append(load_case_file(path).name)
        except CaseError as exc:
            ap.error(f"--case-file: {exc}")
    return tuple(names)


def check_cases(names: Any, ap: argparse.ArgumentParser, flag: str = "--case") -> None:
    """Usage error unless every name is a registered case; the message lists the registered ones."""
    from cases.specs import list_cases

    known = list_cases()
    bad = [n for n in names if n not in known]
    if bad:
        got = bad[0] if flag == "--case" else bad
        ap.error(f"{flag}: expected one of the registered cases {list(known)}, received {got!r} "
                 "(add your own with --case-file, docs/bring-your-own-building.md)")


def _attach_emulator(args: argparse.Namespace, ap: argparse.ArgumentParser, name: str) -> None:
    target = getattr(args, "emulator", None)
    if target is None:
        return
    from cases.registry import CaseError, register_case, registered_spec, resolve_factory
    from cases.specs import get_spec

    try:
        factory = resolve_factory(target, "--emulator")
    except CaseError as exc:
        ap.error(str(exc))
    if registered_spec(name) is None:
        ap.error(f"--emulator: expected a registered case (from --case-file) to attach the factory to, received the "
                 f"built-in case {name!r}")
    register_case(get_spec(name), factory, replace=True)


def resolve_case(args: argparse.Namespace, ap: argparse.ArgumentParser) -> str:
    """Return the case of a command with :func:`add_case_arguments`.

    Registers ``--case-file``, attaches ``--emulator``, checks ``--case``; usage errors name the flag and list the
    registered cases.

    Returns
    -------
    str
        ``--case``, else the (last) case of ``--case-file``, else :data:`DEFAULT_CASE`; also stored
        in ``args.case``.
    """
    loaded = load_case_arguments(args, ap)
    name = args.case if args.case is not None else (loaded[-1] if loaded else DEFAULT_CASE)
    check_cases([name], ap)
    _attach_emulator(args, ap, name)
    args.case = name
    return name


def resolve_cases(args: argparse.Namespace, ap: argparse.ArgumentParser, default: Any) -> list[str]:
    """:func:`resolve_case` for ``--cases``: default ``default``, or the cases of ``--case-file``."""
    loaded = load_case_arguments(args, ap)
    names = list(args.cases if args.cases is not None else (loaded or default))
    check_cases(names, ap, "--cases")
    if getattr(args, "emulator", None) is not None:
        if len(names) != 1:
            ap.error(f"--emulator: expected one case to attach the factory to, received {names}")
        _attach_emulator(args, ap, names[0])
    args.cases = names
    return names
