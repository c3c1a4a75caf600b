"""The steps of one metric's analysis, timed, each allowed to fail without hiding the others."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any


def failure_text(step: str, exc: BaseException) -> str:
    """One-line description of a failed step: ``"<step> failed: <Error>: <first line>"``."""
    first = str(exc).splitlines()[0] if str(exc) else ""
    return f"{step} failed: {type(exc).__name__}: {first}"


class Steps:
    """Runs named steps, adding each one's wall time to :attr:`seconds` [s].

    A step that raises returns None; its failure goes to :attr:`failures` (by step name: the
    metric's decision is then inconclusive) or, where the caller passes its own list, there (a
    likelihood candidate that fails is passed over, not an error of the metric).
    """

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.failures: dict[str, str] = {}

    def run(self, name: str, fn: Callable[[], Any], failures: list[str] | None = None) -> Any:
        t = time.perf_counter()
        try:
            return fn()
        except Exception as exc:  # one failing step is reported, never hides the other results
            text = failure_text(name, exc)
            if failures is None:
                self.failures.setdefault(name, text)
            else:
                failures.append(text)
            return None
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t
