"""Routes over the plane: the surveyed block driven clockwise or counter-clockwise.

A route is a curvature profile κ(s) (straights, clothoid entries and exits, circular arcs)
integrated into a path in the survey's frame, plus a smooth lateral wander of the rider.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pipeline.core.geometry import RoundedRectangle, direction_sign


@dataclass(frozen=True)
class RoutePath:
    """A path sampled every ``ds`` metres of arc length, in the navigation frame (x north, y east)."""

    s: NDArray[np.float64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    psi: NDArray[np.float64]
    kappa: NDArray[np.float64]  # curvature [1/m], positive for right turns
    # Block routes: which side of the survey (0..3, the survey's own order: 0 = the first side,
    # 1 = the one after it clockwise) each sample is on; corners count to the side they leave.
    side: NDArray[np.int64] | None = None


def _corner_kappa(s: NDArray, radius: float, transition: float) -> NDArray:
    """Curvature of a 90° corner: clothoid up, arc, clothoid down (s from the corner's start)."""
    arc = np.pi / 2 * radius - transition  # arc length so that the total turn is π/2
    if arc < 0:
        raise ValueError("corner transition too long for its radius")
    k = np.zeros_like(s)
    up = (s >= 0) & (s < transition)
    k[up] = s[up] / (transition * radius)
    mid = (s >= transition) & (s < transition + arc)
    k[mid] = 1.0 / radius
    dn = (s >= transition + arc) & (s < 2 * transition + arc)
    k[dn] = (2 * transition + arc - s[dn]) / (transition * radius)
    return k


def _corner_length(radius: float, transition: float) -> float:
    return np.pi / 2 * radius + transition


def _corner_geometry(radius: float, transition: float, ds: float = 0.01) -> tuple[float, float]:
    """Tangent length and apex-to-vertex distance of a 90° right corner.

    The corner starts at the origin heading +a and ends heading +b, so its entry and exit tangents
    meet at the vertex (T, 0), T being the end point's a coordinate (and, by symmetry, its b).
    """
    s = np.arange(0.0, _corner_length(radius, transition) + ds / 2, ds)
    k = _corner_kappa(s, radius, transition)
    psi = np.concatenate([[0.0], np.cumsum(0.5 * (k[1:] + k[:-1]) * ds)])
    mid = 0.5 * (psi[1:] + psi[:-1])
    a = np.concatenate([[0.0], np.cumsum(np.cos(mid) * ds)])
    b = np.concatenate([[0.0], np.cumsum(np.sin(mid) * ds)])
    t = 0.5 * (a[-1] + b[-1])  # averaging halves the quadrature error
    j = s.size // 2
    return t, float(np.hypot(a[j] - t, b[j]))


def block_route(
    survey: RoundedRectangle,
    direction: str,
    *,
    laps: float,
    start_along_m: float,
    lane_offset_m: float,
    corner_radius_m: float,
    transition_m: float,
    ds: float = 0.05,
) -> RoutePath:
    """The rider's line around the block: ``lane_offset_m`` right of the centreline.

    Starts on the first side of the survey, ``start_along_m`` from its first corner (in the
    direction of travel), and covers ``laps`` laps of the rider's own line.
    """
    sign = direction_sign(direction)
    off_in = sign * lane_offset_m  # towards the block interior
    lp, wp = survey.length_m - 2 * off_in, survey.width_m - 2 * off_in
    # Choose the arc radius so that the corner's apex lies on the line's fillet, a circle of radius
    # corner_radius_m − off_in concentric with the survey's (apex (√2 − 1)·r from the vertex).
    target = (np.sqrt(2.0) - 1.0) * max(corner_radius_m - off_in, 1.0)
    lo, hi = 2.0 * transition_m / np.pi + 1e-6, 200.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if _corner_geometry(mid, transition_m, ds=0.05)[1] < target:
            lo = mid
        else:
            hi = mid
    radius = hi
    tl = _corner_geometry(radius, transition_m)[0]
    sides = [lp, wp, lp, wp]
    seq: list[tuple[str, float]] = []
    for side in sides:
        seq += [("straight", side - 2 * tl), ("corner", _corner_length(radius, transition_m))]
    lap_len = sum(length for _, length in seq)
    total = laps * lap_len
    s = np.arange(0.0, total + ds / 2, ds)
    # Start position within the lap: the rider's line is the survey rectangle moved off_in inwards,
    # so its first straight begins off_in + tl from the survey's first corner.
    s_lap0 = start_along_m - off_in - tl
    if not 0 <= s_lap0 <= sides[0] - 2 * tl:
        raise ValueError("start_along_m must lie on the straight part of the first side")
    sl = (s + s_lap0) % lap_len
    kappa = np.zeros_like(s)
    acc = 0.0
    for kind, length in seq:
        if kind == "corner":
            m = (sl >= acc) & (sl < acc + length)
            kappa[m] = _corner_kappa(sl[m] - acc, radius, transition_m)
        acc += length
    kappa *= sign
    psi_local = np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * ds)])
    mid = 0.5 * (psi_local[1:] + psi_local[:-1])
    # Local frame: a along the first side, b to its right. Clockwise runs leave along +a on the
    # near side (b = off_in); counter-clockwise runs run along −a on the same side.
    a0 = start_along_m if sign > 0 else survey.length_m - start_along_m
    heading_a = 0.0 if sign > 0 else np.pi
    ca = np.cos(heading_a + mid) * ds
    cb = np.sin(heading_a + mid) * ds
    a = a0 + np.concatenate([[0.0], np.cumsum(ca)])
    b = off_in + np.concatenate([[0.0], np.cumsum(cb)])
    x, y = survey.from_local(a, b)
    psi = survey.heading + heading_a + psi_local
    # Survey side of each sample: cw runs take the sides in order 0, 1, 2, 3 from the first;
    # ccw runs leave along side 0 backwards, then 3, 2, 1.
    side_seq = np.zeros_like(s, dtype=np.int64)
    acc = 0.0
    for j, (_kind, length) in enumerate(seq):
        m = (sl >= acc) & (sl < acc + length)
        side_seq[m] = j // 2
        acc += length
    side = side_seq if sign > 0 else (-side_seq) % 4
    return RoutePath(s, x, y, psi, kappa, side)


def add_wander(
    route: RoutePath, rng: np.random.Generator, amplitude_m: float, min_wavelength_m: float
) -> RoutePath:
    """Displace the line sideways by a smooth random wander and recompute heading and curvature.

    The wander is a sum of sinusoids with random phases (wavelengths ≥ ``min_wavelength_m``),
    faded in over the first 30 m so the run starts exactly on the rider's line.
    """
    if amplitude_m == 0:
        return route
    s = route.s
    n_modes = 6
    wl = rng.uniform(min_wavelength_m, 4 * min_wavelength_m, n_modes)
    ph = rng.uniform(0, 2 * np.pi, n_modes)
    w = (
        np.sum(np.sin(2 * np.pi * s[:, None] / wl + ph), axis=1)
        * amplitude_m
        / np.sqrt(n_modes / 2)
    )
    w *= np.clip(s / 30.0, 0.0, 1.0) ** 2
    nx, ny = -np.sin(route.psi), np.cos(route.psi)  # right-hand normal in (north, east)
    x, y = route.x + w * nx, route.y + w * ny
    dx, dy = np.gradient(x), np.gradient(y)
    psi = np.unwrap(np.arctan2(dy, dx))
    seg = np.hypot(dx, dy)
    kappa = np.gradient(psi) / seg
    s_new = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    return RoutePath(s_new, x, y, psi, kappa, route.side)


def figure_eight_route(
    radius_m: float,
    laps: float,
    *,
    ds: float = 0.05,
    x0: float = 0.0,
    y0: float = 0.0,
    psi0: float = 0.0,
) -> RoutePath:
    """A figure eight of two tangent circles: a right-hand loop, then a left-hand loop.

    Both circles touch at the start point with the same tangent, so every lap closes exactly;
    the curvature flips from +1/R to −1/R there (the rider's roll lag smooths the lean through
    zero).
    """
    n_loop = max(8, round(2 * np.pi * radius_m / ds))
    ds = 2 * np.pi * radius_m / n_loop  # a whole number of steps per loop: each turns exactly 2π
    k = np.full(n_loop, 1.0 / radius_m)
    lap = np.concatenate([k, -k])
    kappa = np.resize(lap, round(laps * lap.size))
    # Piecewise-constant curvature per step: integrate exactly (arcs), so the loops close.
    s = np.arange(kappa.size + 1) * ds
    dpsi = kappa * ds
    psi = psi0 + np.concatenate([[0.0], np.cumsum(dpsi)])
    chord = ds * np.sinc(dpsi / (2 * np.pi))
    mid = psi[:-1] + 0.5 * dpsi
    x = x0 + np.concatenate([[0.0], np.cumsum(chord * np.cos(mid))])
    y = y0 + np.concatenate([[0.0], np.cumsum(chord * np.sin(mid))])
    return RoutePath(s, x, y, psi, np.concatenate([kappa, kappa[-1:]]))


def weave_route(
    amplitude_m: float,
    wavelength_m: float,
    length_m: float,
    *,
    ds: float = 0.05,
    x0: float = 0.0,
    y0: float = 0.0,
    psi0: float = 0.0,
) -> RoutePath:
    """A sinusoidal weave: lateral offset A sin(2πa/L) about a straight line along ψ₀.

    Heading and curvature come from the exact shape, re-sampled every ``ds`` of arc length.
    """
    a = np.arange(0.0, length_m + ds / 2, ds / 4)
    k2 = 2 * np.pi / wavelength_m
    b = amplitude_m * np.sin(k2 * a)
    db = amplitude_m * k2 * np.cos(k2 * a)
    ddb = -amplitude_m * k2**2 * np.sin(k2 * a)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(a), np.diff(b)))])
    s = np.arange(0.0, arc[-1], ds)
    heading = np.arctan(db)
    kappa = ddb / (1 + db**2) ** 1.5  # positive: turning towards +b, i.e. right of ψ₀
    ai, bi = np.interp(s, arc, a), np.interp(s, arc, b)
    c, sn = np.cos(psi0), np.sin(psi0)
    x = x0 + ai * c - bi * sn
    y = y0 + ai * sn + bi * c
    return RoutePath(s, x, y, psi0 + np.interp(s, arc, heading), np.interp(s, arc, kappa))
