"""Signal conditioning: zero-phase Butterworth low-pass, stationary intervals, gyro bias.

The thesis passes accelerometer and gyro signals through a Butterworth filter (Figs. 9, 10) and
removes gyro bias as the mean over an initial rest interval (Fig. 15 caption).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


def butter_lowpass(x: NDArray, fs_hz: float, cutoff_hz: float, order: int = 4) -> NDArray:
    """Zero-phase Butterworth low-pass along axis 0.

    Designed as second-order sections and applied forward and backward (``sosfiltfilt``), so the
    result has no lag and a gain of exactly 1 at DC; the effective order is doubled.
    """
    # pipeline.core.iir, not scipy.signal: the same doubles without scipy.signal's 0.5-0.8 s
    # import in every job that filters (issue #28). It refuses a cut-off outside (0, fs/2)
    # and an order below 1.
    from pipeline.core.iir import butter_lowpass_sos, sosfiltfilt

    x = np.asarray(x, dtype=np.float64)
    sos = butter_lowpass_sos(order, cutoff_hz, fs_hz)
    padlen = min(3 * (2 * len(sos) + 1), x.shape[0] - 1)
    return sosfiltfilt(sos, x, axis=0, padlen=padlen)


def sample_rate_hz(t_ns: NDArray[np.int64]) -> float:
    """Nominal sample rate from the median spacing (robust to gaps)."""
    dt = np.diff(np.asarray(t_ns, dtype=np.int64))
    if dt.size == 0 or np.median(dt) <= 0:
        raise ValueError("cannot infer a sample rate from fewer than two increasing time stamps")
    return 1e9 / float(np.median(dt))


@dataclass(frozen=True)
class Interval:
    """A closed-open sample-index interval [start, stop) with its times."""

    start: int
    stop: int
    t_start_ns: int
    t_stop_ns: int

    @property
    def duration_s(self) -> float:
        return (self.t_stop_ns - self.t_start_ns) * 1e-9


def stationary_mask(
    speed: NDArray,
    gyro_norm: NDArray,
    *,
    speed_threshold: float,
    gyro_threshold: float,
) -> NDArray[np.bool_]:
    """Samples where the vehicle is at rest: speed below threshold and little gyro activity.

    ``gyro_norm`` should be the magnitude of the (low-passed) angular rate; a constant bias below
    ``gyro_threshold`` does not hide a rest interval, while a turning or rocking vehicle does.
    """
    return (np.abs(speed) <= speed_threshold) & (np.asarray(gyro_norm) <= gyro_threshold)


def intervals_from_mask(
    mask: NDArray[np.bool_], t_ns: NDArray[np.int64], min_duration_s: float
) -> list[Interval]:
    """Runs of True in ``mask`` lasting at least ``min_duration_s``."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    out = []
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        iv = Interval(int(a), int(b), int(t_ns[a]), int(t_ns[b - 1]))
        if iv.duration_s >= min_duration_s:
            out.append(iv)
    return out


def initial_stationary_interval(
    intervals: list[Interval], t0_ns: int, max_start_s: float = 5.0
) -> Interval:
    """The rest interval the run starts in (it must begin within ``max_start_s`` of the first sample)."""
    for iv in intervals:
        if (iv.t_start_ns - t0_ns) * 1e-9 <= max_start_s:
            return iv
    raise ValueError(
        f"no stationary interval starts within {max_start_s} s of the start of the run: the gyro bias "
        "cannot be estimated (check condition.stationary thresholds or the log's first seconds)"
    )


def bias_from_interval(x: NDArray, interval: Interval, trim_s: float, fs_hz: float) -> NDArray:
    """Mean of ``x`` over ``interval``, dropping ``trim_s`` at both ends (motion onset leaks in)."""
    k = round(trim_s * fs_hz)
    a, b = interval.start + k, interval.stop - k
    if b - a < 2:
        a, b = interval.start, interval.stop
    return np.asarray(x, dtype=np.float64)[a:b].mean(axis=0)
