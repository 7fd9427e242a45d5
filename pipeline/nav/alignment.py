"""Initial alignment of a stationary unit: accelerometer levelling and analytic gyrocompassing.

Both take body increments over the alignment span (N, 3) and return C_b^n (package
conventions: ENU / RFU, ``C = R3(-H) R1(pitch) R2(roll)``). At rest the mean specific force is
f^b = C^T (0, 0, g), i.e. g times the third row of C: (-cos(pitch) sin(roll), sin(pitch),
cos(pitch) cos(roll)) g.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from pipeline.core.errors import PipelineError
from pipeline.nav.earth import RATE_RADPS
from pipeline.nav.rotations import dcm_from_euler, euler_from_dcm


class EastBiasUnobservableWarning(UserWarning):
    """A gyrocompassed heading absorbs the east gyro bias: it cannot be estimated then."""


def _mean_increment(values: np.ndarray, name: str) -> np.ndarray:
    """Mean of an (N, 3) increment array, with PipelineError for unusable input."""
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] == 0:
        raise PipelineError(f"alignment: {name}: expected (N, 3) increments with N >= 1, "
                            f"got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise PipelineError(f"alignment: {name}: expected finite increments")
    return arr.mean(axis=0)


def level_angles(dv_mps: np.ndarray) -> tuple[float, float]:
    """(pitch, roll) [rad] from the mean body velocity increment (specific force direction).

    pitch = atan2(f_Y, sqrt(f_X^2 + f_Z^2)), roll = atan2(-f_X, f_Z); the scale of dv (its
    period) does not matter.
    """
    f = _mean_increment(dv_mps, "dv_mps")
    if not np.linalg.norm(f) > 0.0:
        raise PipelineError("alignment: dv_mps: expected a non-zero mean specific force")
    pitch = math.atan2(f[1], math.hypot(f[0], f[2]))
    roll = math.atan2(-f[0], f[2])
    return pitch, roll


def level(dv_mps: np.ndarray, *, heading_ref_rad: float) -> np.ndarray:
    """C_b^n (3, 3) with roll and pitch from the mean specific force, heading = heading_ref.

    docs/method.md §2 step 1: levelling with the accelerometers puts the horizontal accelerometer
    biases into the initial tilt, where they cancel. dv_mps (N, 3) body [m/s]; heading [rad].
    """
    pitch, roll = level_angles(dv_mps)
    return dcm_from_euler(heading_ref_rad, pitch, roll)


def gyrocompass(dtheta_rad: np.ndarray, dv_mps: np.ndarray, *, lat_rad: float,
                warn: bool = True) -> np.ndarray:
    """Analytic coarse alignment C_b^n (3, 3) from the mean specific force and Earth rate.

    Up is the mean specific force, east is w x f, north completes the triad (rows of C are
    the E, N, U axes in body coordinates). An east gyro error beta_E turns the heading by
    H_hat - H = -beta_E / (Omega cos L); the east bias is then unobservable by any static
    estimator, so this warns (:class:`EastBiasUnobservableWarning`) unless ``warn`` is False.
    dtheta_rad, dv_mps (N, 3) body [rad], [m/s]; lat_rad only for the plausibility check.
    Heading of the result: :func:`heading_rad`.
    """
    w = _mean_increment(dtheta_rad, "dtheta_rad")
    f = _mean_increment(dv_mps, "dv_mps")
    if abs(math.cos(lat_rad)) < 0.1:
        raise PipelineError(
            f"alignment: latitude {math.degrees(lat_rad):.2f} deg: expected |latitude| < 84 deg "
            "for gyrocompassing (the horizontal Earth rate vanishes at the poles)"
        )
    up = f / np.linalg.norm(f)
    east = np.cross(w, f)
    norm_e = np.linalg.norm(east)
    if not norm_e > 0.0:
        raise PipelineError("alignment: dtheta_rad: expected a mean rate with a horizontal "
                            "component (the Earth rate)")
    east = east / norm_e
    north = np.cross(up, east)
    if warn:
        warnings.warn(
            "gyrocompass heading: the east gyro bias is absorbed into the heading "
            "(unobservable); give the reference heading to estimate it",
            EastBiasUnobservableWarning,
            stacklevel=2,
        )
    return np.stack([east, north, up])


def heading_rad(c_b_n: np.ndarray) -> float:
    """Heading [rad] in [0, 2 pi) of an attitude C_b^n (3, 3)."""
    return float(euler_from_dcm(np.asarray(c_b_n, float))[0])


def gyrocompass_heading_sigma_rad(east_gyro_sigma_radps: float, lat_rad: float) -> float:
    """1-sigma heading error [rad] of :func:`gyrocompass` for an east gyro error 1-sigma [rad/s].

    |dH| = beta_E / (Omega cos L) to first order (accelerometer terms enter through the tilt and
    are smaller by Omega sin L / g per m/s^2 of bias).
    """
    return east_gyro_sigma_radps / (RATE_RADPS * abs(math.cos(lat_rad)))
