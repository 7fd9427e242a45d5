"""The error model's compensation: the record units' one conversion to SI and the inverse.

Physical checks: 3600 deg/h is 1 deg/s, 1e6 micro-g is standard gravity, a quadratic term of
k micro-g/g^2 adds k micro-g at 1 g; the compensation undoes the model's forward form
(``f_meas = (I + A) f + a + k f^2``) to the error its docstring states, and the fit's model
and the ``error_model`` record (written and read back) give the same compensation.
"""

from __future__ import annotations

import numpy as np

from pipeline.archive.metadata.error_model import ErrorModelRecord
from pipeline.nav.compensation import Compensation
from pipeline.nav.multiposition import GAUGE, ErrorModel
from pipeline.nav.rotations import dcm_from_rotvec
from pipeline.nav.sequence_detect import Sequence

G0 = 9.80665
RNG = np.random.default_rng(31)
#: A plant's worst: matrix entries of 1e-3, biases of 1000 micro-g, k of 50 micro-g/g^2.
A = RNG.uniform(-1e-3, 1e-3, (3, 3))
B = RNG.uniform(-1e-3, 1e-3, (3, 3))
K_UGPG2 = np.array([50.0, -30.0, 40.0])


def test_record_units_become_si_with_what_is_not_observable_zero():
    c = Compensation.of_record_units(np.array([3600.0, np.nan, -7200.0]),
                                     np.full((3, 3), 1e6), np.array([1e6, 0.0, np.nan]),
                                     np.eye(3) * 1e3, np.array([100.0, np.nan, 0.0]))
    np.testing.assert_allclose(c.gyro_bias_radps, [np.pi / 180.0, 0.0, -np.pi / 90.0],
                               rtol=1e-15)
    np.testing.assert_allclose(c.gyro_matrix, np.ones((3, 3)), rtol=1e-15)
    np.testing.assert_allclose(c.accel_bias_mps2, [G0, 0.0, 0.0], rtol=1e-15)
    np.testing.assert_allclose(c.accel_matrix, np.eye(3) * 1e-3, rtol=1e-15)
    # k f^2 at f = g0 along x: 100 micro-g
    np.testing.assert_allclose(c.accel_quadratic_s2pm * G0**2, [100e-6 * G0, 0.0, 0.0],
                               rtol=1e-15)
    none = Compensation.of_record_units(np.zeros(3), np.zeros((3, 3)), np.zeros(3),
                                        np.zeros((3, 3)))
    assert not none.has_quadratic and c.has_quadratic


def _forces_at_1g(n: int = 24) -> np.ndarray:
    """(n, 3) true specific forces of a unit standing in n random attitudes [m/s^2]."""
    turns = dcm_from_rotvec(RNG.uniform(-np.pi, np.pi, (n, 3)))
    return np.einsum("nji,j->ni", turns, np.array([0.0, 0.0, G0]))


def test_forces_undo_the_whole_accelerometer_model():
    """What is left is (I + A)^-1 k (f1^2 - f^2), about 2 k^2 f^3: 0.005 micro-g for 50
    micro-g/g^2 at 1 g (the tolerance, 1.1 times that, covers the (I + A)^-1 of 1e-3); left out,
    the quadratic term would leave k f^2, up to 50 micro-g."""
    f = _forces_at_1g()
    a = np.array([1000.0, -800.0, 600.0]) * 1e-6 * G0
    c = Compensation.of_record_units(np.zeros(3), np.zeros((3, 3)), a / (1e-6 * G0), A * 1e6,
                                     K_UGPG2)
    k = c.accel_quadratic_s2pm
    measured = f @ (np.eye(3) + A).T + a + k * f**2
    error_ug = np.abs(c.forces(measured) - f) / (1e-6 * G0)
    bound_ug = 1.1 * 2.0 * np.max(np.abs(k)) ** 2 * G0**3 / (1e-6 * G0)
    assert bound_ug < 0.006
    assert error_ug.max() < bound_ug
    linear = np.linalg.solve(np.eye(3) + A, (measured - a).T).T
    assert (np.abs(linear - f) / (1e-6 * G0)).max() > 20.0  # what the term removes


def test_rates_undo_the_gyro_model_exactly():
    w = RNG.uniform(-1.0, 1.0, (50, 3))
    b_dph = np.array([10.0, -5.0, 2.0])
    c = Compensation.of_record_units(b_dph, B * 1e6, np.zeros(3), np.zeros((3, 3)))
    measured = w @ (np.eye(3) + B).T + c.gyro_bias_radps
    np.testing.assert_allclose(c.rates(measured), w, rtol=0, atol=1e-15)


def _model(k_ugpg2: np.ndarray | None) -> ErrorModel:
    gm = B * 1e6
    gm[0, 2] = np.nan  # not observable
    am = np.tril(A) * 1e6
    nan3, ones3 = np.full(3, np.nan), np.ones(3, bool)
    quadratic = {} if k_ugpg2 is None else {
        "accel_quadratic_ugpg2": k_ugpg2, "accel_quadratic_sigma_ugpg2": np.ones(3),
        "accel_quadratic_observable": ones3}
    return ErrorModel(
        gyro_bias_dph=np.array([0.3, -0.1, 0.2]), gyro_matrix_ppm=gm,
        accel_bias_ug=np.array([40.0, -25.0, 60.0]), accel_matrix_ppm=am,
        gyro_bias_sigma_dph=ones3 * 0.01, gyro_matrix_sigma_ppm=np.ones((3, 3)),
        accel_bias_sigma_ug=ones3 * 1.0, accel_matrix_sigma_ppm=np.ones((3, 3)),
        gyro_bias_observable=ones3, gyro_matrix_observable=np.isfinite(gm),
        accel_bias_observable=ones3, accel_matrix_observable=np.ones((3, 3), bool),
        gauge=GAUGE, sequence=Sequence((), (), (), (), 1.0),
        attitudes_c_b_n=np.zeros((0, 3, 3)), residual_before=np.zeros((0, 6)),
        residual_after=np.zeros((0, 6)), chi2_per_dof=1.0, passes=1, arw_radps_sqrts=nan3,
        vrw_mps_sqrts=nan3, **quadratic)


def test_the_record_and_the_fit_compensate_alike():
    """The ``error_model`` record, written to its string map and read back, gives the fit's
    compensation bit for bit (floats are written as repr), the quadratic term included; a
    model without the term (not observable), and a record written before its keys, give
    k = 0 and the same 24."""
    names = ("gyro_bias_radps", "gyro_matrix", "accel_bias_mps2", "accel_matrix",
             "accel_quadratic_s2pm")
    for k in (K_UGPG2, None):
        model = _model(k)
        record = ErrorModelRecord.from_record(ErrorModelRecord.of_model(model).to_record())
        ours, fits = record.compensation(), model.compensation()
        for name in names:
            assert np.array_equal(getattr(ours, name), getattr(fits, name)), name
        assert ours.has_quadratic == (k is not None)
        assert ours.gyro_matrix[0, 2] == 0.0
    text = ErrorModelRecord.of_model(_model(K_UGPG2)).to_record()
    older = ErrorModelRecord.from_record(
        {key: v for key, v in text.items() if not key.startswith("accel_quadratic_")})
    assert older.nuisance_values == () and not older.compensation().has_quadratic
    for name in names[:4]:
        assert np.array_equal(getattr(older.compensation(), name),
                              getattr(_model(None).compensation(), name)), name
