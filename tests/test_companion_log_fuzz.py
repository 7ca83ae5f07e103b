"""Property-based fuzz of the companion-log reader: damaged logs lose only their bad lines.

Hypothesis writes a valid header followed by a mix of good rows, near-miss rows (signs, spaces,
``_`` separators, other scripts' digits, out-of-range integers, non-finite speeds, extra
fields), random text and random bytes (not always UTF-8). The reader must keep exactly the rows
the module docstring's grammar accepts, with their values, and count every other data line as
malformed with its line number; a damaged header raises :class:`CompanionLogError` naming the
file. Never another exception.
"""

from __future__ import annotations

import math
import re
import warnings
from pathlib import Path

from _fuzz import fuzz_examples
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.io.companion_log import (
    MAGIC,
    MAX_SPEED_MPS,
    CompanionLogError,
    read_companion_log,
    screen_times,
)

HEADER = {
    "speed": [MAGIC, "# clock: host", "# kind: speed", "t_ns,speed_mps"],
    "wheel_ticks": [
        MAGIC,
        "# clock: host",
        "# kind: wheel_ticks",
        "# increment_rad: 0.1309",
        "t_ns,count",
    ],
}
INT = re.compile(r"[+-]?[0-9]+")  # the spec's decimal integer, matched independently here
WS = " \t\n\r\x0b\x0c"  # ASCII whitespace, what bytes.strip() strips

ints = st.one_of(
    st.integers(-(2**63), 2**63 - 1),
    st.integers(-(2**70), 2**70),  # some outside int64
)
floats = st.floats(allow_nan=True, allow_infinity=True)


def _field(draw: st.DrawFn, kind: str, which: int) -> str:
    base = draw(ints) if (which == 0 or kind == "wheel_ticks") else draw(floats)
    text = (
        str(base) if isinstance(base, int) else draw(st.sampled_from([f"{base:.9g}", repr(base)]))
    )
    return draw(
        st.sampled_from(
            [
                text,
                f" {text} ",
                "+" + text.lstrip("+"),
                text.replace("1", "1_", 1),
                text.replace("3", "\u0663"),  # ARABIC-INDIC DIGIT THREE: int() takes it
                f"\u00a0{text}",  # NO-BREAK SPACE: str.strip() takes it
                "",
                "x" + text,
            ]
        )
    )


@st.composite
def data_line(draw: st.DrawFn, kind: str) -> bytes:
    choice = draw(st.integers(0, 5))
    if choice <= 2:  # a row, often valid, sometimes a near miss
        return f"{_field(draw, kind, 0)},{_field(draw, kind, 1)}".encode()
    if choice == 3:
        return ",".join(_field(draw, kind, i % 2) for i in range(draw(st.integers(0, 4)))).encode()
    if choice == 4:
        return draw(st.text(max_size=30)).replace("\n", " ").replace("\r", " ").encode()
    return draw(st.binary(max_size=30)).replace(b"\n", b" ").replace(b"\r", b" ")


def _expected(line: bytes, kind: str) -> tuple[int, float | int] | None:
    """The grammar, written out independently: the parsed row, or None if it is malformed."""
    try:
        s = line.decode("utf-8").strip(WS)
    except UnicodeDecodeError:
        return None
    parts = s.split(",")
    if len(parts) != 2:
        return None
    t_s, v_s = (p.strip(WS) for p in parts)
    if not INT.fullmatch(t_s) or not -(2**63) <= int(t_s) < 2**63:
        return None
    if kind == "wheel_ticks":
        if not INT.fullmatch(v_s) or not -(2**63) <= int(v_s) < 2**63:
            return None
        return int(t_s), int(v_s)
    try:
        v = float(v_s)
    except ValueError:
        return None
    return (int(t_s), v) if math.isfinite(v) and abs(v) <= MAX_SPEED_MPS else None


@settings(
    max_examples=fuzz_examples(300),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(data=st.data(), kind=st.sampled_from(["speed", "wheel_ticks"]))
def test_damaged_rows_are_counted_good_rows_kept(tmp_path: Path, data, kind: str) -> None:
    lines = data.draw(st.lists(data_line(kind), max_size=25), label="lines")
    path = tmp_path / "log.csv"
    path.write_bytes(("\n".join(HEADER[kind]) + "\n").encode() + b"\n".join(lines) + b"\n")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = read_companion_log(path)
    first = len(HEADER[kind]) + 1  # file line number of lines[0]
    counted = [
        (i, ln)
        for i, ln in enumerate(lines)
        if ln.strip() and not ln.strip().startswith(b"#")  # blank and comment lines are no rows
    ]
    want = [(i, _expected(ln, kind)) for i, ln in counted]
    # Rows the grammar accepts then pass the time screen (its own tests are in
    # test_crossbow_hostile.py); the survivors come out sorted by time, stably.
    parsed = [(i, row) for i, row in want if row is not None]
    screened = {parsed[k][0] for k, _ in screen_times([r[0] for _, r in parsed])}
    good = sorted((row for i, row in parsed if i not in screened), key=lambda r: r[0])
    assert log.t_ns.tolist() == [t for t, _ in good]
    got_v = log.values.tolist()
    assert len(got_v) == len(good)
    for a, (_, b) in zip(got_v, good, strict=True):
        assert a == b and type(a) is type(b)
    bad = [first + i for i, row in want if row is None or i in screened]
    assert [n for n, _ in log.malformed] == sorted(bad)


@settings(
    max_examples=fuzz_examples(200),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(head=st.binary(max_size=120), kind=st.sampled_from(["speed", "wheel_ticks"]))
def test_damaged_header_is_refused_clearly(tmp_path: Path, head: bytes, kind: str) -> None:
    path = tmp_path / "log.csv"
    good = ("\n".join(HEADER[kind]) + "\n").encode()
    path.write_bytes(head + good[len(head) :] + b"1000,5\n")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            log = read_companion_log(path)
    except CompanionLogError as exc:
        assert str(path) in str(exc)
    else:
        assert log.kind in ("speed", "wheel_ticks") and log.t_ns.size <= 1
