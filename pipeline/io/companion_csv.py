"""Speed or wheel-tick logs from common loggers: a plain CSV with a header row and a column map.

Beside motonav's own ``companion log v1`` (:mod:`pipeline.io.companion_log`), a Crossbow
capture's companion may be any CSV whose first non-comment line names its columns::

    t_s,speed_mps          time_ms;speed_kmh;ticks       ...
    0.00,0.0               0;0.0;0
    0.02,0.1               20;0.4;1

The map (config ``runs.<run>.companion_csv``) names the columns and their units:
``time_column`` with ``time_unit`` (``s``, ``ms``, ``us``, ``ns``), and either ``speed_column``
with ``speed_unit`` (``m/s``, ``km/h``, ``mph``) or ``ticks_column`` (cumulative count) with
``increment_rad``. Without a map, the columns are recognised by name: time ``t_s``, ``time_s``,
``t_ms``, ``time_ms``, ``t_us``, ``t_ns``, ``time``/``t`` (seconds); speed ``speed_mps``,
``speed_m_s``, ``speed_kmh``, ``speed_kph``, ``speed_mph``, ``speed`` (m/s). The delimiter is
``,``, ``;`` or a tab, whichever the header uses.

Rows are checked like v1 rows: a row whose fields do not parse, whose time is not finite or
beyond ±2^63 ns or does not fit the log (:func:`pipeline.io.companion_log.screen_times`), or
whose speed is not finite or beyond ``max_speed_mps`` (150 m/s, beyond any road vehicle) is
skipped and reported with its line number; a wrong header is an error naming
the file and what was found.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from pipeline.io.companion_log import (
    CompanionLog,
    CompanionLogError,
    screen_rows,
    warn_malformed,
)

TIME_UNITS = {"s": 1e9, "ms": 1e6, "us": 1e3, "ns": 1.0}
SPEED_UNITS = {"m/s": 1.0, "km/h": 1 / 3.6, "mph": 0.44704}
#: Column names recognised without a map: name -> unit.
TIME_NAMES = {
    "t_s": "s",
    "time_s": "s",
    "t_ms": "ms",
    "time_ms": "ms",
    "t_us": "us",
    "t_ns": "ns",
    "time_ns": "ns",
    "time": "s",
    "t": "s",
}
SPEED_NAMES = {
    "speed_mps": "m/s",
    "speed_m_s": "m/s",
    "speed_kmh": "km/h",
    "speed_kph": "km/h",
    "speed_mph": "mph",
    "speed": "m/s",
}
MAX_SPEED_MPS = 150.0


def _header(lines: list[str]) -> tuple[int, str, list[str]]:
    """(index, delimiter, column names) of the first non-blank, non-comment line."""
    for i, ln in enumerate(lines):
        s = ln.strip()
        if not s or s.startswith("#"):
            continue
        delim = max((",", ";", "\t"), key=s.count)
        return i, delim, [c.strip().lower() for c in s.split(delim)]
    raise CompanionLogError("no header line")


def resolve_columns(names: list[str], mapping: dict[str, Any] | None) -> dict[str, Any]:
    """The column map: the config's, else recognised by name; raises naming what was found."""
    m = dict(mapping or {})
    if "time_column" not in m:
        hit = next((n for n in names if n in TIME_NAMES), None)
        if hit is None:
            raise CompanionLogError(
                f"no time column among {names} (name one of {sorted(TIME_NAMES)}, or set "
                "companion_csv.time_column and time_unit)"
            )
        m.setdefault("time_column", hit)
        m.setdefault("time_unit", TIME_NAMES[hit])
    if "speed_column" not in m and "ticks_column" not in m:
        hit = next((n for n in names if n in SPEED_NAMES), None)
        if hit is None:
            raise CompanionLogError(
                f"no speed column among {names} (name one of {sorted(SPEED_NAMES)}, or set "
                "companion_csv.speed_column / ticks_column)"
            )
        m["speed_column"] = hit
        m.setdefault("speed_unit", SPEED_NAMES[hit])
    for key in ("time_column", "speed_column", "ticks_column"):
        if key in m and m[key].lower() not in names:
            raise CompanionLogError(f"companion_csv.{key} = {m[key]!r} is not a column of {names}")
    if m.get("time_unit", "s") not in TIME_UNITS:
        raise CompanionLogError(f"companion_csv.time_unit must be one of {sorted(TIME_UNITS)}")
    if "speed_column" in m and m.get("speed_unit", "m/s") not in SPEED_UNITS:
        raise CompanionLogError(f"companion_csv.speed_unit must be one of {sorted(SPEED_UNITS)}")
    if "ticks_column" in m and not (
        isinstance(m.get("increment_rad"), int | float) and m["increment_rad"] > 0
    ):
        raise CompanionLogError("companion_csv.ticks_column needs a positive increment_rad")
    return m


def read_companion_csv(
    path: str | os.PathLike[str],
    mapping: dict[str, Any] | None = None,
    *,
    max_speed_mps: float = MAX_SPEED_MPS,
) -> CompanionLog:
    """Read a plain CSV speed or tick log (see the module docstring) as a :class:`CompanionLog`."""
    p = os.fspath(path)
    with open(p, encoding="utf-8", errors="surrogateescape", newline="") as fh:
        lines = fh.read().split("\n")
    try:
        i0, delim, names = _header(lines)
        m = resolve_columns(names, mapping)
    except CompanionLogError as e:
        raise CompanionLogError(f"{p}: {e}") from None
    it = names.index(m["time_column"].lower())
    ticks = "ticks_column" in m
    iv = names.index((m["ticks_column"] if ticks else m["speed_column"]).lower())
    t_scale = TIME_UNITS[m.get("time_unit", "s")]
    v_scale = 1.0 if ticks else SPEED_UNITS[m.get("speed_unit", "m/s")]
    ts: list[int] = []
    vs: list[float] = []
    lns: list[int] = []
    bad: list[tuple[int, str]] = []
    for ln in range(i0 + 1, len(lines)):
        s = lines[ln].strip()
        if not s or s.startswith("#"):
            continue
        parts = s.split(delim)
        if len(parts) != len(names):
            bad.append((ln + 1, f"expected {len(names)} fields, got {len(parts)}"))
            continue
        try:
            t = float(parts[it]) * t_scale
            v = float(parts[iv]) * v_scale
        except ValueError as exc:
            bad.append((ln + 1, str(exc)))
            continue
        if not math.isfinite(t) or abs(t) >= 2.0**63:
            bad.append((ln + 1, f"time {parts[it]!r} is not a finite int64 of ns"))
            continue
        if not math.isfinite(v) or (not ticks and abs(v) > max_speed_mps):
            bad.append((ln + 1, f"speed {parts[iv]!r} is outside ±{max_speed_mps:g} m/s"))
            continue
        ts.append(round(t))
        vs.append(v)
        lns.append(ln + 1)
    # Times that do not fit the log (a wild row, one out of order): malformed, like the rest.
    t_arr, vs = screen_rows(ts, vs, lns, bad)
    warn_malformed(p, bad)
    return CompanionLog(
        path=p,
        kind="wheel_ticks" if ticks else "speed",
        clock=str(m.get("clock", "host")),
        t_ns=t_arr,
        values=np.asarray(vs, dtype=np.int64 if ticks else np.float64),
        increment_rad=float(m["increment_rad"]) if ticks else None,
        meta={"format": "csv", **{k: str(v) for k, v in m.items()}},
        malformed=bad,
    )


def read_any_companion(
    path: str | os.PathLike[str], mapping: dict[str, Any] | None = None
) -> CompanionLog:
    """The v1 format when the file starts with its magic line (and no map is given), else CSV."""
    from pipeline.io.companion_log import MAGIC, read_companion_log

    with open(path, "rb") as fh:
        first = fh.readline().decode("utf-8", "replace").rstrip("\r\n")
    if mapping is None and first == MAGIC:
        return read_companion_log(path)
    return read_companion_csv(path, mapping)
