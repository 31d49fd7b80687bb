"""Progress output: tqdm bars on a terminal, plain rate-limited lines anywhere else.

Every progress report of rcnav goes through `progress_bar` and `note`. When stderr is a
terminal they draw tqdm bars; when it is not (a log file, a pipe, CI) they write whole lines
without carriage returns or escape sequences: one when a bar starts, one at most every
`PLAIN_INTERVAL_S` seconds while it runs and one when it finishes.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import IO, Any, TypeVar

T = TypeVar("T")

#: seconds between two plain progress lines of one bar (its start and end lines come anyway)
PLAIN_INTERVAL_S = 30.0


def _stream() -> IO[str]:
    return sys.stderr


def is_terminal(stream: IO[str] | None = None) -> bool:
    """Whether progress goes to a terminal (bars) or elsewhere (plain lines)."""
    stream = stream or _stream()
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


class PlainProgress:
    """A progress bar's plain-text stand-in: the `update`/`close`/iteration part of tqdm's API."""

    def __init__(
        self,
        iterable: Iterable[Any] | None = None,
        total: int | None = None,
        desc: str = "",
        unit: str = "it",
        interval: float = PLAIN_INTERVAL_S,
        file: IO[str] | None = None,
    ):
        if total is None and iterable is not None and hasattr(iterable, "__len__"):
            total = len(iterable)
        self.iterable, self.total, self.desc, self.unit = iterable, total, desc, unit
        self.interval, self.file = interval, file or _stream()
        self.n = 0
        self.t0 = self.last = time.monotonic()
        self.closed = False
        self._line(f"started ({total} {unit})" if total is not None else "started")

    def _line(self, text: str) -> None:
        print(f"{self.desc}: {text}" if self.desc else text, file=self.file, flush=True)

    def _count(self) -> str:
        if not self.total:
            return f"{self.n} {self.unit}"
        return f"{self.n}/{self.total} {self.unit} ({100 * self.n / self.total:.0f} %)"

    def update(self, n: int = 1) -> None:
        """Count n more; a line if the last one is `interval` seconds old."""
        self.n += n
        now = time.monotonic()
        if now - self.last >= self.interval and not self.closed:
            self.last = now
            self._line(f"{self._count()}, {now - self.t0:.0f} s")

    def close(self) -> None:
        """The closing line (once)."""
        if not self.closed:
            self.closed = True
            self._line(f"done, {self._count()} in {time.monotonic() - self.t0:.1f} s")

    def __iter__(self) -> Iterator[Any]:
        try:
            for x in self.iterable:
                yield x
                self.update(1)
        finally:
            self.close()

    def __enter__(self) -> PlainProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _Off:
    """A disabled bar: counts nothing, writes nothing."""

    def __init__(self, iterable: Iterable[Any] | None = None):
        self.iterable = iterable

    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass

    def __iter__(self) -> Iterator[Any]:
        return iter(self.iterable)

    def __enter__(self) -> _Off:
        return self

    def __exit__(self, *exc: object) -> None:
        pass


def progress_bar(
    iterable: Iterable[T] | None = None,
    *,
    total: int | None = None,
    desc: str = "",
    unit: str = "it",
    disable: bool = False,
    position: int | None = None,
    mininterval: float = 0.1,
) -> Any:
    """A tqdm bar on a terminal, `PlainProgress` lines elsewhere, nothing if `disable`.

    `position` is the bar's line where several run at once (bars only).
    """
    if disable:
        return _Off(iterable)
    if not is_terminal():
        return PlainProgress(iterable, total=total, desc=desc, unit=unit)
    from tqdm.auto import tqdm

    return tqdm(
        iterable,
        total=total,
        desc=desc,
        unit=unit,
        position=position,
        mininterval=mininterval,
        file=_stream(),
    )


def note(message: str, enabled: bool = True) -> None:
    """One line of progress (a stage begins); on a terminal printed above any running bars."""
    if not enabled:
        return
    if is_terminal():
        from tqdm.auto import tqdm

        tqdm.write(message, file=_stream())
    else:
        print(message, file=_stream(), flush=True)
