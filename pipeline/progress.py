"""Progress lines for long jobs: ``label: k/total (x %), elapsed s, eta s`` on stderr.

A job's stderr is its log (``results/logs/<rule>/<run>.log``), so a long ingest, sweep or
simulation shows where it is (``tail -f``) without slowing it: a line at most every
``interval_s`` (default 10 s), and always one at the end (:meth:`Progress.done`). ``every``
makes :meth:`Progress.update` look at the clock only on every ``every``-th call, for callers in a
loop whose steps are much shorter than a clock read is worth.

    p = Progress("sweep cw1: lambda", total=len(lambdas))
    for lam in lambdas:
        ...
        p.update()          # one step done (or p.update(k=...) for an absolute count)
    p.done()

Nothing here touches the numbers a stage computes: it only writes to its stream.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO


def _num(x: float) -> str:
    return f"{x:.0f}" if float(x).is_integer() else f"{x:.2f}"


class Progress:
    """Rate-limited progress of ``total`` steps (``total`` may be 0: then no percentage or eta).

    ``clock`` (seconds, monotonic) and ``stream`` are injectable for tests.
    """

    def __init__(
        self,
        label: str,
        total: float,
        *,
        interval_s: float = 10.0,
        every: int = 1,
        clock: Callable[[], float] = time.monotonic,
        stream: TextIO | None = None,
    ) -> None:
        self.label = label
        self.total = total
        self.interval_s = interval_s
        self.every = max(1, int(every))
        self.clock = clock
        self.stream = stream
        self.k: float = 0
        self.t0 = clock()
        self.last = self.t0
        self.calls = 0
        self.finished = False

    def update(self, n: float = 1, *, k: float | None = None) -> None:
        """``n`` more steps done (or ``k`` steps in all); prints if ``interval_s`` has passed."""
        self.k = self.k + n if k is None else k
        self.calls += 1
        if self.calls % self.every:
            return
        now = self.clock()
        if now - self.last >= self.interval_s:
            self._print(now)

    def done(self) -> None:
        """The closing line (once), whatever the time since the last."""
        if self.finished:
            return
        self.finished = True
        if self.total:
            self.k = self.total
        self._print(self.clock())

    def line(self, now: float) -> str:
        elapsed = now - self.t0
        if self.total:
            frac = min(max(self.k / self.total, 0.0), 1.0)
            eta = f"{elapsed * (1 - frac) / frac:.0f}" if frac > 0 else "?"
            return (
                f"{self.label}: {_num(self.k)}/{_num(self.total)} ({100 * frac:.0f} %), "
                f"elapsed {elapsed:.0f} s, eta {eta} s"
            )
        return f"{self.label}: {_num(self.k)}, elapsed {elapsed:.0f} s"

    def _print(self, now: float) -> None:
        self.last = now
        print(self.line(now), file=self.stream or sys.stderr, flush=True)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        if exc[0] is None:
            self.done()


class HashProgress:
    """A hash object (``update``, ``hexdigest``) that also counts the bytes it is fed into a
    :class:`Progress` in MB: the MCAP reader feeds its digest every byte of the file once, in
    order, as it reads (:func:`pipeline.io.mcap.read_topics`), so this is the read's progress
    at no cost to the reader's loop."""

    def __init__(self, h: object, progress: Progress) -> None:
        self.h, self.progress = h, progress

    def update(self, data: bytes | memoryview) -> None:
        self.h.update(data)  # type: ignore[attr-defined]
        self.progress.update(memoryview(data).nbytes / 1e6)

    def hexdigest(self) -> str:
        self.progress.done()
        return self.h.hexdigest()  # type: ignore[attr-defined]
