"""WGS-84 Earth model: normal gravity, radii of curvature, Earth rate in ENU.

Latitude in rad, height in m; outputs SI. Vectorised over any leading shape.
"""

from __future__ import annotations

import numpy as np

#: Earth rotation rate [rad/s].
RATE_RADPS = 7.292115e-5
#: WGS-84 semi-major axis [m] and first eccentricity squared.
A_M = 6378137.0
E2 = 6.69437999014e-3
#: WGS-84 normal gravity at the equator and pole [m/s^2] (Somigliana).
GE_MPS2 = 9.7803253359
GP_MPS2 = 9.8321849378
#: WGS-84 flattening and m = omega^2 a^2 b / GM for the free-air height correction.
F = 1.0 / 298.257223563
M_RATIO = 0.00344978650684



def gravity_mps2(lat_rad: np.ndarray | float, height_m: np.ndarray | float = 0.0) -> np.ndarray:
    """WGS-84 normal gravity magnitude [m/s^2] (Somigliana, second-order height correction)."""
    s2 = np.sin(lat_rad) ** 2
    b = A_M * (1.0 - F)
    k = (b * GP_MPS2) / (A_M * GE_MPS2) - 1.0
    g0 = GE_MPS2 * (1.0 + k * s2) / np.sqrt(1.0 - E2 * s2)
    h = np.asarray(height_m, dtype=float)
    return g0 * (1.0 - 2.0 / A_M * (1.0 + F + M_RATIO - 2.0 * F * s2) * h + 3.0 / A_M**2 * h**2)


def radii_m(lat_rad: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Meridian R_M and prime-vertical R_N radii of curvature [m] (without height)."""
    s2 = np.sin(lat_rad) ** 2
    w = np.sqrt(1.0 - E2 * s2)
    r_n = A_M / w
    r_m = A_M * (1.0 - E2) / w**3
    return r_m, r_n


def earth_rate_enu(lat_rad: np.ndarray | float) -> np.ndarray:
    """Earth rate in ENU, (..., 3) [rad/s]: (0, Omega cos L, Omega sin L)."""
    lat = np.asarray(lat_rad, dtype=float)
    return np.stack(
        [np.zeros_like(lat), RATE_RADPS * np.cos(lat), RATE_RADPS * np.sin(lat)], axis=-1
    )


def schuler_period_s(lat_rad: float, height_m: float = 0.0) -> float:
    """Schuler period 2 pi sqrt(R/g) with R the geometric mean radius [s]."""
    r_m, r_n = radii_m(lat_rad)
    r = np.sqrt(r_m * r_n) + height_m
    return float(2.0 * np.pi * np.sqrt(r / gravity_mps2(lat_rad, height_m)))
