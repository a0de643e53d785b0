"""A progress bar with ETA (rich.progress) that costs nothing when switched off."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["ProgressBar", "progress_bar"]


class ProgressBar:
    """Counts finished runs; draws a rich progress bar when enabled.

    :ivar completed: runs finished so far.
    :ivar total: runs expected (a sequential study raises it as it goes).
    """

    def __init__(self, progress: Any = None, task_id: Any = None, total: int = 0) -> None:
        self._progress = progress
        self._task_id = task_id
        self.completed = 0
        self.total = total

    def advance(self, k: int = 1) -> None:
        """Count ``k`` more finished runs."""
        self.completed += k
        if self._progress is not None:
            self._progress.update(self._task_id, completed=self.completed)

    def set_total(self, total: int) -> None:
        """Change the number of runs expected."""
        self.total = total
        if self._progress is not None:
            self._progress.update(self._task_id, total=total)


@contextmanager
def progress_bar(total: int, description: str, enabled: bool) -> Iterator[ProgressBar]:
    """Yield a :class:`ProgressBar`; with ``enabled`` it is drawn on stderr with an ETA."""
    if not enabled:
        yield ProgressBar(total=total)
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    columns = (
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("runs"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=Console(stderr=True)) as progress:
        task_id = progress.add_task(description, total=total)
        yield ProgressBar(progress, task_id, total)
