"""WGS-84 geodetic ↔ ECEF ↔ local ENU/NED, vectorised — reference trajectories from GNSS fixes.

Why: a ``sensor_msgs/NavSatFix`` track (latitude/longitude in degrees, ellipsoidal altitude in m)
becomes a reference path in the navigation frame only after it is put on a local tangent plane.
Over a test track (≲ 10 km) the exact ECEF → ENU rotation about one origin is exact up to float
rounding, so no small-area approximation is needed.

Conventions: angles in **degrees** at the API (as NavSatFix carries them), metres otherwise. ENU is
(east, north, up) about the origin; :func:`geodetic_to_ned` gives motonav's (north, east, down),
see :mod:`pipeline`. The origin is the first valid fix (``status >= 0`` and finite) unless one is
configured.

Formulas: ECEF from geodetic is the closed form with the prime-vertical radius
N = a / sqrt(1 − e² sin² φ). ECEF → geodetic uses Bowring's method with two Newton refinements of
the latitude, which is sub-millimetre everywhere near the Earth's surface (checked by round trip in
``tests/test_geodesy.py``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: WGS-84 semi-major axis [m] and flattening (NIMA TR8350.2).
WGS84_A = 6_378_137.0
WGS84_F = 1.0 / 298.257223563
WGS84_B = WGS84_A * (1.0 - WGS84_F)
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)  # first eccentricity squared
WGS84_EP2 = WGS84_E2 / (1.0 - WGS84_E2)  # second eccentricity squared


def geodetic_to_ecef(lat_deg: Any, lon_deg: Any, alt_m: Any) -> np.ndarray:
    """(…, 3) ECEF x, y, z [m] of WGS-84 latitude/longitude [deg] and ellipsoidal height [m]."""
    lat = np.radians(np.asarray(lat_deg, np.float64))
    lon = np.radians(np.asarray(lon_deg, np.float64))
    h = np.asarray(alt_m, np.float64)
    sl, cl = np.sin(lat), np.cos(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sl * sl)
    x = (n + h) * cl * np.cos(lon)
    y = (n + h) * cl * np.sin(lon)
    z = (n * (1.0 - WGS84_E2) + h) * sl
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_geodetic(xyz: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`geodetic_to_ecef`: (lat_deg, lon_deg, alt_m) of (…, 3) ECEF points."""
    p3 = np.asarray(xyz, np.float64)
    x, y, z = p3[..., 0], p3[..., 1], p3[..., 2]
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    # Bowring's initial parametric latitude, then Newton steps on the geodetic latitude.
    beta = np.arctan2(z * WGS84_A, p * WGS84_B)
    lat = np.arctan2(
        z + WGS84_EP2 * WGS84_B * np.sin(beta) ** 3, p - WGS84_E2 * WGS84_A * np.cos(beta) ** 3
    )
    for _ in range(2):
        beta = np.arctan2((1.0 - WGS84_F) * np.sin(lat), np.cos(lat))
        lat = np.arctan2(
            z + WGS84_EP2 * WGS84_B * np.sin(beta) ** 3,
            p - WGS84_E2 * WGS84_A * np.cos(beta) ** 3,
        )
    sl, cl = np.sin(lat), np.cos(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sl * sl)
    # Height: well conditioned away from the poles via p, near them via z.
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.where(np.abs(cl) > 1e-3, p / cl - n, z / sl - n * (1.0 - WGS84_E2))
    return np.degrees(lat), np.degrees(lon), h


def _rotation_ecef_to_enu(lat0_deg: float, lon0_deg: float) -> np.ndarray:
    """3×3 matrix R with enu = R @ (ecef − ecef0)."""
    la, lo = np.radians(lat0_deg), np.radians(lon0_deg)
    sla, cla, slo, clo = np.sin(la), np.cos(la), np.sin(lo), np.cos(lo)
    return np.array(
        [
            [-slo, clo, 0.0],
            [-sla * clo, -sla * slo, cla],
            [cla * clo, cla * slo, sla],
        ]
    )


def _origin(lat0: float, lon0: float, alt0: float) -> tuple[float, float, float]:
    vals = (float(lat0), float(lon0), float(alt0))
    if not all(np.isfinite(vals)) or not -90.0 <= vals[0] <= 90.0:
        raise ValueError(f"invalid geodetic origin {vals}")
    return vals


def geodetic_to_enu(
    lat_deg: Any, lon_deg: Any, alt_m: Any, lat0_deg: float, lon0_deg: float, alt0_m: float
) -> np.ndarray:
    """(…, 3) east, north, up [m] of geodetic points about the origin (lat0, lon0, alt0)."""
    lat0, lon0, alt0 = _origin(lat0_deg, lon0_deg, alt0_m)
    ecef = geodetic_to_ecef(lat_deg, lon_deg, alt_m)
    ecef0 = geodetic_to_ecef(lat0, lon0, alt0)
    return (ecef - ecef0) @ _rotation_ecef_to_enu(lat0, lon0).T


def enu_to_geodetic(
    enu: Any, lat0_deg: float, lon0_deg: float, alt0_m: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`geodetic_to_enu`: (lat_deg, lon_deg, alt_m) of (…, 3) ENU points."""
    lat0, lon0, alt0 = _origin(lat0_deg, lon0_deg, alt0_m)
    ecef = np.asarray(enu, np.float64) @ _rotation_ecef_to_enu(lat0, lon0)
    return ecef_to_geodetic(ecef + geodetic_to_ecef(lat0, lon0, alt0))


def geodetic_to_ned(
    lat_deg: Any, lon_deg: Any, alt_m: Any, lat0_deg: float, lon0_deg: float, alt0_m: float
) -> np.ndarray:
    """(…, 3) north, east, down [m] (motonav's navigation frame) about the origin."""
    enu = geodetic_to_enu(lat_deg, lon_deg, alt_m, lat0_deg, lon0_deg, alt0_m)
    return np.stack([enu[..., 1], enu[..., 0], -enu[..., 2]], axis=-1)


def valid_fixes(lat_deg: Any, lon_deg: Any, alt_m: Any, status: Any = None) -> np.ndarray:
    """Boolean mask of usable fixes: finite, |lat| ≤ 90, |lon| ≤ 180, not (0, 0), ``status >= 0``.

    ``status`` is NavSatFix ``status.status`` (−1 = STATUS_NO_FIX; 0 fix, 1 SBAS, 2 GBAS). The
    altitude may be unknown (NaN; many phones report none): it does not make a fix unusable,
    see :func:`fixes_to_enu`. (0°, 0°) exactly is what receivers and phone loggers write before a
    first fix, not a place anyone rides.
    """
    lat = np.asarray(lat_deg, np.float64)
    lon = np.asarray(lon_deg, np.float64)
    ok = np.isfinite(lat) & np.isfinite(lon)
    with np.errstate(invalid="ignore"):
        ok &= (np.abs(lat) <= 90.0) & (np.abs(lon) <= 180.0) & ~((lat == 0.0) & (lon == 0.0))
    if status is not None:
        ok &= np.asarray(status) >= 0
    return ok


def fixes_to_enu(
    lat_deg: Any,
    lon_deg: Any,
    alt_m: Any,
    status: Any = None,
    origin: tuple[float, float, float] | None = None,
) -> tuple[np.ndarray, np.ndarray, tuple[float, float, float]]:
    """A GNSS track → (enu (m, 3) of the valid fixes, mask of those fixes, origin used).

    Invalid fixes (see :func:`valid_fixes`) are dropped. ``origin`` = (lat, lon, alt) is the
    configured reference point; default: the first valid fix. Raises ``ValueError`` if there is
    no valid fix and no origin.
    """
    ok = valid_fixes(lat_deg, lon_deg, alt_m, status)
    lat = np.asarray(lat_deg, np.float64)[ok]
    lon = np.asarray(lon_deg, np.float64)[ok]
    alt = np.asarray(alt_m, np.float64)[ok]
    # An unknown altitude takes the track's median (or 0): east/north move by well under a
    # millimetre per 10 m of altitude error within a few kilometres of the origin.
    known = np.isfinite(alt)
    if not known.all():
        alt = np.where(known, alt, float(np.median(alt[known])) if known.any() else 0.0)
    if origin is None:
        if lat.size == 0:
            raise ValueError("no valid GNSS fix (status >= 0, finite) to take as the origin")
        origin = (float(lat[0]), float(lon[0]), float(alt[0]))
    origin = _origin(*origin)
    return geodetic_to_enu(lat, lon, alt, *origin), ok, origin


__all__ = [
    "WGS84_A",
    "WGS84_E2",
    "WGS84_F",
    "ecef_to_geodetic",
    "enu_to_geodetic",
    "fixes_to_enu",
    "geodetic_to_ecef",
    "geodetic_to_enu",
    "geodetic_to_ned",
    "valid_fixes",
]
