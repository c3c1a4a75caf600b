"""The command line's one error printer: a user error is one line ``error: …`` on stderr, exit code 2.

A user error is a :class:`bayesval.errors.BayesvalError` (it names the field, the value and where it
came from) or an :class:`OSError` on a path the user gave (unreadable input, unwritable output).
Rich markup in the message is printed as is, never interpreted. Anything else is a bug and keeps
its traceback; click's own usage errors (an option that is not an integer, a missing argument) stay
click's, with exit code 2 too.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import TypeVar

import typer
from rich.console import Console
from rich.text import Text

from bayesval.errors import BayesvalError

#: exit code of every user error (click's usage errors use it too)
EXIT_USER_ERROR = 2

F = TypeVar("F", bound=Callable)


def describe(exc: BaseException) -> str:
    """The one-line message of a user error (an OSError as ``PATH: reason``)."""
    if isinstance(exc, OSError) and exc.filename is not None:
        target = f" -> {exc.filename2}" if exc.filename2 is not None else ""
        text = f"{exc.filename}{target}: {exc.strerror or exc}"
    else:
        text = str(exc) or type(exc).__name__
    return "; ".join(line.strip() for line in text.splitlines() if line.strip())


def print_error(message: str) -> None:
    """Print ``error: message`` as one line on stderr (markup not interpreted, never wrapped)."""
    line = Text.assemble(("error:", "bold red"), " ", message)
    Console(stderr=True, soft_wrap=True, highlight=False).print(line)


def print_warning(message: str) -> None:
    """Print ``warning: message`` as one line on stderr (markup not interpreted, never wrapped)."""
    line = Text.assemble(("warning:", "bold yellow"), " ", message)
    Console(stderr=True, soft_wrap=True, highlight=False).print(line)


def user_errors(func: F) -> F:
    """Wrap a command (or an option callback) so a user error ends it with :func:`print_error` and
    exit code 2, without a traceback."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except (BayesvalError, OSError) as exc:
            print_error(describe(exc))
            raise typer.Exit(EXIT_USER_ERROR) from None

    return wrapper  # type: ignore[return-value]
