"""The passport: TOML round trip, bias folding (old + estimate), other fields kept."""

from __future__ import annotations

import datetime as dt
import re
import tomllib

import numpy as np
import pytest

from pipeline.core.errors import PipelineError
from pipeline.process.passport import blank_passport, dumps_passport, fold_gyro_bias, load_passport


def test_fold_adds_estimate_and_keeps_every_other_field(tmp_path):
    passport = blank_passport("0173", "BINS-TEK")
    passport["gyro"]["bias_dph"] = [1.5, -0.25, 3.0]
    passport["gyro"]["scale_factor_ppm"] = [12.0, -7.5, 3.25]
    passport["accelerometer"]["bias_ug"] = [110.0, -40.0, 5.0]
    passport["vendor"] = {"note": 'line "quoted" \\ back', "nested": {"k": [1, 2, 3]}}
    path = tmp_path / "in.toml"
    path.write_text(dumps_passport(passport), encoding="utf-8")

    loaded = load_passport(path)
    assert loaded == passport
    new = fold_gyro_bias(
        loaded, np.array([0.1, -0.2, 0.3]), method="controlled", date=dt.date(2026, 12, 14),
        sigma_dph=np.array([0.01, 0.02, 0.03]),
    )
    assert new["calibration"]["gyro_bias_estimate_dph"] == [0.1, -0.2, 0.3]
    assert new["calibration"]["gyro_bias_sigma_dph"] == [0.01, 0.02, 0.03]
    # The dump is compensated by the old passport: the new bias is the old plus the estimate.
    np.testing.assert_allclose(new["gyro"]["bias_dph"], [1.6, -0.45, 3.3], rtol=0, atol=1e-12)
    assert new["calibration"]["previous_gyro_bias_dph"] == [1.5, -0.25, 3.0]
    assert new["calibration"]["method"] == "controlled"
    assert new["calibration"]["date"] == "2026-12-14"
    for section in ("unit", "accelerometer", "vendor"):
        assert new[section] == passport[section]
    assert new["gyro"]["scale_factor_ppm"] == passport["gyro"]["scale_factor_ppm"]
    assert tomllib.loads(dumps_passport(new)) == new
    # The input passport object is not modified.
    assert loaded["gyro"]["bias_dph"] == [1.5, -0.25, 3.0]


@pytest.mark.parametrize(
    "text, expected",
    [
        ("not toml [", "not a valid TOML passport"),
        ("[unit]\nserial = '1'\n", "lacks [gyro] bias_dph"),
        ("[gyro]\nbias_dph = [1, 2]\n", "expected three numbers"),
        ("[gyro]\nbias_dph = ['a', 2, 3]\n", "expected three numbers"),
    ],
)
def test_bad_passport_is_a_clear_error(tmp_path, text, expected):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(PipelineError, match=re.escape(expected)):
        load_passport(path)


OPERATOR_PASSPORT = """\
# Passport of FOG unit 0173. Kept with the unit; edited by hand at the test stand.
# Body axes X right, Y forward, Z up.

[unit]
serial = "0173"   # engraved on the case
model = "BINS-TEK"

[gyro]
# deg/h, as the unit applies them
bias_dph = [1.5, -0.25, 3.0]  # set 2025-03 on stand 2
scale_factor_ppm = [12.0, -7.5, 3.25]
misalignment_rad = [
    [0.0, 1.0e-5, -2.0e-5],  # X row
    [3.0e-6, 0.0, 0.0],
    [0.0, 0.0, 0.0],
]

[accelerometer]
bias_ug = [110.0, -40.0, 5.0]
scale_factor_ppm = [0.0, 0.0, 0.0]
misalignment_rad = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]

[vendor]  # the manufacturer's own fields, not read by the pipeline
lot = "A-113"
"""


def _comments(text: str) -> list[str]:
    return [line[line.index("#"):] for line in text.splitlines() if "#" in line]


def _fold(path):
    return fold_gyro_bias(
        load_passport(path), np.array([0.1, -0.2, 0.3]), method="controlled",
        sigma_dph=np.array([0.01, 0.02, 0.03]), date=dt.date(2026, 12, 14),
        source_sha256="ab" * 32, record="unit-0173.bin",
    )


def test_an_operators_comments_and_layout_are_kept(tmp_path):
    path = tmp_path / "0173.toml"
    path.write_text(OPERATOR_PASSPORT, encoding="utf-8")
    text = dumps_passport(_fold(path))
    # every comment, in its order (the one after bias_dph stays beside the new value)
    assert _comments(text) == _comments(OPERATOR_PASSPORT)
    assert "bias_dph = [1.6, -0.45, 3.3]  # set 2025-03 on stand 2" in text
    # what the pipeline does not change is byte for byte the operator's text, up to the one
    # line it changes; its own [calibration] table comes after
    head, _, tail = OPERATOR_PASSPORT.partition("bias_dph = [1.5, -0.25, 3.0]")
    assert text.startswith(head) and tail in text
    assert text.index("[calibration]") > text.index("[vendor]")


def test_the_written_passport_reads_back_with_the_same_numbers(tmp_path):
    path = tmp_path / "0173.toml"
    path.write_text(OPERATOR_PASSPORT, encoding="utf-8")
    new = _fold(path)
    back = tomllib.loads(dumps_passport(new))
    before = tomllib.loads(OPERATOR_PASSPORT)
    # floats are written as their shortest repr: they read back bit for bit
    assert back["gyro"]["bias_dph"] == [1.5 + 0.1, -0.25 - 0.2, 3.0 + 0.3]
    assert back["calibration"]["previous_gyro_bias_dph"] == before["gyro"]["bias_dph"]
    assert back["calibration"]["gyro_bias_estimate_dph"] == [0.1, -0.2, 0.3]
    assert back["calibration"]["gyro_bias_sigma_dph"] == [0.01, 0.02, 0.03]
    assert back["gyro"]["misalignment_rad"] == before["gyro"]["misalignment_rad"]
    for section in ("unit", "accelerometer", "vendor"):
        assert back[section] == before[section]
    assert back == new  # the document and what tomllib reads from its text agree


def test_passport_bytes_are_the_same_on_every_rerun(tmp_path):
    path = tmp_path / "0173.toml"
    path.write_text(OPERATOR_PASSPORT, encoding="utf-8")
    first = dumps_passport(_fold(path))
    assert dumps_passport(_fold(path)) == first
    # and a written passport read back and written again is unchanged
    again = tmp_path / "again.toml"
    again.write_text(first, encoding="utf-8")
    assert dumps_passport(load_passport(again)) == first
    blank = dumps_passport(blank_passport("0173", "BINS-TEK"))
    assert dumps_passport(blank_passport("0173", "BINS-TEK")) == blank


def test_blank_passport_vectors_read_as_rows():
    text = dumps_passport(blank_passport("0173", "BINS-TEK"))
    assert "bias_dph = [0.0, 0.0, 0.0]\n" in text
    assert "misalignment_rad = [\n    [0.0, 0.0, 0.0],\n    [0.0, 0.0, 0.0],\n" in text


# --- the whole error model's quadratic term (issue 31) -----------------------------------------

G0 = 9.80665
UG = 1e-6 * G0  # one micro-g [m/s^2]
#: The accelerometers' quadratic term of a model, micro-g/g^2 (PSINS's record has -10, -20, -30).
K_UGPG2 = np.array([-10.0, -20.0, 30.0])
PLAIN_ACCELEROMETER = {"bias_ug", "scale_factor_ppm", "misalignment_rad"}


def _error_model(k_ugpg2: np.ndarray | None):
    """A fitted model (the 24 and, when given, the quadratic term) as the fit returns it."""
    from pipeline.nav.multiposition import GAUGE, ErrorModel
    from pipeline.nav.sequence_detect import Sequence

    am = np.array([[80.0, 0.0, 0.0], [60.0, -40.0, 0.0], [-20.0, 10.0, 150.0]])
    nan3, ones3 = np.full(3, np.nan), np.ones(3, bool)
    quadratic = {} if k_ugpg2 is None else {
        "accel_quadratic_ugpg2": np.asarray(k_ugpg2, float),
        "accel_quadratic_sigma_ugpg2": np.full(3, 0.1), "accel_quadratic_observable": ones3}
    return ErrorModel(
        gyro_bias_dph=np.array([0.3, -0.1, 0.2]), gyro_matrix_ppm=np.full((3, 3), 20.0),
        accel_bias_ug=np.array([40.0, -25.0, 60.0]), accel_matrix_ppm=am,
        gyro_bias_sigma_dph=nan3, gyro_matrix_sigma_ppm=np.ones((3, 3)),
        accel_bias_sigma_ug=nan3, accel_matrix_sigma_ppm=np.ones((3, 3)),
        gyro_bias_observable=ones3, gyro_matrix_observable=np.ones((3, 3), bool),
        accel_bias_observable=ones3, accel_matrix_observable=np.ones((3, 3), bool),
        gauge=GAUGE, sequence=Sequence((), (), (), (), 1.0),
        attitudes_c_b_n=np.zeros((0, 3, 3)), residual_before=np.zeros((0, 6)),
        residual_after=np.zeros((0, 6)), chi2_per_dof=1.0, passes=1, arw_radps_sqrts=nan3,
        vrw_mps_sqrts=nan3, **quadratic)


def _fold_model(path, k_ugpg2):
    from pipeline.process.passport import fold_error_model

    return dumps_passport(fold_error_model(load_passport(path), _error_model(k_ugpg2),
                                           date=dt.date(2026, 12, 22)))


def test_the_quadratic_term_round_trips_with_its_unit_and_the_comments(tmp_path):
    """A model with the quadratic term writes ``[accelerometer] quadratic_ugpg2`` (the record's
    ``accel_quadratic_<i>_ugpg2``) with its unit in the comment; tomllib reads back the
    model's k (through SI and back: 1e-15), the comments are those of the same fold without
    the term (a rewritten matrix loses the comments inside it, as before) and the new one,
    once; a second fold adds its k to the first (k_new = k0 + k) and keeps the comment beside
    the new value."""
    path = tmp_path / "0173.toml"
    path.write_text(OPERATOR_PASSPORT, encoding="utf-8")
    text = _fold_model(path, K_UGPG2)
    back = tomllib.loads(text)
    np.testing.assert_allclose(back["accelerometer"]["quadratic_ugpg2"], K_UGPG2, rtol=1e-15)
    assert set(back["accelerometer"]) == PLAIN_ACCELEROMETER | {"quadratic_ugpg2"}
    line = next(x for x in text.splitlines() if x.startswith("quadratic_ugpg2"))
    assert line.endswith("  # micro-g/g^2 (standard gravity): df_i = k_i f_i^2")
    without = _comments(_fold_model(path, None))
    assert "# engraved on the case" in without
    assert _comments(text) == without[:-1] + [line[line.index("#"):], without[-1]]
    again = tmp_path / "again.toml"
    again.write_text(text, encoding="utf-8")
    twice = _fold_model(again, np.array([1.0, 2.0, -3.0]))
    np.testing.assert_allclose(tomllib.loads(twice)["accelerometer"]["quadratic_ugpg2"],
                               K_UGPG2 + [1.0, 2.0, -3.0], rtol=1e-14)
    assert _comments(twice) == _comments(text)


def test_a_passport_without_the_term_stays_without_it(tmp_path):
    """No quadratic term in the model: no key, the accelerometer table of before; an old
    passport's term is kept bit for bit by such a fold and by a static record's gyro-bias
    fold."""
    path = tmp_path / "0173.toml"
    path.write_text(OPERATOR_PASSPORT, encoding="utf-8")
    text = _fold_model(path, None)
    assert "quadratic" not in text
    assert set(tomllib.loads(text)["accelerometer"]) == PLAIN_ACCELEROMETER
    with_term = tmp_path / "with.toml"
    with_term.write_text(OPERATOR_PASSPORT.replace(
        "bias_ug = [110.0, -40.0, 5.0]\n",
        "bias_ug = [110.0, -40.0, 5.0]\nquadratic_ugpg2 = [12.5, -0.1, 7.0]  # bench 2\n"),
        encoding="utf-8")
    for folded in (_fold_model(with_term, None), dumps_passport(_fold(with_term))):
        assert "quadratic_ugpg2 = [12.5, -0.1, 7.0]  # bench 2\n" in folded
        assert tomllib.loads(folded)["accelerometer"]["quadratic_ugpg2"] == [12.5, -0.1, 7.0]


def _passport_forces(table, raw_mps2: np.ndarray) -> np.ndarray:
    """Specific force [m/s^2] as a unit compensates ``raw_mps2`` with a passport's
    [accelerometer] ``table`` (tomllib's dict): the model's inverse, quadratic term included."""
    from pipeline.nav.compensation import Compensation

    m = np.diag(table["scale_factor_ppm"]) * 1e-6 + np.asarray(table["misalignment_rad"])
    return Compensation(np.zeros(3), np.zeros((3, 3)), np.asarray(table["bias_ug"]) * UG, m,
                        np.asarray(table.get("quadratic_ugpg2", [0.0] * 3)) * UG / G0**2
                        ).forces(raw_mps2)


def test_the_folded_passport_compensates_as_the_old_one_and_the_model(tmp_path):
    """Raw forces at 1 g in 24 attitudes compensated by the old passport (with its own k0) and
    then by the model equal those compensated once by the folded passport, to the products of
    two small terms the fold leaves out (A0 k f^2, 2 k0 f (A f + a)); with the quadratic term
    left out of the fold they would miss by k f^2, up to 30 micro-g."""
    from pipeline.nav.rotations import dcm_from_rotvec

    path = tmp_path / "old.toml"
    path.write_text(OPERATOR_PASSPORT.replace(
        "scale_factor_ppm = [0.0, 0.0, 0.0]\nmisalignment_rad = [[0.0, 0.0, 0.0], [0.0, 0.0, "
        "0.0], [0.0, 0.0, 0.0]]",
        "scale_factor_ppm = [300.0, -200.0, 100.0]\nmisalignment_rad = [[0.0, 1e-4, 0.0], "
        "[-2e-4, 0.0, 0.0], [0.0, 3e-4, 0.0]]\nquadratic_ugpg2 = [5.0, -8.0, 12.0]"),
        encoding="utf-8")
    old = tomllib.loads(path.read_text(encoding="utf-8"))["accelerometer"]
    new = tomllib.loads(_fold_model(path, K_UGPG2))["accelerometer"]
    model = _error_model(K_UGPG2).compensation()
    turns = dcm_from_rotvec(np.random.default_rng(5).uniform(-np.pi, np.pi, (24, 3)))
    raw = np.einsum("nji,j->ni", turns, np.array([0.0, 0.0, G0]))
    twice = model.forces(_passport_forces(old, raw))
    once = _passport_forces(new, raw)
    miss_ug = np.abs(once - twice).max() / UG
    a0 = np.abs(np.diag(old["scale_factor_ppm"]) * 1e-6 + old["misalignment_rad"]).max()
    small = np.abs(model.accel_matrix).max() + np.abs(model.accel_bias_mps2).max() / G0
    bound_ug = 3.0 * (a0 * np.abs(K_UGPG2).max() + 2.0 * 12.0 * small)  # 3 axes each
    assert bound_ug < 0.1
    assert miss_ug < bound_ug
    unfolded = dict(new, quadratic_ugpg2=old["quadratic_ugpg2"])
    assert np.abs(_passport_forces(unfolded, raw) - twice).max() / UG > 10.0


def test_a_bad_quadratic_term_is_a_clear_error(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[gyro]\nbias_dph = [1, 2, 3]\n[accelerometer]\nquadratic_ugpg2 = [1, 2]\n",
                    encoding="utf-8")
    with pytest.raises(PipelineError, match=re.escape(
            "[accelerometer] quadratic_ugpg2: expected three numbers [x, y, z] in micro-g/g^2")):
        load_passport(path)
