"""The exit-code rule of every entry point (documented in the README).

0: the work asked for is complete. 1: it ran but is not complete or failed (impacts not done or failed,
a model not trained, a check that found damage). 2: input refused (a bad option, config, spec or file);
the message names the field and its allowed range. Python tracebacks are for bugs only.
"""
from __future__ import annotations

import sys
from typing import Callable

from .validation import InputError

EXIT_OK = 0
EXIT_INCOMPLETE = 1
EXIT_INPUT = 2


class IncompleteError(RuntimeError):
    """The run finished without completing its work (the message says what is missing)."""


def run_main(main: Callable[[], int | None], prog: str) -> int:
    """Call an entry point's main(), mapping InputError → 2 and IncompleteError → 1 with one-line messages."""
    try:
        code = main()
    except InputError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except IncompleteError as exc:
        print(f"{prog}: incomplete: {exc}", file=sys.stderr)
        return EXIT_INCOMPLETE
    return EXIT_OK if code is None else int(code)
