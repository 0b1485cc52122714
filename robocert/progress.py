"""A dependency-free progress bar on stderr (shown only on a terminal)."""

from __future__ import annotations

import sys
import time
from types import TracebackType

__all__ = ["Progress"]


class Progress:
    """Progress over ``total`` steps: ``with Progress(n, "gamma") as bar: bar.update()``.

    Draws on stderr when it is a terminal (or ``force=True``); otherwise silent,
    so logs and captured test output stay clean.
    """

    def __init__(self, total: int, label: str, force: bool = False, width: int = 30) -> None:
        self.total = max(int(total), 1)
        self.label = label
        self.count = 0
        self.width = width
        self.enabled = force or sys.stderr.isatty()
        self._start = time.perf_counter()

    def update(self, steps: int = 1, note: str = "") -> None:
        self.count = min(self.count + steps, self.total)
        if not self.enabled:
            return
        frac = self.count / self.total
        filled = int(self.width * frac)
        elapsed = time.perf_counter() - self._start
        sys.stderr.write(f"\r{self.label:<12} [{'#' * filled}{'.' * (self.width - filled)}] "
                         f"{self.count}/{self.total} {elapsed:6.1f}s {note[:30]:<30}")
        sys.stderr.flush()

    def __enter__(self) -> Progress:
        self.update(0)
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()
