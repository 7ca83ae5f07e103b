"""Survey geometry: the road centreline and the signed cross-track error to it.

Coordinates are the navigation frame of :mod:`pipeline`: x north, y east (NED). A positive
cross product x₁y₂ − y₁x₂ therefore means a clockwise (right) turn seen from above, and the
right-hand normal of a direction (dx, dy) is (−dy, dx).

Sign of the cross-track error (XTE): positive to the **right of the direction of travel**. On the
block driven clockwise the inside of the block is on the right, so corner cutting shows as
positive XTE; driven counter-clockwise it shows as negative XTE.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class RoundedRectangle:
    """A rectangular block: the centreline of its road, with optional corner fillets.

    ``origin`` (x north, y east) is the first corner of the sharp rectangle; the first side leaves
    it along ``heading`` (rad, clockwise from north) for ``length_m``; the second side turns right
    for ``width_m``. Traversing the corners in that order is clockwise seen from above.
    """

    length_m: float
    width_m: float
    road_width_m: float
    corner_radius_m: float = 0.0
    origin_x: float = 0.0
    origin_y: float = 0.0
    heading: float = 0.0

    def __post_init__(self) -> None:
        if self.length_m <= 0 or self.width_m <= 0 or self.road_width_m <= 0:
            raise ValueError(
                "survey rectangle: length_m, width_m and road_width_m must be positive"
            )
        if not 0 <= self.corner_radius_m <= 0.5 * min(self.length_m, self.width_m):
            raise ValueError(
                "survey rectangle: corner_radius_m must lie in [0, min(length, width)/2]"
            )

    @property
    def half_width_m(self) -> float:
        return 0.5 * self.road_width_m

    @property
    def perimeter_m(self) -> float:
        rc = self.corner_radius_m
        return 2 * (self.length_m + self.width_m) - 8 * rc + 2 * np.pi * rc

    def _axes(self) -> tuple[NDArray, NDArray]:
        h = np.array([np.cos(self.heading), np.sin(self.heading)])
        r = np.array([-np.sin(self.heading), np.cos(self.heading)])
        return h, r

    def corners(self) -> NDArray[np.float64]:
        """The four sharp corners (4, 2), in clockwise order from ``origin``."""
        h, r = self._axes()
        p0 = np.array([self.origin_x, self.origin_y])
        return np.array(
            [
                p0,
                p0 + self.length_m * h,
                p0 + self.length_m * h + self.width_m * r,
                p0 + self.width_m * r,
            ]
        )

    def to_local(self, x: NDArray, y: NDArray) -> tuple[NDArray, NDArray]:
        """Coordinates along the first side (a) and to its right (b), from the origin corner."""
        h, r = self._axes()
        dx, dy = np.asarray(x) - self.origin_x, np.asarray(y) - self.origin_y
        return dx * h[0] + dy * h[1], dx * r[0] + dy * r[1]

    def from_local(self, a: NDArray, b: NDArray) -> tuple[NDArray, NDArray]:
        h, r = self._axes()
        return self.origin_x + a * h[0] + b * r[0], self.origin_y + a * h[1] + b * r[1]

    def signed_distance(self, x: NDArray, y: NDArray) -> NDArray[np.float64]:
        """Signed distance to the centreline: negative inside the block, positive outside.

        Closed form for a rounded box (distance to the box shrunk by the corner radius, minus
        the radius), so it costs a few flops per point however long the path.
        """
        a, b = self.to_local(x, y)
        ha, hb, rc = 0.5 * self.length_m, 0.5 * self.width_m, self.corner_radius_m
        qa = np.abs(a - ha) - (ha - rc)
        qb = np.abs(b - hb) - (hb - rc)
        outside = np.hypot(np.maximum(qa, 0.0), np.maximum(qb, 0.0))
        inside = np.minimum(np.maximum(qa, qb), 0.0)
        return outside + inside - rc

    def cross_track_error(self, x: NDArray, y: NDArray, direction: str) -> NDArray[np.float64]:
        """Signed XTE [m], positive right of travel, for a run driven ``"cw"`` or ``"ccw"``."""
        d = self.signed_distance(x, y)
        return -d if direction_sign(direction) > 0 else d

    def centreline(self, direction: str = "cw", max_step_deg: float = 1.0) -> Polyline:
        """The centreline as a closed polyline in the direction of travel (corners as fine arcs)."""
        rc = self.corner_radius_m
        h, r = self._axes()
        pts = []
        c = self.corners()
        # Corner k joins side (k-1) to side k; the fillet centre is rc inside both sides.
        inward = [r + h, -h + r, -r - h, h - r]  # towards the block interior at corners 0..3
        for k in range(4):
            if rc == 0:
                pts.append(c[k])
                continue
            centre = c[k] + rc * inward[k]
            # Arc from the tangent point on side k-1 to the one on side k, turning right by 90°.
            d_in = [h, r, -h, -r][(k - 1) % 4]
            n_in = np.array([-d_in[1], d_in[0]])  # right-hand normal of the incoming side
            a0 = np.arctan2(-n_in[1], -n_in[0])  # angle of (tangent point − centre)
            n = max(2, int(np.ceil(90.0 / max_step_deg)) + 1)
            ang = a0 + np.linspace(0.0, np.pi / 2, n)
            pts.extend(centre + rc * np.column_stack([np.cos(ang), np.sin(ang)]))
        p = np.array(pts)
        if direction_sign(direction) < 0:
            p = p[::-1]
        return Polyline(p, closed=True)


def as_xy(a: ArrayLike, name: str) -> NDArray[np.float64]:
    """``a`` as an (n, 2) float array of (x north, y east) points; refused naming ``name``."""
    xy = np.asarray(a, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ValueError(f"{name} must have shape (n, 2) as (x north, y east), got {xy.shape}")
    return xy


def direction_sign(direction: str) -> int:
    """+1 for a clockwise run (``"cw"``: yaw grows, right turns), -1 for ``"ccw"``; else refused."""
    if direction == "cw":
        return 1
    if direction == "ccw":
        return -1
    raise ValueError(f"direction must be 'cw' or 'ccw', got {direction!r}")


@dataclass(frozen=True)
class Polyline:
    """A surveyed centreline as vertices (m, 2) in (x north, y east), in the direction of travel."""

    points: NDArray[np.float64]
    closed: bool = False

    def segments(self) -> tuple[NDArray, NDArray]:
        p = np.asarray(self.points, dtype=np.float64)
        q = np.vstack([p, p[:1]]) if self.closed else p
        return q[:-1], q[1:]

    def length_m(self) -> float:
        a, b = self.segments()
        return float(np.hypot(*(b - a).T).sum())

    def cross_track_error(
        self, x: NDArray, y: NDArray, k: int = 32
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Signed XTE (positive right of travel) and along-track distance of the foot point.

        The foot is the nearest point on the nearest segment, found exactly through the
        polyline's candidate grid (:mod:`pipeline.core.segment_grid`, built once per polyline
        and cached); on an exact tie of distances the segment first in travel order wins. The
        sign is that of the offset along the segment's right-hand normal (−dy, dx). ``k`` is
        accepted for compatibility and ignored (it sized the candidate sets of the former
        KD-tree search). A NaN point gives NaN.
        """
        from pipeline.core.segment_grid import polyline_index, signed_xte

        del k
        a, b = self.segments()
        if len(a) == 0:
            raise ValueError("Polyline.cross_track_error: the polyline has no segment")
        seg, grid, start, cand, cand_d, s0 = polyline_index(a, b)
        px = np.ascontiguousarray(np.ravel(x), dtype=np.float64)
        py = np.ascontiguousarray(np.ravel(y), dtype=np.float64)
        if px.size != py.size:
            raise ValueError(f"cross_track_error: x and y differ in size ({px.size}, {py.size})")
        xte = np.empty(px.size)
        along = np.empty(px.size)
        signed_xte(px, py, seg, grid, start, cand, cand_d, s0, xte, along)
        return xte.reshape(np.shape(x)), along.reshape(np.shape(x))
