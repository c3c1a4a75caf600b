"""The command line's one error printer: every error is one line ``error: …`` on stderr, never a
traceback.

- A user error is a :class:`bayesval.errors.BayesvalError` (it names the field, the value and where it
  came from) or an :class:`OSError` on a path the user gave (unreadable input, unwritable output):
  exit code :data:`EXIT_USER_ERROR` (2). Notes added to the error on its way
  (:meth:`BaseException.add_note`, e.g. what a failed campaign stored) follow on the same line.
- Anything else is a bug: its traceback goes to a log file (in the command's output folder when it
  has one, else the system's temporary folder), and the line names the error and that file: exit
  code :data:`EXIT_INTERNAL_ERROR` (1).
- click's own usage errors (an option that is not an integer, a missing argument) stay click's, with
  exit code 2 too; Ctrl-C stays click's "Aborted!", exit code 1.

Rich markup in a message is printed as is, never interpreted.
"""

from __future__ import annotations

import functools
import os
import platform
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import click
import typer
from rich.console import Console
from rich.text import Text

from bayesval import __version__
from bayesval.errors import BayesvalError

#: exit code of every user error (click's usage errors use it too)
EXIT_USER_ERROR = 2
#: exit code of an internal error (a bug; the traceback is in the log file the message names)
EXIT_INTERNAL_ERROR = 1

F = TypeVar("F", bound=Callable)


def describe(exc: BaseException) -> str:
    """The one-line message of a user error (an OSError as ``PATH: reason``), its notes appended."""
    if isinstance(exc, OSError) and exc.filename is not None:
        target = f" -> {exc.filename2}" if exc.filename2 is not None else ""
        text = f"{exc.filename}{target}: {exc.strerror or exc}"
    else:
        text = str(exc) or type(exc).__name__
    text = "\n".join([text, *map(str, getattr(exc, "__notes__", ()))])
    return "; ".join(line.strip() for line in text.splitlines() if line.strip())


def print_error(message: str) -> None:
    """Print ``error: message`` as one line on stderr (markup not interpreted, never wrapped)."""
    line = Text.assemble(("error:", "bold red"), " ", message)
    Console(stderr=True, soft_wrap=True, highlight=False).print(line)


def log_folder(kwargs: dict) -> Path:
    """Where an internal error's log goes: the command's ``--out`` folder (a file's folder) if it
    exists, else the system's temporary folder."""
    out = kwargs.get("out")
    if isinstance(out, Path):
        for folder in (out, out.parent):
            if folder.is_dir() and os.access(folder, os.W_OK | os.X_OK):
                return folder
    return Path(tempfile.gettempdir())


def write_log(exc: BaseException, folder: Path) -> Path:
    """Write the command line, the versions and ``exc``'s traceback to a new log file in ``folder``
    (the temporary folder if that fails); return its path."""
    text = "".join([
        f"bayesval {__version__}, Python {platform.python_version()}, {platform.platform()}\n",
        f"time: {time.strftime('%Y-%m-%dT%H:%M:%S%z')}\n",
        f"command: {' '.join(sys.argv)}\n\n",
        *traceback.format_exception(exc),
    ])
    for where in (folder, Path(tempfile.gettempdir())):
        try:
            fd, name = tempfile.mkstemp(prefix="bayesval-error-", suffix=".log", dir=where)
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(text)
            return Path(name)
        except OSError:
            continue
    raise exc  # nowhere to write: the traceback on stderr is all that is left


def print_warning(message: str) -> None:
    """Print ``warning: message`` as one line on stderr (markup not interpreted, never wrapped)."""
    line = Text.assemble(("warning:", "bold yellow"), " ", message)
    Console(stderr=True, soft_wrap=True, highlight=False).print(line)


def user_errors(func: F) -> F:
    """Wrap a command (or an option callback) so a user error ends it with :func:`print_error` and
    exit code 2, and any other error with one line naming its log file and exit code 1."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except (BayesvalError, OSError) as exc:
            print_error(describe(exc))
            raise typer.Exit(EXIT_USER_ERROR) from None
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException):
            raise
        except Exception as exc:
            log = write_log(exc, log_folder(kwargs))
            summary = describe(exc) if str(exc) else type(exc).__name__
            if not summary.startswith(type(exc).__name__):
                summary = f"{type(exc).__name__}: {summary}"
            print_error(f"internal error ({summary}); this is a bug in bayesval: please report it with "
                        f"the traceback in {log}")
            raise typer.Exit(EXIT_INTERNAL_ERROR) from None

    return wrapper  # type: ignore[return-value]
