"""A refused option value named as typed: ``--jobs 0: Input should be greater than or equal
to 1``. The parser's own wording (``Invalid value for '--jobs' / '-j': ...``) names every
spelling of the option but not the value, and a script that built the command line cannot
tell from it which of its values was wrong."""

from __future__ import annotations

import re
from collections.abc import Sequence

import typer


def typed_value(opts: Sequence[str], argv: Sequence[str]) -> tuple[str, str] | None:
    """(the option as typed, its value) for the last use in ``argv`` of one of ``opts``
    (``--jobs 0``, ``--jobs=0``, ``-j0``); None if none has a value there."""
    found = None
    for i, token in enumerate(argv):
        if token == "--":
            break
        for opt in opts:
            if token == opt and i + 1 < len(argv):
                found = (opt, argv[i + 1])
            elif opt.startswith("--") and token.startswith(opt + "="):
                found = (opt, token[len(opt) + 1:])
            elif len(opt) == 2 and not opt.startswith("--") and token.startswith(opt) \
                    and len(token) > 2 and not token.startswith("--"):
                found = (opt, token[2:])
    return found


def bad_value_message(exc: Exception, argv: Sequence[str]) -> str | None:
    """``OPTION VALUE: reason`` for a value the parser refused (a number out of range, not a
    number) whose reason does not repeat it; None for any other error (the parser's message
    stands)."""
    if type(exc) is not typer.BadParameter:
        return None  # a missing option or argument (subclasses) has no value to repeat
    param = getattr(exc, "param", None)
    if param is None or getattr(param, "param_type_name", None) != "option":
        return None
    typed = typed_value([*param.opts, *param.secondary_opts], argv)
    if typed is None or re.search(rf"(?<![\w.]){re.escape(typed[1])}(?![\w.])", exc.message):
        return None  # the reason names the value already
    return f"{typed[0]} {typed[1]}: {exc.message}"
