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
from numpy.typing import NDArray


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
        return -d if _direction_sign(direction) > 0 else d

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
        if _direction_sign(direction) < 0:
            p = p[::-1]
        return Polyline(p, closed=True)


def _direction_sign(direction: str) -> int:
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

        The foot is the nearest point on the nearest segment; the sign is that of the offset
        along the segment's right-hand normal (−dy, dx). Segments are split into pieces of at
        most 2 m and the ``k`` pieces with the nearest midpoints are checked exactly; a point is
        re-checked against every piece unless the bound |P − M_k| − ℓ_max/2 ≥ d̂ proves that no
        unchecked piece can be nearer (M_k the k-th nearest midpoint, ℓ_max the longest piece).
        The result is therefore exact, and fast when the path stays near the line.
        """
        from scipy.spatial import cKDTree

        a, b = self.segments()
        seg_len = np.hypot(*(b - a).T)
        s0 = np.concatenate([[0.0], np.cumsum(seg_len)[:-1]])
        # Split long segments so that midpoints bound distances tightly.
        pieces = np.maximum(1, np.ceil(seg_len / 2.0).astype(int))
        idx = np.repeat(np.arange(seg_len.size), pieces)
        frac0 = np.concatenate([np.arange(n) / n for n in pieces])
        frac1 = np.concatenate([np.arange(1, n + 1) / n for n in pieces])
        pa = a[idx] + frac0[:, None] * (b - a)[idx]
        pb = a[idx] + frac1[:, None] * (b - a)[idx]
        ps0 = s0[idx] + frac0 * seg_len[idx]
        px, py = np.ravel(x).astype(np.float64), np.ravel(y).astype(np.float64)
        pts = np.column_stack([px, py])
        tree = cKDTree(0.5 * (pa + pb))
        lmax = float(np.max(np.hypot(*(pb - pa).T)))
        n_pieces = idx.size
        xte = np.empty(px.size)
        along = np.empty(px.size)
        todo = np.arange(px.size)
        # Widen the candidate set for the points the bound cannot settle (far from the line).
        for kk in (k, 8 * k, n_pieces):
            kk = min(kk, n_pieces)
            if kk == n_pieces:
                cand = np.broadcast_to(np.arange(n_pieces), (todo.size, n_pieces))
                rk = np.full(todo.size, np.inf)
            else:
                rk, cand = tree.query(pts[todo], k=kk)
                cand = cand.reshape(todo.size, kk)
                rk = rk.reshape(todo.size, kk)[:, -1]
            xt, al, dist = _nearest_on_pieces(pts[todo], pa, pb, ps0, cand)
            sure = rk - 0.5 * lmax >= dist
            xte[todo[sure]], along[todo[sure]] = xt[sure], al[sure]
            todo = todo[~sure]
            if todo.size == 0:
                break
        return xte.reshape(np.shape(x)), along.reshape(np.shape(x))


def _nearest_on_pieces(pts, pa, pb, ps0, cand, chunk: int = 4096):
    """Exact nearest foot over candidate pieces ``cand`` (n, k) for each point."""
    n = pts.shape[0]
    xte, along, dist = np.empty(n), np.empty(n), np.empty(n)
    for i in range(0, n, chunk):
        c = cand[i : i + chunk]
        a, b = pa[c], pb[c]
        d = b - a
        e = pts[i : i + chunk, None, :] - a
        l2 = np.maximum(np.einsum("nkj,nkj->nk", d, d), 1e-300)
        t = np.clip(np.einsum("nkj,nkj->nk", e, d) / l2, 0.0, 1.0)
        f = e - t[..., None] * d
        dist2 = np.einsum("nkj,nkj->nk", f, f)
        j = np.argmin(dist2, axis=1)
        r = np.arange(j.size)
        dj, fj = d[r, j], f[r, j]
        side = -dj[:, 1] * fj[:, 0] + dj[:, 0] * fj[:, 1]
        dd = np.sqrt(dist2[r, j])
        xte[i : i + chunk] = np.copysign(dd, side)
        along[i : i + chunk] = ps0[c[r, j]] + t[r, j] * np.sqrt(l2[r, j])
        dist[i : i + chunk] = dd
    return xte, along, dist
