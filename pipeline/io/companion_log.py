"""Companion speed / wheel-tick log written by the host next to a Crossbow serial capture.

File format, ``motonav companion log v1`` (this docstring is the specification)
-------------------------------------------------------------------------------
UTF-8 text, ``\\n`` line endings::

    # motonav companion log v1
    # clock: host
    # kind: speed
    t_ns,speed_mps
    1000000000,0.000000
    1010000000,0.125000

1. Line 1 is exactly ``# motonav companion log v1``.
2. Then zero or more comment lines ``# key: value``. ``kind`` is required and is ``speed`` or
   ``wheel_ticks``. ``clock`` names the clock of ``t_ns`` (``host`` = the logging computer's
   monotonic clock, *not* the IMU capture clock; see :func:`estimate_clock_offset`). For
   ``wheel_ticks``, ``increment_rad`` (wheel angle per tick, radians) is required. Unknown keys
   are kept in ``CompanionLog.meta``.
3. A CSV header: ``t_ns,speed_mps`` (speed) or ``t_ns,count`` (wheel_ticks).
4. Rows: ``t_ns`` is a decimal int64 in nanoseconds; ``speed_mps`` a finite float in m/s
   (written as ``%.9g``, read as Python's ``float`` reads it); ``count`` a decimal int64, the
   cumulative tick count. Decimal means ASCII digits with an optional sign (``[+-]?[0-9]+``; no
   ``_`` separators, no other scripts' digits, which Python's ``int`` would take). Fields and
   lines are stripped of ASCII whitespace only. Blank lines are ignored. Later ``#`` lines are
   comments.

A row that does not parse (wrong field count, non-numeric, out of the int64 range, non-finite
speed or one beyond ±:data:`MAX_SPEED_MPS`, bytes that are not UTF-8), or whose time does not fit
the log (:func:`screen_times`: far outside the log's robust span, or more than
:data:`MAX_BACKWARD_NS` before an earlier row) is skipped, and counted and reported with file name and line
number in ``CompanionLog.malformed`` and via a :class:`CompanionLogWarning`; it is never
dropped silently. A wrong first line, missing or bad
``kind``, missing ``increment_rad``, or a wrong CSV header raises :class:`CompanionLogError`.
The writer is byte-reproducible: same inputs, same bytes.
"""

from __future__ import annotations

import math
import os
import re
import warnings
from dataclasses import dataclass, field

import numpy as np

from pipeline.errors import LogError

__all__ = [
    "MAGIC",
    "ClockOffsetError",
    "CompanionLog",
    "CompanionLogError",
    "CompanionLogWarning",
    "estimate_clock_offset",
    "read_companion_log",
    "write_companion_log",
]

MAGIC = "# motonav companion log v1"
_COLUMNS = {"speed": ("t_ns", "speed_mps"), "wheel_ticks": ("t_ns", "count")}
_DECIMAL = re.compile(r"[+-]?[0-9]+\Z", re.ASCII)
_INT64 = (-(2**63), 2**63 - 1)
_WS = " \t\n\r\v\f"  # blank is ASCII whitespace only (str.strip would also eat U+0085, U+00A0 …)
#: Beyond any road vehicle: a larger speed is a damaged row (1e300 m/s once reached geometry).
MAX_SPEED_MPS = 150.0
#: A row this much earlier than an earlier row breaks the log's time order (less is jitter,
#: sorted). Same meaning as ``ingest.timing.max_backward_jump_s``'s default.
MAX_BACKWARD_NS = 1_000_000_000
#: Tolerance beyond the robust span: max(60 s, 10 % of the span).
SPAN_TOL_MIN_NS = 60_000_000_000
SPAN_TOL_FRACTION = 0.1
#: Largest grid :func:`estimate_clock_offset` resamples onto (10^7 points = 28 h at 100 Hz).
MAX_GRID_POINTS = 10_000_000


def _int64(field: str) -> int:
    """A decimal int64 field (the spec's definition), else ValueError saying why."""
    f = field.strip(_WS)
    if not _DECIMAL.match(f):
        raise ValueError(f"not a decimal integer: {field!r}")
    v = int(f)
    if not _INT64[0] <= v <= _INT64[1]:
        raise ValueError(f"{f} is outside the int64 range")
    return v


class CompanionLogError(LogError):
    """The file is not a companion log (bad magic line, kind or header)."""


class CompanionLogWarning(UserWarning):
    """Malformed rows were skipped."""


class ClockOffsetError(LogError):
    """A clock offset cannot be estimated (or not trusted): the user must give it."""


def screen_times(t_ns: np.ndarray) -> list[tuple[int, str]]:
    """Rows (index, reason) whose time does not fit the log: a damaged time field.

    Two rules, in this order. (1) *Out of span*: the robust span is the median ± 2 MAD of the
    times (exactly the span of an evenly sampled log; one wild row cannot move it); a row more
    than max(60 s, 10 % of that span) beyond it is malformed when it lies in a small cluster (
    fewer than max(3, 1 % of the rows) rows closer than that tolerance to each other): a wheel
    resting for an hour and then turning gives a large cluster and stays. (2) *Out of order*: a
    row more than :data:`MAX_BACKWARD_NS` earlier than the latest accepted row before it. The
    rows left are sorted by the reader (stable), which absorbs the jitter below that margin.
    One wild row (``9223372036854775807``) would otherwise make the clock-offset grid 6.7 TiB.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    n = t.size
    bad: list[tuple[int, str]] = []
    if n == 0:
        return bad
    tf = t.astype(np.float64)  # differences of extreme int64 values would overflow
    med = float(np.median(tf))
    mad = float(np.median(np.abs(tf - med)))
    lo, hi = med - 2 * mad, med + 2 * mad
    tol = max(float(SPAN_TOL_MIN_NS), SPAN_TOL_FRACTION * (hi - lo))
    out = (tf < lo - tol) | (tf > hi + tol)
    drop = np.zeros(n, bool)
    if out.any():
        order = np.argsort(tf, kind="stable")
        cluster = np.concatenate([[0], np.cumsum(np.diff(tf[order]) > tol)])
        size = np.bincount(cluster)[cluster]
        small = np.empty(n, bool)
        small[order] = size < max(3, int(np.ceil(0.01 * n)))
        drop = out & small
        for i in np.flatnonzero(drop).tolist():
            beyond = (lo - tf[i]) if tf[i] < lo else (tf[i] - hi)
            bad.append(
                (
                    i,
                    f"time {int(t[i])} ns lies {beyond * 1e-9:.6g} s outside the log's span "
                    f"[{lo * 1e-9:.3f}, {hi * 1e-9:.3f}] s (median ± 2 MAD; tolerance "
                    f"{tol * 1e-9:.0f} s)",
                )
            )
    latest: int | None = None
    for i, ti in enumerate(t.tolist()):
        if drop[i]:
            continue
        if latest is not None and ti < latest - MAX_BACKWARD_NS:
            bad.append((i, f"time {ti} ns is {(latest - ti) * 1e-9:.3f} s before an earlier row's"))
            continue
        latest = ti if latest is None else max(latest, ti)
    bad.sort()
    return bad


def screen_rows(
    ts: list[int], vs: list, lns: list[int], bad: list[tuple[int, str]]
) -> tuple[np.ndarray, list]:
    """Apply :func:`screen_times` to parsed rows: the rows it rejects join ``bad`` (line
    numbers), the others are returned sorted by time (stable)."""
    t = np.asarray(ts, dtype=np.int64)
    rej = screen_times(t)
    keep = np.ones(t.size, bool)
    for i, why in rej:
        keep[i] = False
        bad.append((lns[i], why))
    bad.sort()
    idx = np.flatnonzero(keep)
    idx = idx[np.argsort(t[idx], kind="stable")]
    return t[idx], [vs[i] for i in idx.tolist()]


@dataclass
class CompanionLog:
    """Parsed log. ``values`` is float64 speed (m/s) or int64 cumulative ticks."""

    path: str
    kind: str
    clock: str
    t_ns: np.ndarray
    values: np.ndarray
    increment_rad: float | None = None
    meta: dict[str, str] = field(default_factory=dict)
    malformed: list[tuple[int, str]] = field(default_factory=list)  # (line number, reason)

    @property
    def n_malformed(self) -> int:
        return len(self.malformed)


def write_companion_log(
    path: str | os.PathLike[str],
    kind: str,
    t_ns: np.ndarray,
    values: np.ndarray,
    *,
    increment_rad: float | None = None,
    clock: str = "host",
) -> None:
    """Write a v1 companion log (see the module docstring)."""
    if kind not in _COLUMNS:
        raise ValueError(f"kind must be 'speed' or 'wheel_ticks', not {kind!r}")
    t = np.asarray(t_ns, dtype=np.int64)
    v = np.asarray(values)
    if t.shape != v.shape or t.ndim != 1:
        raise ValueError("t_ns and values must be 1-D arrays of equal length")
    lines = [MAGIC, f"# clock: {clock}", f"# kind: {kind}"]
    if kind == "wheel_ticks":
        if increment_rad is None or not math.isfinite(increment_rad) or increment_rad <= 0:
            raise ValueError("wheel_ticks logs need a positive finite increment_rad")
        lines.append(f"# increment_rad: {float(increment_rad)!r}")
        vals = [str(int(x)) for x in v.astype(np.int64).tolist()]
    else:
        if increment_rad is not None:
            raise ValueError("increment_rad only applies to wheel_ticks logs")
        # %.9g is deterministic and ample for speed (1e-9 relative); repr would also work
        # but varies in length, which makes diffs noisier.
        vals = [f"{x:.9g}" for x in v.astype(np.float64).tolist()]
    lines.append(",".join(_COLUMNS[kind]))
    lines.extend(f"{a},{b}" for a, b in zip(t.tolist(), vals, strict=True))
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write("\n".join(lines) + "\n")


def warn_malformed(path: str, bad: list[tuple[int, str]]) -> None:
    """One :class:`CompanionLogWarning` naming the file, the first five bad lines and the count."""
    if not bad:
        return
    shown = "; ".join(f"{path}:{n}: {r}" for n, r in bad[:5])
    more = f" (and {len(bad) - 5} more)" if len(bad) > 5 else ""
    warnings.warn(
        f"skipped {len(bad)} malformed line(s): {shown}{more}", CompanionLogWarning, stacklevel=3
    )


def read_companion_log(path: str | os.PathLike[str]) -> CompanionLog:
    """Read a v1 companion log; malformed rows are skipped, counted and warned about."""
    p = os.fspath(path)
    # Bytes that are not UTF-8 (a damaged file) become lone surrogates: the line holding them
    # then fails to parse and is counted like any malformed row, instead of losing the file.
    with open(p, encoding="utf-8", errors="surrogateescape", newline="") as fh:
        text = fh.read()
    lines = text.split("\n")
    if not lines or lines[0].rstrip("\r") != MAGIC:
        got = lines[0][:60] if lines else ""
        raise CompanionLogError(f"{p}:1: expected {MAGIC!r}, got {got!r}")
    meta: dict[str, str] = {}
    i = 1
    while i < len(lines) and lines[i].startswith("#"):
        # Header values travel on into provenance: undecodable bytes there are shown escaped.
        body = (
            lines[i][1:]
            .strip()
            .encode("utf-8", "surrogateescape")
            .decode("utf-8", "backslashreplace")
        )
        if ":" in body:
            k, _, val = body.partition(":")
            meta[k.strip()] = val.strip()
        i += 1
    kind = meta.pop("kind", None)
    if kind not in _COLUMNS:
        raise CompanionLogError(f"{p}: header lacks a valid '# kind:' line (got {kind!r})")
    clock = meta.pop("clock", "unknown")
    inc: float | None = None
    if kind == "wheel_ticks":
        try:
            inc = float(meta.pop("increment_rad"))
        except (KeyError, ValueError):
            raise CompanionLogError(
                f"{p}: wheel_ticks log needs '# increment_rad: <rad>'"
            ) from None
        if not (math.isfinite(inc) and inc > 0):
            raise CompanionLogError(f"{p}: increment_rad must be positive, got {inc}")
    want = ",".join(_COLUMNS[kind])
    if i >= len(lines) or lines[i].strip() != want:
        got = lines[i].strip() if i < len(lines) else "<end of file>"
        raise CompanionLogError(f"{p}:{i + 1}: expected CSV header {want!r}, got {got!r}")
    i += 1
    ts: list[int] = []
    vs: list[float] | list[int] = []
    lns: list[int] = []
    bad: list[tuple[int, str]] = []
    parse_v = float if kind == "speed" else _int64
    for ln in range(i, len(lines)):
        s = lines[ln].strip(_WS)
        if not s or s.startswith("#"):
            continue
        parts = s.split(",")
        if len(parts) != 2:
            bad.append((ln + 1, f"expected 2 fields, got {len(parts)}"))
            continue
        try:
            t = _int64(parts[0])
            v = parse_v(parts[1])
        except ValueError as exc:
            bad.append((ln + 1, str(exc)))
            continue
        if kind == "speed" and not math.isfinite(v):
            bad.append((ln + 1, f"non-finite speed {parts[1]!r}"))
            continue
        if kind == "speed" and abs(v) > MAX_SPEED_MPS:
            bad.append((ln + 1, f"speed {parts[1]!r} is outside ±{MAX_SPEED_MPS:g} m/s"))
            continue
        ts.append(t)
        vs.append(v)  # type: ignore[arg-type]
        lns.append(ln + 1)
    t_arr, vs = screen_rows(ts, vs, lns, bad)
    warn_malformed(p, bad)
    dtype = np.float64 if kind == "speed" else np.int64
    return CompanionLog(
        path=p,
        kind=kind,
        clock=clock,
        t_ns=t_arr,
        values=np.asarray(vs, dtype=dtype),
        increment_rad=inc,
        meta=meta,
        malformed=bad,
    )


def _resample(t_ns: np.ndarray, x: np.ndarray, grid_ns: np.ndarray) -> np.ndarray:
    return np.interp(grid_ns.astype(np.float64), t_ns.astype(np.float64), x.astype(np.float64))


def _onset(x: np.ndarray, fs: float, smooth_s: float) -> np.ndarray:
    """Normalised, smoothed, positive-part derivative: peaks where activity rises."""
    w = max(1, round(smooth_s * fs))
    k = np.ones(w) / w
    xs = np.convolve(x, k, mode="same")
    d = np.diff(xs, prepend=xs[0])
    d = np.clip(d, 0.0, None)  # onsets only: braking/stopping is slower and less sharp
    s = d.std()
    return (d - d.mean()) / s if s > 0 else d * 0.0


def estimate_clock_offset(
    imu_t_ns: np.ndarray,
    gyro_norm: np.ndarray,
    log_t_ns: np.ndarray,
    log_speed: np.ndarray,
    *,
    fs_hz: float = 100.0,
    max_offset_s: float = 30.0,
    smooth_s: float = 0.2,
) -> tuple[int, float]:
    """Offset ``o`` (ns) with ``log_time ≈ imu_time + o``, from motion onsets.

    Method: resample |ω| and speed onto one ``fs_hz`` grid covering the union of both records
    (each on its own clock), smooth each with a ``smooth_s`` boxcar, take the positive part of
    the derivative (onset indicator), standardise, and cross-correlate over lags within
    ``±max_offset_s``. The peak lag is refined to sub-sample precision by fitting a parabola
    through the peak and its neighbours. ``quality`` is the normalised correlation at the peak
    (Pearson-like, −1..1); values below ~0.3 mean the estimate should not be trusted (e.g. no
    motion onset in the overlap).
    """
    ti = np.asarray(imu_t_ns, dtype=np.int64)
    tl = np.asarray(log_t_ns, dtype=np.int64)
    if ti.size < 2 or tl.size < 2:
        raise ValueError("need at least two samples in each record")
    dt_ns = round(1e9 / fs_hz)
    # Put both on grids of identical length anchored at each record's own start; lag 0 then
    # means "starts coincide" and the result is corrected for the start difference.
    # Python ints: the span of damaged int64 stamps overflows int64.
    dur = max(int(ti[-1]) - int(ti[0]), int(tl[-1]) - int(tl[0]))
    nlen = dur // dt_ns + 1
    if nlen > MAX_GRID_POINTS:
        # Several float arrays and an FFT of twice this length: refuse before allocating.
        raise ClockOffsetError(
            f"clock offset estimate: the records span {dur * 1e-9:.6g} s (IMU "
            f"{(int(ti[-1]) - int(ti[0])) * 1e-9:.6g} s, log {(int(tl[-1]) - int(tl[0])) * 1e-9:.6g}"
            f" s); a {fs_hz:g} Hz grid of {nlen} points exceeds the cap of {MAX_GRID_POINTS}: "
            "give the clock offset instead of estimating it"
        )
    gi = ti[0] + np.arange(nlen, dtype=np.int64) * dt_ns
    gl = tl[0] + np.arange(nlen, dtype=np.int64) * dt_ns
    a = _onset(_resample(ti, np.asarray(gyro_norm), gi), fs_hz, smooth_s)
    b = _onset(_resample(tl, np.asarray(log_speed), gl), fs_hz, smooth_s)
    max_lag = min(nlen - 1, round(max_offset_s * fs_hz))
    # FFT cross-correlation; zero padding keeps it linear (not circular).
    nfft = 1 << int(np.ceil(np.log2(2 * nlen)))
    cc = np.fft.irfft(np.fft.rfft(b, nfft) * np.conj(np.fft.rfft(a, nfft)), nfft)
    lags = np.arange(-max_lag, max_lag + 1)
    vals = cc[lags % nfft]
    k = int(np.argmax(vals))
    frac = 0.0
    if 0 < k < vals.size - 1:
        y0, y1, y2 = vals[k - 1], vals[k], vals[k + 1]
        den = y0 - 2 * y1 + y2
        if den < 0:
            frac = 0.5 * (y0 - y2) / den
    lag_samples = lags[k] + frac
    # cc[L] = Σ_j b[j + L]·a[j]: an IMU event at grid index j (imu time ti[0] + j·dt) shows up
    # at index j + L in the log (log time tl[0] + (j + L)·dt), so o = tl[0] − ti[0] + L·dt.
    offset = (tl[0] - ti[0]) + lag_samples * dt_ns
    norm = math.sqrt(float(np.dot(a, a)) * float(np.dot(b, b)))
    quality = float(vals[k] / norm) if norm > 0 else 0.0
    return round(offset), quality
