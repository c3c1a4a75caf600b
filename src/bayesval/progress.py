"""The progress protocol of long-running stages (campaign, analysis, report).

The library reports progress through it and never draws anything itself; the command line renders
it with rich, the Python API ignores it by default (:class:`NullProgress`).
"""

from __future__ import annotations

from typing import Protocol


class Progress(Protocol):
    """Stage-by-stage progress sink."""

    def start(self, stage: str, total: int | None = None) -> None: ...
    def advance(self, stage: str, n: int = 1, note: str = "") -> None: ...
    def finish(self, stage: str, seconds: float) -> None: ...


class NullProgress:
    """Progress that reports nothing."""

    def start(self, stage: str, total: int | None = None) -> None:
        pass

    def advance(self, stage: str, n: int = 1, note: str = "") -> None:
        pass

    def finish(self, stage: str, seconds: float) -> None:
        pass
