"""Progress of long work, on a terminal and in a log file.

:func:`progress_bar` is the library's one way to report progress. On a terminal it is a tqdm bar. When stderr is
not a terminal (``dvc repro > log``, CI, a batch job), tqdm would hide its bar; there the same counter instead writes
one plain line every ``interval_s`` seconds and one at the end, so a log shows how far a 25-minute stage has come
and how long it has left::

    evaluate 1/2, our planners: 540/1200 run (45 %), 312 s elapsed, about 381 s left

The estimate is linear in the count, so work whose items differ in cost counts each kind on its own counter (as
``evaluate`` counts our planners' runs and OMPL's). Every counter takes tqdm's ``set_postfix(...)``: a bar shows
the values beside it, a log line after a semicolon (``finetune: 40/170 epoch (24 %), 9 s elapsed, about 29 s left;
train=0.006123, val=0.01281``), and the off counter drops them.
"""

from __future__ import annotations

import numbers
import sys
import time
from typing import IO, Any

from tqdm.auto import tqdm

DEFAULT_INTERVAL_S = 30.0


def _format_value(v: Any) -> str:
    """A postfix value as a log line shows it: a real number that is not an integer (a Python float, or a NumPy
    float of any width, which ``numbers.Real`` registers) to 4 significant digits, anything else as ``str``."""
    if isinstance(v, numbers.Real) and not isinstance(v, numbers.Integral):
        return f"{float(v):.4g}"
    return str(v)


def _is_tty(stream: IO[str]) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or closed
        return False


class LogLines:
    """A counter with tqdm's ``update`` / ``set_postfix`` / ``close`` / context-manager interface that writes plain
    progress lines to ``stream``: the first after ``interval_s`` seconds, then at most one per ``interval_s``, and a
    last one, without a time left, on ``close`` (when ``leave``) if the count moved since the last line."""

    def __init__(self, total: int | None, desc: str, unit: str, *, interval_s: float = DEFAULT_INTERVAL_S,
                 leave: bool = True, stream: IO[str] | None = None, clock=time.monotonic) -> None:
        if interval_s <= 0:
            raise ValueError(f"interval_s: must be positive, got {interval_s}")
        self.total = None if total is None else int(total)
        self.desc, self.unit, self.interval_s, self.leave = desc, unit, float(interval_s), leave
        self.stream = stream
        self.n = 0
        self._clock = clock
        self._t0 = clock()
        self._last_t = self._t0
        self._last_n = 0
        self._closed = False
        self.postfix = ""

    def set_postfix(self, ordered_dict: dict[str, Any] | None = None, refresh: bool = True, **kwargs: Any) -> None:
        """Values to show after the count, as tqdm's ``set_postfix``: ``key=value`` pairs in order, numbers to 4
        significant digits. They appear in the next line written (``refresh`` is accepted and ignored)."""
        items = {**(ordered_dict or {}), **kwargs}
        self.postfix = ", ".join(f"{k}={_format_value(v)}" for k, v in items.items())

    def line(self, final: bool = False) -> str:
        """The progress line for the count so far; ``final`` (the line ``close`` writes): without a time left, since
        work that ends short of its total (an early stop) has none."""
        elapsed = self._clock() - self._t0
        head = f"{self.desc}: {self.n}"
        if self.total:
            head += f"/{self.total} {self.unit} ({100.0 * self.n / self.total:.0f} %)"
        else:
            head += f" {self.unit}"
        head += f", {elapsed:.0f} s elapsed"
        if self.total and 0 < self.n < self.total and not final:
            head += f", about {elapsed * (self.total - self.n) / self.n:.0f} s left"
        if self.postfix:
            head += f"; {self.postfix}"
        return head

    def _write(self, final: bool = False) -> None:
        stream = self.stream if self.stream is not None else sys.stderr
        stream.write(self.line(final) + "\n")
        stream.flush()
        self._last_t, self._last_n = self._clock(), self.n

    def update(self, n: int = 1) -> None:
        self.n += int(n)
        if self._clock() - self._last_t >= self.interval_s:
            self._write()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self.leave and self.n != self._last_n:
            self._write(final=True)

    def __enter__(self) -> LogLines:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class _Off:
    """No progress output (``progress=False``)."""

    n = 0

    def update(self, n: int = 1) -> None:
        self.n += int(n)

    def set_postfix(self, ordered_dict: dict[str, Any] | None = None, refresh: bool = True, **kwargs: Any) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self) -> _Off:
        return self

    def __exit__(self, *exc: Any) -> None:
        pass


def progress_bar(total: int | None, desc: str, unit: str, progress: bool | None = None, *, leave: bool = True,
                 interval_s: float = DEFAULT_INTERVAL_S, stream: IO[str] | None = None):
    """A progress counter over ``total`` units of work (``update(n)``, ``close()``, usable with ``with``).

    ``progress`` True: a tqdm bar; False: nothing; None (the default): a tqdm bar when ``stream`` (stderr) is a
    terminal, otherwise :class:`LogLines`, a plain line every ``interval_s`` seconds."""
    if progress is False:
        return _Off()
    out = stream if stream is not None else sys.stderr
    if progress is None and not _is_tty(out):
        return LogLines(total, desc, unit, interval_s=interval_s, leave=leave, stream=stream)
    return tqdm(total=total, desc=desc, unit=unit, leave=leave, file=stream)
