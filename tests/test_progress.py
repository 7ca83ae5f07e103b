"""pipeline.progress: rate-limited progress lines, always one at the end (fake clock, no sleep)."""

from __future__ import annotations

import io

from pipeline.progress import Progress


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0
        self.reads = 0

    def __call__(self) -> float:
        self.reads += 1
        return self.t


def test_rate_limited_and_final_line() -> None:
    clock, out = FakeClock(), io.StringIO()
    p = Progress("sweep cw1", 100, interval_s=10.0, clock=clock, stream=out)
    for _ in range(50):  # 50 steps of 1 s: a line at 10, 20, 30, 40, 50 s
        clock.t += 1.0
        p.update()
    lines = out.getvalue().splitlines()
    assert len(lines) == 5
    assert lines[0] == "sweep cw1: 10/100 (10 %), elapsed 10 s, eta 90 s"
    assert lines[-1] == "sweep cw1: 50/100 (50 %), elapsed 50 s, eta 50 s"
    clock.t += 3.0
    p.update(k=60)  # only 3 s since the last line: silent
    assert len(out.getvalue().splitlines()) == 5
    p.done()
    p.done()  # once only
    lines = out.getvalue().splitlines()
    assert len(lines) == 6
    assert lines[-1] == "sweep cw1: 100/100 (100 %), elapsed 53 s, eta 0 s"


def test_short_job_prints_only_the_end() -> None:
    clock, out = FakeClock(), io.StringIO()
    with Progress("ingest", 3, clock=clock, stream=out) as p:
        for _ in range(3):
            clock.t += 0.1
            p.update()
    assert out.getvalue() == "ingest: 3/3 (100 %), elapsed 0 s, eta 0 s\n"


def test_every_limits_clock_reads() -> None:
    clock, out = FakeClock(), io.StringIO()
    p = Progress("read", 0, every=16, clock=clock, stream=out)
    reads0 = clock.reads
    for _ in range(160):
        clock.t += 1.0
        p.update(1000)
    assert clock.reads - reads0 == 10  # one clock read per 16 updates
    assert len(out.getvalue().splitlines()) == 10  # 16 s apart, each over the 10 s interval
    assert out.getvalue().splitlines()[0] == "read: 16000, elapsed 16 s"


def test_hash_progress_counts_bytes_and_keeps_the_digest() -> None:
    import hashlib

    from pipeline.progress import HashProgress

    clock, out = FakeClock(), io.StringIO()
    h = HashProgress(
        hashlib.sha256(), Progress("ingest x.mcap: MB read", 3.0, clock=clock, stream=out)
    )
    for _ in range(3):
        clock.t += 6.0
        h.update(memoryview(b"\0" * 1_000_000))
    assert h.hexdigest() == hashlib.sha256(b"\0" * 3_000_000).hexdigest()
    assert out.getvalue().splitlines() == [
        "ingest x.mcap: MB read: 2/3 (67 %), elapsed 12 s, eta 6 s",
        "ingest x.mcap: MB read: 3/3 (100 %), elapsed 18 s, eta 0 s",
    ]
