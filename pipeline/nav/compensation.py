"""A unit's error model as its compensation: the one conversion to SI and the one inverse.

The model (:mod:`pipeline.nav.multiposition`; row i sensor axis, column j input axis, body X,
Y, Z)::

    gyro            w_meas = w + b + B w                       [rad/s]
    accelerometer   f_meas = f + a + A f + k f^2 (elementwise)  [m/s^2]

and its compensation, what removes it from the measured rate and specific force::

    w = (I + B)^-1 (w_meas - b)
    f = f1 - (I + A)^-1 k f1^2,   f1 = (I + A)^-1 (f_meas - a)

The quadratic term is evaluated at the once-compensated force f1 instead of the true f: what
that leaves is (I + A)^-1 k (f1^2 - f^2), about 2 k^2 f^3, 2e-9 of g for k = 30 micro-g/g^2 at
1 g (tests/nav/test_compensation.py).

:meth:`Compensation.of_record_units` is the one place the model's record units (deg/h, ppm,
micro-g, micro-g/g^2; :mod:`pipeline.archive.metadata.error_model`) become SI, a coefficient
that is not observable (NaN) taken as zero: the fit's own model
(:meth:`pipeline.nav.multiposition.ErrorModel.compensation`) and an archive's ``error_model``
record (``ErrorModelRecord.compensation``, the view's attitude) both come through it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.core.units import DPH_PER_RADPS, MPS2_PER_UG, RATIO_PER_PPM, UGPG2_PER_S2PM


def _zeroed(values: np.ndarray) -> np.ndarray:
    """``values`` as floats with NaN (not observable) as zero."""
    x = np.asarray(values, dtype=float)
    return np.where(np.isfinite(x), x, 0.0)


def _apply_inverse(matrix: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(N, 3) rows of (I + matrix)^-1 x, as three column products (a small (N, 3) @ (3, 3)
    product through BLAS cost more than the products themselves; benchmarks/README.md,
    view_attitude)."""
    inverse = np.linalg.inv(np.eye(3) + matrix)
    return x[:, :1] * inverse[:, 0] + x[:, 1:2] * inverse[:, 1] + x[:, 2:] * inverse[:, 2]


@dataclass(frozen=True)
class Compensation:
    """A unit's error model in SI (module docstring); what is not observable is zero.

    Attributes:
        gyro_bias_radps: (3,) b [rad/s].
        gyro_matrix: (3, 3) B (scale-factor errors on the diagonal, cross-couplings off it).
        accel_bias_mps2: (3,) a [m/s^2].
        accel_matrix: (3, 3) A.
        accel_quadratic_s2pm: (3,) k [1/(m/s^2)], i.e. [s^2/m]; zero for a model without it.
    """

    gyro_bias_radps: np.ndarray
    gyro_matrix: np.ndarray
    accel_bias_mps2: np.ndarray
    accel_matrix: np.ndarray
    accel_quadratic_s2pm: np.ndarray

    @classmethod
    def of_record_units(cls, gyro_bias_dph: np.ndarray, gyro_matrix_ppm: np.ndarray,
                        accel_bias_ug: np.ndarray, accel_matrix_ppm: np.ndarray,
                        accel_quadratic_ugpg2: np.ndarray | None = None) -> Compensation:
        """The compensation of a model in the record's units: biases [deg/h], [micro-g],
        matrices (3, 3) [ppm], the quadratic term [micro-g/g^2] (None: none); NaN (not
        observable) is zero."""
        k = np.zeros(3) if accel_quadratic_ugpg2 is None else _zeroed(accel_quadratic_ugpg2)
        return cls(_zeroed(gyro_bias_dph) / DPH_PER_RADPS,
                   _zeroed(gyro_matrix_ppm).reshape(3, 3) * RATIO_PER_PPM,
                   _zeroed(accel_bias_ug) * MPS2_PER_UG,
                   _zeroed(accel_matrix_ppm).reshape(3, 3) * RATIO_PER_PPM,
                   k / UGPG2_PER_S2PM)

    @property
    def has_quadratic(self) -> bool:
        """Whether the accelerometers' quadratic term is not zero."""
        return bool(np.any(self.accel_quadratic_s2pm != 0.0))

    def rates(self, measured_radps: np.ndarray) -> np.ndarray:
        """(N, 3) measured body rates [rad/s] with the gyro model removed."""
        x = np.asarray(measured_radps, dtype=float) - self.gyro_bias_radps
        return _apply_inverse(self.gyro_matrix, x)

    def forces(self, measured_mps2: np.ndarray) -> np.ndarray:
        """(N, 3) measured body specific forces [m/s^2] with the whole accelerometer model
        removed, the quadratic term included (module docstring)."""
        f1 = _apply_inverse(self.accel_matrix,
                            np.asarray(measured_mps2, dtype=float) - self.accel_bias_mps2)
        if not self.has_quadratic:
            return f1
        return f1 - _apply_inverse(self.accel_matrix, self.accel_quadratic_s2pm * f1**2)


__all__ = ["Compensation"]
