"""Progress reporting: the protocol the pipeline reports through, and its renderers.

The campaign, the analyses and the report report by *stage* (``"campaign"``, ``"analysis"``,
``"report"``): ``start`` with the total number of steps (``None`` if unknown), ``advance`` per step
done, ``finish`` with the stage's wall time, and ``warn`` with what the user must hear of even without
bars (a Dask worker lost, a stored campaign replaced). They never draw anything themselves; the
caller passes a :class:`Progress` — :class:`NullProgress` (silent), or :class:`RichProgress` (the
command line's bars on stderr; with ``bars=False`` only the warnings). ``rich`` is imported only when
a :class:`RichProgress` is made.

Two rules let a stage be reported by nested callers (the study starts ``"campaign"`` with the
study's sample count, then the campaign starts it again with the stored one on ``--resume``):
starting a stage that is running updates its total and steps done; finishing a stage that is not
running does nothing.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, Protocol

#: what one step of a stage is, for the rate column
UNITS = {"campaign": "samples", "analysis": "metrics"}


class Progress(Protocol):
    """Stage-by-stage progress sink."""

    def start(self, stage: str, total: int | None = None, done: int = 0) -> None:
        """Stage ``stage`` begins: ``total`` steps (``None``: unknown), ``done`` of them already done
        (e.g. the chunks a resumed campaign finds stored)."""

    def advance(self, stage: str, n: int = 1, note: str = "") -> None:
        """``n`` more steps of ``stage`` are done; ``note`` says which (e.g. ``"TC1 peak_yaw_rate"``)."""

    def finish(self, stage: str, seconds: float) -> None:
        """Stage ``stage`` is complete after ``seconds`` of wall time."""

    def warn(self, stage: str, message: str) -> None:
        """Something the user should know during ``stage`` that does not stop it (one line)."""


class NullProgress:
    """Progress that reports nothing."""

    def start(self, stage: str, total: int | None = None, done: int = 0) -> None:
        pass

    def advance(self, stage: str, n: int = 1, note: str = "") -> None:
        pass

    def finish(self, stage: str, seconds: float) -> None:
        pass

    def warn(self, stage: str, message: str) -> None:
        pass


class RichProgress:
    """Renders the stages as rich progress bars on ``console`` (default: stderr), one at a time.

    A stage with a total shows bar, steps done / total, rate and time left; one without a total (the
    report) a spinner and the time elapsed, never "0/?". On a console that is not a terminal (a log
    file, a pipe) no bars are drawn, only one line per finished stage. With ``bars=False`` (the
    command line's ``--no-progress``) nothing is drawn but the warnings. Use it as a context manager
    (or call :meth:`close`) so a bar left running by an error is stopped.
    """

    def __init__(self, console: Any = None, bars: bool = True) -> None:
        from rich.console import Console

        self.console = console if console is not None else Console(stderr=True)
        self.bars = bars
        self._bar: Any = None  # rich.progress.Progress of the running stage
        self._task: Any = None
        self._stage: str | None = None
        self._total: int | None = None

    # -- the protocol
    def start(self, stage: str, total: int | None = None, done: int = 0) -> None:
        if stage == self._stage:  # started again by a nested caller that knows better
            self._total = total
            if self._bar is not None:
                self._bar.update(self._task, total=total, completed=done, initial=done)
            return
        self.close()
        self._stage, self._total = stage, total
        if not self.console.is_terminal or not self.bars:
            return
        self._bar = self._make_bar(stage, total)
        self._bar.start()
        self._task = self._bar.add_task(stage, total=total, completed=done, initial=done, note="")

    def advance(self, stage: str, n: int = 1, note: str = "") -> None:
        if stage == self._stage and self._bar is not None:
            self._bar.update(self._task, advance=n, note=note)

    def finish(self, stage: str, seconds: float) -> None:
        if stage != self._stage:
            return
        total = self._total
        self.close()
        if not self.bars:
            return
        size = f" ({total} {UNITS.get(stage, 'steps')})" if total is not None else ""
        self.console.print(f"[green]✓[/] {stage}{size} [dim]{seconds:.1f} s[/]", highlight=False)

    def warn(self, stage: str, message: str) -> None:
        """One yellow line ``stage: message`` (above a running bar, which keeps running)."""
        from rich.text import Text

        self.console.print(Text(f"{stage}: {message}", style="yellow"), soft_wrap=True, highlight=False)

    # -- lifetime
    def close(self) -> None:
        """Stop the running bar, if any (leaving its last state on the terminal)."""
        if self._bar is not None:
            self._bar.stop()
        self._bar = self._task = self._stage = self._total = None

    def __enter__(self) -> RichProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _make_bar(self, stage: str, total: int | None):
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            ProgressColumn,
            SpinnerColumn,
            TextColumn,
            TimeElapsedColumn,
        )
        from rich.progress import Progress as Bar
        from rich.text import Text

        def rate(task) -> float | None:
            """Steps per second since the stage started (steps done before it, e.g. stored chunks on
            resume, not counted): steady even when steps arrive in bursts."""
            steps = task.completed - task.fields["initial"]
            return steps / task.elapsed if task.elapsed and steps > 0 else None

        class RateColumn(ProgressColumn):
            def render(self, task) -> Text:
                r = rate(task)
                text = "–" if r is None else f"{r:,.0f}" if r >= 10 else f"{r:.2g}"
                return Text(f"{text} {unit}/s", style="progress.data.speed")

        class EtaColumn(ProgressColumn):
            def render(self, task) -> Text:
                r = rate(task)
                if task.finished or r is None:
                    return Text("ETA -:--:--" if not task.finished else "", style="progress.remaining")
                s = int(round((task.total - task.completed) / r))
                return Text(f"ETA {s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}", style="progress.remaining")

        unit = UNITS.get(stage, "steps")
        if total is None:
            columns = [SpinnerColumn(), TextColumn("[bold]{task.description}"), TimeElapsedColumn(),
                       TextColumn("{task.fields[note]}", markup=False)]
        else:
            columns = [TextColumn("[bold]▶ {task.description}"), BarColumn(), MofNCompleteColumn(),
                       TextColumn(unit), RateColumn(), EtaColumn(), TimeElapsedColumn(),
                       TextColumn("{task.fields[note]}", markup=False)]
        return Bar(*columns, console=self.console, transient=False)


class _Warnings:
    """A :class:`Progress` written before ``warn`` existed, its warnings sent to :mod:`warnings`."""

    def __init__(self, progress: Any) -> None:
        self._progress = progress

    def start(self, stage: str, total: int | None = None, done: int = 0) -> None:
        self._progress.start(stage, total, done)

    def advance(self, stage: str, n: int = 1, note: str = "") -> None:
        self._progress.advance(stage, n, note)

    def finish(self, stage: str, seconds: float) -> None:
        self._progress.finish(stage, seconds)

    def warn(self, stage: str, message: str) -> None:
        import warnings

        warnings.warn(f"{stage}: {message}", RuntimeWarning, stacklevel=2)


@contextmanager
def reporting(progress: Progress | bool | None, *, warnings: bool = False) -> Iterator[Progress]:
    """``progress`` as a :class:`Progress` for the ``with`` block: an object is itself (one without
    ``warn`` sends its warnings to :mod:`warnings`); ``True`` a :class:`RichProgress` on stderr,
    closed at the end of the block; ``False``/``None`` silence — or, with ``warnings=True`` (the
    command line), a :class:`RichProgress` that prints only the warnings."""
    if progress is True or (warnings and progress in (None, False)):
        with RichProgress(bars=progress is True) as bars:
            yield bars
    elif progress is None or progress is False:
        yield NullProgress()
    elif not callable(getattr(progress, "warn", None)):
        yield _Warnings(progress)
    else:
        yield progress
