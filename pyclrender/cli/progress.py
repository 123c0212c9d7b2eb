"""A one-line progress bar on stderr (redrawn in place on a terminal, sparse lines otherwise)."""
from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, label: str, total: float, unit: str = "", stream=None, enabled: bool = True):
        self.label, self.total, self.unit = label, float(total), unit
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last = 0.0

    def update(self, done: float, extra: str = "") -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        final = done >= self.total
        if not final and now - self._last < (0.2 if self.tty else 5.0):
            return
        self._last = now
        frac = min(1.0, done / self.total) if self.total > 0 else 1.0
        bar = "#" * int(frac * 30)
        line = f"{self.label} [{bar:<30}] {frac * 100:5.1f}% {done:g}/{self.total:g}{self.unit} {extra}"
        if self.tty:
            self.stream.write("\r" + line + ("\n" if final else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()
