"""What real logs need before navigation: motion from a reference, rest, bias, clock offsets, mount.

Pure numerics on canonical columns (int64 ns times; body FRD; navigation NED with yaw from north
towards east), no I/O. The thesis's campaign started every run at rest with a surveyed start
(Sect. 5.3, Fig. 15 caption); real logs start moving, carry GNSS instead of a survey and have
streams on clocks of their own. These functions supply what the thesis took for granted:

* :func:`reference_velocity` — speed and course over ground of a reference track (GNSS), by a
  central difference over a window, so the course is never read from fixes at rest.
* :func:`steady_motion_start` — the first moment the reference moves steadily (speed above a
  threshold for a hold time), where the initial pose is taken.
* :func:`quiet_gyro_threshold` — a rest threshold from the gyro's own idle level (robust to
  engine vibration at idle, which raises the level of every stop, not one fixed number).
* :func:`gyro_bias_from_course` — the yaw-gyro bias from the motion itself: with the roll of
  eq. 2, ψ̇ = ω/cos φ (eq. 3), so ω − ψ̇_ref cos φ is the bias plus noise; its median over the
  moving samples, with a MAD-based standard error.
* :func:`clock_offset_xcorr` — the offset between two streams' clocks from the peak of the
  normalised cross-correlation of two signals that must agree, with the peak as quality.
* :func:`straight_stretches` — where the frame is upright on any tyre: straight, steady motion.
* :func:`mounting_from_specific_force` — the IMU's mounting (roll, pitch) from the mean specific
  force over such stretches (± from their scatter), and its yaw from forward acceleration
  against d(speed)/dt.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pipeline.frames import G


def reference_velocity(
    t_ref_ns: NDArray[np.int64],
    x_m: NDArray,
    y_m: NDArray,
    t_ns: NDArray[np.int64],
    window_s: float = 1.0,
    max_gap_s: float = 3.0,
) -> tuple[NDArray, NDArray, NDArray[np.bool_]]:
    """Speed [m/s], course [rad, NED] and validity of a reference track at times ``t_ns``.

    Central difference of the linearly interpolated positions over ``window_s``; a sample is
    valid where both ends of its window lie inside the track and no fix gap inside it is longer
    than ``max_gap_s`` (a GNSS hole gives no speed rather than a made-up one).
    """
    tr = np.asarray(t_ref_ns, dtype=np.int64)
    t = np.asarray(t_ns, dtype=np.int64)
    n = t.size
    if tr.size < 2:
        return np.zeros(n), np.zeros(n), np.zeros(n, bool)
    h = int(0.5 * window_s * 1e9)
    trf = (tr - tr[0]).astype(np.float64)
    tp = (t + h - tr[0]).astype(np.float64)
    tm = (t - h - tr[0]).astype(np.float64)
    dx = np.interp(tp, trf, x_m) - np.interp(tm, trf, x_m)
    dy = np.interp(tp, trf, y_m) - np.interp(tm, trf, y_m)
    speed = np.hypot(dx, dy) / (2 * h * 1e-9)
    course = np.arctan2(dy, dx)
    valid = (t - h >= tr[0]) & (t + h <= tr[-1])
    # The longest fix spacing within each window: the gap that contains each end, or any between.
    gap = np.diff(tr)
    k_lo = np.clip(np.searchsorted(tr, t - h, side="right") - 1, 0, gap.size - 1)
    k_hi = np.clip(np.searchsorted(tr, t + h, side="left") - 1, 0, gap.size - 1)
    big = gap > max(2 * h, int(max_gap_s * 1e9))
    cum = np.concatenate([[0], np.cumsum(big)])
    valid &= (cum[k_hi + 1] - cum[k_lo]) == 0
    return speed, course, valid


def steady_motion_start(
    t_ns: NDArray[np.int64],
    speed: NDArray,
    valid: NDArray[np.bool_],
    threshold_mps: float = 1.5,
    hold_s: float = 3.0,
) -> int | None:
    """Index of the first sample from which ``speed`` stays above the threshold for ``hold_s``.

    A short push of a parked vehicle (a metre or two at walking pace) is not motion; a course
    taken there would be noise.
    """
    moving = np.asarray(valid, bool) & (np.asarray(speed) > threshold_mps)
    t = np.asarray(t_ns, dtype=np.int64)
    m = np.concatenate([[False], moving, [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        if (int(t[b - 1]) - int(t[a])) * 1e-9 >= hold_s:
            return int(a)
    return None


def moving_std(x: NDArray, n: int) -> NDArray:
    """Standard deviation over a centred window of ``n`` samples (edges use what exists)."""
    x = np.asarray(x, dtype=np.float64)
    c1 = np.concatenate([[0.0], np.cumsum(x)])
    c2 = np.concatenate([[0.0], np.cumsum(x * x)])
    i = np.arange(x.size)
    lo = np.clip(i - n // 2, 0, x.size)
    hi = np.clip(i + n // 2 + 1, 0, x.size)
    k = hi - lo
    mean = (c1[hi] - c1[lo]) / k
    return np.sqrt(np.maximum((c2[hi] - c2[lo]) / k - mean * mean, 0.0))


def quiet_gyro_threshold(
    activity_while_slow: NDArray, floor_rad_s: float, factor: float = 3.0, cap_rad_s: float = 0.2
) -> float:
    """Gyro-activity threshold for rest: ``factor`` × the median activity while slow, at least
    ``floor_rad_s`` (the configured threshold) and at most ``cap_rad_s``.

    An idling engine (or a self-balancing frame) shakes the gyro through every stop: the median
    over the slow samples is then that idle level, and rest is "no busier than a few times the
    idle level" (the peaks of a shake run to 2-3 times its median), not one fixed number tuned
    on a quiet simulator. The cap keeps a speed dropout in a turn from passing as rest.
    """
    s = np.asarray(activity_while_slow, dtype=np.float64)
    s = s[np.isfinite(s)]
    if s.size == 0:
        return float(floor_rad_s)
    return float(np.clip(factor * np.median(s), floor_rad_s, cap_rad_s))


@dataclass(frozen=True)
class BiasEstimate:
    """A constant yaw-gyro bias estimated from motion, with its standard error and sample count."""

    bias_rad_s: float
    sigma_rad_s: float
    samples: int


#: Body sideslip per g of lateral acceleration [rad]: the rear tyre's slip angle a_y/(g·C),
#: with C ≈ 11 /rad the load-normalised cornering stiffness (Sharp 1971, "The stability and
#: control of motorcycles", J. Mech. Eng. Sci. 13(5)). The nose points into the turn by it.
SIDESLIP_PER_G_RAD = 0.09


def heading_rate_from_course(grid_ns: NDArray, speed: NDArray, course_rate: NDArray) -> NDArray:
    """The body's yaw rate the reference's course rate implies: the course follows the path,
    the body yaws with the path plus the sideslip β = k·u·χ̇/g (SIDESLIP_PER_G_RAD), so
    ψ̇ = χ̇ + β̇. Without it the yaw gyro leads the course by k·u/g (70 ms at 8 m/s), and the
    reference's offset came out that much early on every simulated log."""
    from pipeline.core.conditioning import butter_lowpass

    t = np.asarray(grid_ns, np.float64) * 1e-9
    lat = np.asarray(speed, np.float64) * np.asarray(course_rate, np.float64)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    if t.size >= 30 and dt > 0 and 1.0 < 0.45 / dt:
        lat = butter_lowpass(lat, 1.0 / dt, 1.0, 2)  # the course rate's own noise, not β̇
    b = SIDESLIP_PER_G_RAD * lat / G
    if t.size < 2:
        return np.asarray(course_rate, np.float64)
    return course_rate + np.gradient(b, t)


def gyro_bias_from_course(
    omega: NDArray,
    course_rate: NDArray,
    roll: NDArray,
    use: NDArray[np.bool_],
) -> BiasEstimate | None:
    """Yaw-gyro bias from a reference's course rate: median of ω − ψ̇_ref cos φ over ``use``.

    eq. 1: ω₃ = ψ̇ cos φ (level road, small pitch); a bias b adds to ω₃, so ω₃ − ψ̇_ref cos φ = b +
    noise. The median is robust to the GNSS course's outliers; its standard error is
    1.4826·MAD/√n, n counted at one sample per second (neighbouring samples are not independent).
    A channel that does not follow the turns one for one (a wrong mounting mixes the roll axis
    in, a scale-factor error) leaves (k − 1)·ψ̇ cos φ in every residual, k the slope of ω₃ on
    ψ̇_ref cos φ. The channel's bias as a constant taken out of ω₃ holds (k − 1)·mean(ψ̇ cos φ)
    of it; the median takes in (k − 1)·median(ψ̇ cos φ): the ± holds their difference in
    quadrature, k − 1 fitted by least squares of the residual on ω₃ over the same samples
    (those within 5 robust σ of the median).
    """
    use = np.asarray(use, bool)
    if use.sum() < 20:
        return None
    x = (np.asarray(course_rate) * np.cos(roll))[use]
    r = np.asarray(omega)[use] - x
    b = float(np.median(r))
    mad = float(np.median(np.abs(r - b)))
    se = 1.4826 * mad / np.sqrt(max(use.sum() / 100.0, 1.0))
    # The slope on the samples the median trusts: a GNSS course jump (an outlier of rad/s)
    # would otherwise make it, and the leak, whatever the jumps say.
    inl = np.abs(r - b) <= 5 * 1.4826 * mad if mad > 0 else np.ones(r.size, bool)
    # Regressed on the gyro's own rate, not on the course's: the course rate's noise is in r
    # with the opposite sign, and on it would pull the slope below 1 by var(noise)/var(rate)
    # (errors in the regressor), a scale error the gyro does not have.
    om = np.asarray(omega)[use][inl]
    oc = om - om.mean()
    den = float(oc @ oc)
    k_excess = float(oc @ (r[inl] - r[inl].mean())) / den if den > 0 else 0.0
    # The bias of the channel as it is used (a constant taken out of ω₃) holds (k − 1) times
    # the mean turn rate; the median residual takes in (k − 1) times the median one instead.
    leak = abs(k_excess * (float(np.median(x)) - float(np.mean(x))))
    return BiasEstimate(b, float(np.hypot(se, leak)), int(use.sum()))


@dataclass(frozen=True)
class ClockOffset:
    """``offset_ns`` added to the second stream's times puts it on the first's clock."""

    offset_ns: int
    quality: float
    samples: int


def clock_offset_xcorr(
    t_a_ns: NDArray[np.int64],
    a: NDArray,
    t_b_ns: NDArray[np.int64],
    b: NDArray,
    *,
    max_lag_s: float,
    step_s: float = 0.01,
    valid_b: NDArray[np.bool_] | None = None,
) -> ClockOffset | None:
    """The clock offset that best lines ``b`` up with ``a``, by normalised cross-correlation.

    Both signals are resampled on a common grid of ``step_s``; for every lag the Pearson
    correlation over the overlap is computed, and the lag of the peak is refined by a parabola
    through the peak and its neighbours. ``quality`` is the peak correlation (1 = identical
    shape); a flat signal (no turns, no speed changes) gives a low peak, and the caller decides.
    """
    ta = np.asarray(t_a_ns, dtype=np.int64)
    tb = np.asarray(t_b_ns, dtype=np.int64)
    if ta.size < 10 or tb.size < 10:
        return None
    t0 = max(int(ta[0]), int(tb[0])) - int(max_lag_s * 1e9)
    t1 = min(int(ta[-1]), int(tb[-1])) + int(max_lag_s * 1e9)
    if t1 - t0 <= 4 * max_lag_s * 1e9:
        return None
    step = int(step_s * 1e9)
    grid = np.arange(t0, t1, step, dtype=np.int64)
    if grid.size > 2_000_000:  # an hour at 100 Hz; beyond that, coarsen (the peak is refined)
        step = int((t1 - t0) // 2_000_000) + 1
        grid = np.arange(t0, t1, step, dtype=np.int64)
    g = (grid - t0).astype(np.float64)
    ia = (grid >= ta[0]) & (grid <= ta[-1])
    ib = (grid >= tb[0]) & (grid <= tb[-1])
    if valid_b is not None:
        vb = np.interp(g, (tb - t0).astype(np.float64), np.asarray(valid_b, np.float64)) > 0.999
        ib &= vb
    sa = np.where(ia, np.interp(g, (ta - t0).astype(np.float64), a), 0.0)
    sb = np.where(ib, np.interp(g, (tb - t0).astype(np.float64), b), 0.0)
    max_k = int(max_lag_s * 1e9 / step)
    # Correlation by FFT of the signals, their squares and their masks (a masked Pearson
    # correlation for every lag at once).
    n = 1 << int(np.ceil(np.log2(2 * grid.size)))

    def xc(p: NDArray, q: NDArray) -> NDArray:
        r = np.fft.irfft(np.fft.rfft(p, n) * np.conj(np.fft.rfft(q, n)), n)
        return np.concatenate([r[-max_k:], r[: max_k + 1]])  # lags -max_k..max_k

    ma, mb = ia.astype(np.float64), ib.astype(np.float64)
    cnt = np.round(xc(ma, mb))
    s_a, s_b = xc(sa, mb), xc(ma, sb)
    s_aa, s_bb = xc(sa * sa, mb), xc(ma, sb * sb)
    s_ab = xc(sa, sb)
    with np.errstate(invalid="ignore", divide="ignore"):
        cov = s_ab - s_a * s_b / cnt
        var = (s_aa - s_a**2 / cnt) * (s_bb - s_b**2 / cnt)
        rho = np.where((cnt > 0.5 * min(ia.sum(), ib.sum())) & (var > 0), cov / np.sqrt(var), -1)
    k = int(np.argmax(rho))
    frac = 0.0
    if 0 < k < rho.size - 1:
        y0, y1, y2 = rho[k - 1], rho[k], rho[k + 1]
        den = y0 - 2 * y1 + y2
        frac = float(0.5 * (y0 - y2) / den) if den < 0 else 0.0
    # rho[k] at lag L = k - max_k correlates a(t) with b(t - L·step): b's clock is L steps early.
    lag = (k - max_k + frac) * step
    return ClockOffset(round(lag), float(rho[k]), int(cnt[k]))


# Straight, steady stretches: where the frame is upright on any tyre (issue #26 item 2).
#
# With knife-edge tyres a steady turn keeps gravity plus the centripetal acceleration in the
# frame's plane of symmetry (eq. 2's balance), so the mean specific force over a ride would be the
# frame's up axis. Toroidal tyres make the frame lean past that balance angle (Appendix A, Fig. 18;
# eq. C.10: sin φ = (uω/g)(1 + r/(l cos φ)) > uω/g), so every turn adds a lateral specific force
# of about g·(φ − φ₀) in the frame, and a ride that turns more one way than the other does not
# average it out. Only where the machine runs straight at a steady speed is the specific force
# gravity along the frame's up axis (plus the road's grade, which no accelerometer can tell from a
# mounting pitch). The defaults below are what ``estimate_mounting`` uses; each is a named
# keyword of :func:`straight_stretches`.

#: Yaw rate [rad/s] below which the machine runs straight: 0.05 rad/s (≈ 3 °/s) at 10 m/s is a
#: balance lean of atan(uψ̇/g) ≈ 2.9° at most, and its toroidal excess ~15 % of that, with signs
#: that alternate along a straight. It sits above a consumer MEMS gyro's turn-on bias (a few
#: 0.01 rad/s), which ``estimate_mounting`` removes first where the log has a rest.
STRAIGHT_MAX_YAW_RATE_RAD_S = 0.05
#: |d(speed)/dt| [m/s²] below which the speed is steady: a forward acceleration a tilts the
#: specific force by atan(a/g) (0.3 m/s² ≈ 1.75°) about the pitch axis; inside a stretch the
#: speed changes far less on average.
STRAIGHT_MAX_ACCEL_MPS2 = 0.3
#: Speed floor [m/s]: below it a two-wheeler is balanced by its rider's feet or wobbles at
#: walking pace, and a speed signal's noise dominates d(speed)/dt.
STRAIGHT_MIN_SPEED_MPS = 2.0
#: Shortest stretch [s] kept: each stretch gives one independent tilt for the scatter (a second
#: of samples through a 1 Hz low-pass is one independent value, not a hundred).
STRAIGHT_MIN_DURATION_S = 3.0
#: Fewest stretches for an estimate: the ± is the scatter between stretches, which needs more
#: than one or two to mean anything.
MIN_STRETCHES = 3


def stretches_of(
    mask: NDArray[np.bool_], t_ns: NDArray[np.int64], min_s: float
) -> list[tuple[int, int]]:
    """Contiguous runs of ``mask`` lasting at least ``min_s`` [s], as [start, stop) index pairs."""
    m = np.asarray(mask, bool)
    if m.size == 0:
        return []
    edges = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    t = np.asarray(t_ns, dtype=np.int64)
    return [
        (int(a), int(b))
        for a, b in zip(starts, stops, strict=True)
        if (t[b - 1] - t[a]) * 1e-9 >= min_s
    ]


def straight_stretches(
    t_ns: NDArray[np.int64],
    yaw_rate: NDArray,
    speed: NDArray,
    dv_dt: NDArray,
    *,
    max_yaw_rate_rad_s: float = STRAIGHT_MAX_YAW_RATE_RAD_S,
    max_accel_mps2: float = STRAIGHT_MAX_ACCEL_MPS2,
    min_speed_mps: float = STRAIGHT_MIN_SPEED_MPS,
    min_duration_s: float = STRAIGHT_MIN_DURATION_S,
) -> list[tuple[int, int]]:
    """Straight, steady stretches while moving, as [start, stop) index pairs on ``t_ns``.

    A sample qualifies when |yaw rate| (about the up axis, smoothed) is below
    ``max_yaw_rate_rad_s``, |d(speed)/dt| below ``max_accel_mps2`` and the speed above
    ``min_speed_mps``; a stretch is a run of such samples lasting ``min_duration_s`` or more.
    """
    ok = (
        (np.abs(np.asarray(yaw_rate)) < max_yaw_rate_rad_s)
        & (np.abs(np.asarray(dv_dt)) < max_accel_mps2)
        & (np.asarray(speed) > min_speed_mps)
    )
    ok &= np.isfinite(yaw_rate) & np.isfinite(dv_dt) & np.isfinite(speed)
    return stretches_of(ok, t_ns, min_duration_s)


@dataclass(frozen=True)
class Mounting:
    """Mounting of an IMU: the rotation sensor → vehicle FLU and its angles with 1σ errors.

    ``roll_sigma_deg`` / ``pitch_sigma_deg`` are the weighted standard errors over the stretches
    the tilt was measured on (None from a single stretch: no scatter to measure);
    ``roll_pitch_sigma_deg`` is the larger of the two (None likewise).
    """

    rotation: NDArray  # 3x3, FLU from sensor
    roll_deg: float
    pitch_deg: float
    yaw_deg: float
    roll_sigma_deg: float | None
    pitch_sigma_deg: float | None
    roll_pitch_sigma_deg: float | None
    yaw_sigma_deg: float | None  # None: yaw not observable, kept at 0
    samples: int
    stretches: int
    yaw_samples: int


def _rot_taking(a: NDArray, b: NDArray) -> NDArray:
    """The smallest rotation taking unit vector ``a`` to unit vector ``b`` (Rodrigues)."""
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1 + 1e-12:  # opposite: half a turn about any axis normal to a
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def tilt_deg(up_sensor: NDArray) -> tuple[float, float]:
    """Roll and pitch [deg] of a mounting from the vehicle's up axis in the sensor frame.

    ``up_sensor`` (any length) = (sin θ cos φ, −sin φ, cos θ cos φ): the ZYX angles of the
    sensor-from-vehicle rotation at zero yaw. Defined by the up axis alone, they are what the
    specific force measures and do not move with the yaw estimate (a yaw error δψ would otherwise
    mix roll and pitch by tilt·δψ).
    """
    u = np.asarray(up_sensor, dtype=np.float64)
    u = u / np.linalg.norm(u)
    roll = float(np.degrees(np.arcsin(np.clip(-u[1], -1.0, 1.0))))
    pitch = float(np.degrees(np.arctan2(u[0], u[2])))
    return roll, pitch


def weighted_standard_error(x: NDArray, w: NDArray, centre: float) -> float | None:
    """Standard error of the ``w``-weighted mean of ``x`` from the scatter of ``x`` about it.

    var(Σwₖxₖ/Σwₖ) = Σwₖ²σₖ²/(Σwₖ)², each σₖ² estimated by (xₖ − x̄)² and the sum scaled by
    N/(N − 1) (the sandwich estimator): no assumption that a longer stretch is less noisy, which
    does not hold where the scatter is the road (grade, camber) rather than sensor noise.
    """
    x, w = np.asarray(x, np.float64), np.asarray(w, np.float64)
    n = x.size
    if n < 2:
        return None
    return float(np.sqrt(n / (n - 1) * np.sum(w**2 * (x - centre) ** 2)) / np.sum(w))


def mounting_from_specific_force(
    accel_sensor: NDArray,
    stretches: list[tuple[int, int]],
    dv_dt: NDArray | None = None,
    use_yaw: NDArray[np.bool_] | None = None,
    *,
    min_stretches: int = MIN_STRETCHES,
) -> Mounting | None:
    """Mounting rotation (sensor → FLU) from the IMU's specific force over ``stretches``.

    Roll and pitch: over each stretch (an [start, stop) index pair of samples where the frame is
    upright and unaccelerated: straight and steady while moving, see :func:`straight_stretches`,
    or at rest) the mean specific force is the vehicle's up axis. Their mean weighted by length
    levels the IMU; the ± of roll and pitch is the weighted standard error of the stretches' own
    roll and pitch about it (:func:`weighted_standard_error`), so it measures what differs from
    stretch to stretch (road grade, rider, noise), not a per-sample formula. Fewer than
    ``min_stretches`` stretches, or a mean far from g: None.

    Yaw: with the frame levelled, forward acceleration must equal d(speed)/dt; the horizontal
    axis whose acceleration regresses on d(speed)/dt with slope near 1 and correlation above 0.5
    is forward, over ``use_yaw`` (any motion: turns do not bias a regression on d(speed)/dt).
    Otherwise (a placeholder accelerometer, no speed changes) yaw is not observable and is kept
    at 0, said by ``yaw_sigma_deg = None``.
    """
    f = np.asarray(accel_sensor, dtype=np.float64)
    st = [(a, b) for a, b in stretches if b > a]
    if len(st) < max(min_stretches, 1):
        return None
    means = np.array([f[a:b].mean(axis=0) for a, b in st])
    w = np.array([b - a for a, b in st], dtype=np.float64)  # length in samples (one rate)
    if not np.isfinite(means).all():
        return None
    m = (w[:, None] * means).sum(axis=0) / w.sum()
    if not 0.5 * G < np.linalg.norm(m) < 1.5 * G:
        return None
    r_level = _rot_taking(m / np.linalg.norm(m), np.array([0.0, 0.0, 1.0]))
    yaw, yaw_sigma, n_yaw = 0.0, None, 0
    if dv_dt is not None and use_yaw is not None and use_yaw.sum() >= 200:
        fl = f[use_yaw] @ r_level.T
        a = np.asarray(dv_dt)[use_yaw]
        a = a - a.mean()
        h = fl[:, :2] - fl[:, :2].mean(axis=0)
        cx, cy = float(h[:, 0] @ a), float(h[:, 1] @ a)
        yaw_c = float(np.arctan2(cy, cx))
        proj = h[:, 0] * np.cos(yaw_c) + h[:, 1] * np.sin(yaw_c)
        den = float(a @ a)
        slope = float(proj @ a) / den if den > 0 else 0.0
        corr = float(np.corrcoef(proj, a)[0, 1]) if den > 0 and proj.std() > 0 else 0.0
        n_yaw = int(use_yaw.sum())
        if 0.6 < slope < 1.5 and corr > 0.5:
            yaw = yaw_c
            # Lateral scatter over forward signal: the angle's standard error.
            lat = -h[:, 0] * np.sin(yaw_c) + h[:, 1] * np.cos(yaw_c)
            yaw_sigma = float(
                np.rad2deg(lat.std() / (np.sqrt(den / a.size) * np.sqrt(max(n_yaw / 100, 1))))
            )
            # The formula takes the samples as independent after 100 of them (1 s at 100 Hz);
            # the lateral specific force of the corners, the lean and the road are not, over
            # many seconds. The same fit on consecutive blocks of the samples shows what they
            # do; the ± is the larger of the two.
            blk = _yaw_block_sigma_deg(h, a, yaw_c)
            if blk is not None:
                yaw_sigma = max(yaw_sigma, blk)
    c, s = np.cos(-yaw), np.sin(-yaw)
    r_yaw = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    rot = r_yaw @ r_level
    # The up axis in the sensor frame is the mean specific force's direction (rot maps it to z).
    roll, pitch = tilt_deg(m)
    # Each stretch's own roll and pitch: their scatter is the ±.
    per = np.array([tilt_deg(mk) for mk in means])
    roll_sigma = weighted_standard_error(per[:, 0], w, roll)
    pitch_sigma = weighted_standard_error(per[:, 1], w, pitch)
    return Mounting(
        rotation=rot,
        roll_deg=roll,
        pitch_deg=pitch,
        yaw_deg=float(np.degrees(yaw)),
        roll_sigma_deg=roll_sigma,
        pitch_sigma_deg=pitch_sigma,
        roll_pitch_sigma_deg=None if roll_sigma is None else max(roll_sigma, pitch_sigma),
        yaw_sigma_deg=yaw_sigma,
        samples=int(w.sum()),
        stretches=len(st),
        yaw_samples=n_yaw,
    )


# A standard error from K blocks (or stretches) is itself uncertain: (x̄ − μ)/SE follows Student's
# t with K − 1 degrees of freedom, whose ±2 covers only 82 % (K = 3) to 91 % (K = 8) of the cases
# the normal ±2σ covers (95.45 %). Each ± below is the standard error times t_{K−1}(0.97725)/2
# (Student 1908; any statistics text's t table), so that ±2σ is the interval a reader expects.
_T_OVER_2 = (
    6.9839, 2.2633, 1.6534, 1.4347, 1.3243, 1.2583, 1.2144, 1.1832, 1.1599, 1.1418,
    1.1274, 1.1157, 1.1059, 1.0976, 1.0906, 1.0845, 1.0791, 1.0744, 1.0702, 1.0665,
    1.0632, 1.0601, 1.0574, 1.0548, 1.0525, 1.0504, 1.0485, 1.0467, 1.0450, 1.0434,
)  # fmt: skip


def coverage_factor(dof: int) -> float:
    """t_dof(0.97725)/2: the factor that makes ±2·(factor·SE) hold 95.45 % with ``dof`` degrees
    of freedom in the standard error (1 for dof > 30, where t is within 4 % of normal)."""
    if dof < 1:
        raise ValueError("a standard error needs at least one degree of freedom")
    return _T_OVER_2[dof - 1] if dof <= len(_T_OVER_2) else 1.0


#: Samples per block of the yaw's block scatter (12 s at 100 Hz, the clock offsets' block),
#: and the most blocks (a long log's blocks would each be short of turns and speed changes).
YAW_BLOCK_SAMPLES = 1200
YAW_MAX_BLOCKS = 12


def _yaw_block_sigma_deg(h: NDArray, a: NDArray, yaw_c: float) -> float | None:
    """The ± [deg] of the forward axis from its fit on consecutive blocks of the yaw's samples
    (``h`` the levelled horizontal specific force, ``a`` d(speed)/dt, both centred), each
    block's angle taken about ``yaw_c``. The whole log's fit sums the blocks' cross products,
    so it weighs each block by its Σa² (a block without speed changes says next to nothing):
    :func:`weighted_standard_error` with those weights, times :func:`coverage_factor` (K − 1).
    None below 3 blocks."""
    k = min(a.size // YAW_BLOCK_SAMPLES, YAW_MAX_BLOCKS)
    if k < 3:
        return None
    per, wts = [], []
    for hb, ab in zip(np.array_split(h, k), np.array_split(a, k), strict=True):
        hb = hb - hb.mean(axis=0)
        ab = ab - ab.mean()
        if float(ab @ ab) <= 0:
            continue
        d = float(np.arctan2(float(hb[:, 1] @ ab), float(hb[:, 0] @ ab))) - yaw_c
        per.append((d + np.pi) % (2 * np.pi) - np.pi)
        wts.append(float(ab @ ab))
    if len(per) < 3:
        return None
    se = weighted_standard_error(np.asarray(per), np.asarray(wts), 0.0)
    return None if se is None else float(np.rad2deg(coverage_factor(len(per) - 1) * se))


def block_sigma(values: NDArray) -> float | None:
    """The ± of a whole-log estimate from the same estimate on K disjoint blocks of the log:
    std(block values)/√K (the whole log's estimate is close to the blocks' mean), times
    :func:`coverage_factor` (K − 1). None below 3 blocks: two values are no scatter to speak of.

    It covers what differs from block to block (noise, the road, the manoeuvres), not what every
    block shares (a sensor's latency, a scale error common to the whole log).
    """
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    k = v.size
    if k < 3:
        return None
    return float(coverage_factor(k - 1) * np.std(v, ddof=1) / np.sqrt(k))
