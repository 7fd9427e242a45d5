"""A multi-position record through `pipeline run`: recognised, fitted, the `error_model` record.

Real files: the simulator writes the dump and its session, `run` ingests and processes it, the
record is read back with the archive's own reader. A static record keeps today's path.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.archive.metadata.error_model import (
    ErrorModelRecord,
    coefficient_keys,
    noise_keys,
)
from pipeline.archive.reader import ArchiveReader
from pipeline.core.errors import PipelineError
from pipeline.core.session import Session, procedure_kind
from pipeline.core.vocabulary import ERROR_MODEL_RECORD, GYRO_BIAS_RECORD_PREFIX
from pipeline.nav.multiposition import to_accel_gauge
from pipeline.process.error_model import record_kind
from pipeline.process.passes import ArchiveRecord
from pipeline.process.stage import ProcessOptions, process
from pipeline.run import RunOptions, run
from pipeline.sim.config import PRESETS
from pipeline.sim.stage import simulate_to_file

MISALIGN = ((0.0, 2e-4, -1e-4), (3e-4, 0.0, 1.5e-4), (-2e-4, 1e-4, 0.0))


def _simulate(tmp_path: Path, **kw) -> Path:
    cfg = dataclasses.replace(PRESETS["default"], **kw)
    out = tmp_path / "unit.bin"
    simulate_to_file(cfg, out)
    return out


def test_multiposition_record_runs_with_only_the_site_and_writes_error_model(tmp_path):
    """`run` with no option recognises the sequence and writes the record with exactly the
    issue's keys; every estimated coefficient is within 4 sigma of the truth (carried into
    the accelerometer-triad gauge), the gauge and the 18 positions are listed."""
    dump = _simulate(tmp_path, procedure="multiposition", duration_s=300.0, seed=7,
                     gyro_scale_ppm=(300.0, -200.0, 500.0), gyro_misalign_rad=MISALIGN,
                     accel_scale_ppm=(100.0, -150.0, 200.0), accel_misalign_rad=MISALIGN)
    result = run(dump, tmp_path / "out", RunOptions())
    meta = ArchiveReader(result.paths.processed).metadata()
    record = meta[ERROR_MODEL_RECORD]
    for key in coefficient_keys():
        assert {key, f"{key}_sigma", f"{key}_observable"} <= set(record)
    assert len(coefficient_keys()) == 24
    model = ErrorModelRecord.from_record(record, str(result.paths.processed))
    assert len(model.static_s) == 18 and len(model.rotations_s) == 17
    assert "A_xy = A_xz = A_yz = 0" in record["gauge"]
    truth = json.loads(dump.with_name("unit.bin.truth.json").read_text())["error_model"]
    b = np.array([[truth[f"gyro_matrix_{i}{j}_ppm"] for j in "xyz"] for i in "xyz"]) * 1e-6
    a = np.array([[truth[f"accel_matrix_{i}{j}_ppm"] for j in "xyz"] for i in "xyz"]) * 1e-6
    b_g, a_g = to_accel_gauge(b, a)
    for i, row in enumerate("xyz"):
        for j, col in enumerate("xyz"):
            truth[f"gyro_matrix_{row}{col}_ppm"] = b_g[i, j] * 1e6
            truth[f"accel_matrix_{row}{col}_ppm"] = a_g[i, j] * 1e6
    for key in coefficient_keys():
        value, sigma, observable = model.value(key)
        assert observable, key
        if sigma == 0.0:  # fixed by the gauge
            assert value == 0.0 and key in ("accel_matrix_xy_ppm", "accel_matrix_xz_ppm",
                                            "accel_matrix_yz_ppm")
            continue
        assert abs(value - truth[key]) < 4.0 * sigma, key
    # the noise the 1 sigma counts is stated: the white levels are the simulator's ARW 0.01
    # deg/sqrt(h) and VRW 0.03 m/s/sqrt(h) (from ~25,000 still samples an axis the scatter's
    # level is known to ~0.5 %; 5 % leaves room for the rotations' edges), the coloured terms
    # the record's own (REML; zero or a small chance term on this white record), never
    # negative; the reader gives back what was written
    levels = dict(zip(noise_keys(), model.noise_levels, strict=True))
    for axis in "xyz":
        assert levels[f"noise_gyro_arw_{axis}_dpsh"] == pytest.approx(0.01, rel=0.05)
        assert levels[f"noise_accel_vrw_{axis}_mpsph"] == pytest.approx(0.03, rel=0.05)
    assert all(np.isfinite(v) and v >= 0.0 for v in model.noise_levels)
    assert all(float(record[k]) == levels[k] for k in noise_keys())
    # the simulator's session gave the turntable's commanded rotations; the rotations found
    # are those (each axis, the angle within tolerance), and the record says which
    commanded = [s for s in json.loads(dump.with_name("unit.bin.truth.json").read_text())[
        "sequence"] if s["kind"] == "rotation"]
    assert record["commanded_rotations"] == ", ".join(
        f"{s['axis']}{s['angle_deg']:+g}" for s in commanded)
    assert any("are the session's commanded ones" in n for n in result.processed.notes)
    # the passport (blank before) now holds the model: the gyro scale factors
    from pipeline.process.passport import load_passport

    passport = load_passport(result.paths.passport)
    for i, axis in enumerate("xyz"):
        value, sigma, _ = model.value(f"gyro_matrix_{axis}{axis}_ppm")
        assert passport["gyro"]["scale_factor_ppm"][i] == pytest.approx(value, abs=1e-9)
    # the fleet row carries the 24 coefficients and their 1 sigma, the method columns empty
    from pipeline.fleet.table import column_unit, result_row, rows_to_frame

    row = result_row(dump, None, result)
    assert row["gyro_matrix_xx_ppm"] == model.value("gyro_matrix_xx_ppm")[0]
    assert row["accel_bias_z_ug_sigma"] == model.value("accel_bias_z_ug")[1]
    assert row["traditional_x_dph"] is None and row["status"] == "ok"
    table = rows_to_frame([row])
    assert table["gyro_bias_y_dph"][0] == model.value("gyro_bias_y_dph")[0]
    assert column_unit("gyro_matrix_xy_ppm_sigma") == "ppm"
    # ... and the accelerometers' quadratic term beside them (issue 31: the fit's nuisance)
    k, k_sigma, k_observable = model.value("accel_quadratic_z_ugpg2")
    assert row["accel_quadratic_z_ugpg2"] == (k if k_observable else None)
    assert row["accel_quadratic_z_ugpg2_sigma"] == (k_sigma if k_observable else None)
    assert column_unit("accel_quadratic_x_ugpg2") == "micro-g/g^2"


def test_session_procedure_kind_and_test_procedure_id():
    """A session `procedure` that names a kind sets it (the option wins); any other value is
    the test procedure id of the certificate and leaves the kind to recognition."""
    assert procedure_kind(None, Session(procedure="TP-17")) == "auto"
    assert procedure_kind("auto", Session(procedure="multiposition")) == "multiposition"
    assert procedure_kind("static", Session(procedure="multiposition")) == "static"
    assert procedure_kind(None, Session()) == "auto"


def test_a_rotation_other_than_commanded_stops_the_run_naming_it(tmp_path):
    """The session commands Y+90 where the record's third rotation is about X: the run stops
    with one line naming the key, the rotation and both angles, and leaves no output."""
    dump = _simulate(tmp_path, procedure="multiposition", duration_s=300.0, seed=5)
    session = dump.with_name("unit.bin.session.toml")
    text = session.read_text()
    assert 'commanded_rotations = "X+90, X+90, X+90,' in text
    session.write_text(text.replace('"X+90, X+90, X+90,', '"X+90, X+90, Y+90,'))
    with pytest.raises(PipelineError) as err:
        run(dump, tmp_path / "out", RunOptions())
    assert "session commanded_rotations: rotation 3 turned" in str(err.value)
    assert "about X; commanded Y+90" in str(err.value)
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_static_record_keeps_todays_path(tmp_path):
    """A static record is recognised as static, and `run` (kind auto) gives the same gyro-bias
    records, number for number, as the static process stage called directly."""
    dump = _simulate(tmp_path, duration_s=200.0, seed=3)
    result = run(dump, tmp_path / "out", RunOptions())
    archive = result.paths.archive
    assert record_kind(ArchiveRecord(archive), ProcessOptions()) == "static"
    direct = process(archive, tmp_path / "direct.mcap", ProcessOptions(procedure="static"))
    ours = ArchiveReader(result.paths.processed).metadata()
    theirs = ArchiveReader(direct.output).metadata()
    names = [n for n in theirs if n.startswith(GYRO_BIAS_RECORD_PREFIX)]
    assert len(names) == 3
    for name in names:
        assert ours[name] == theirs[name]
    assert ERROR_MODEL_RECORD not in ours


@pytest.mark.parametrize("kind", ["multiposition"])
def test_asking_multiposition_of_a_static_record_says_why(tmp_path, kind):
    """--procedure multiposition on a static record: a one-line error naming what is missing."""
    from pipeline.core.errors import PipelineError

    dump = _simulate(tmp_path, duration_s=130.0, seed=3)
    opts = RunOptions(process_options=ProcessOptions(procedure=kind))
    with pytest.raises(PipelineError, match="1 static position\\(s\\) found; expected at least 3"):
        run(dump, tmp_path / "out", opts)


def test_passport_folds_the_whole_model_exactly_and_keeps_comments(tmp_path):
    """Compensating raw rates with the old passport and then with the fitted model equals
    compensating them once with the new passport (to rounding, 1e-15), for gyros and
    accelerometers; an operator's comment and unknown keys survive; a coefficient that is not
    observable leaves its old value."""
    from pipeline.nav.multiposition import GAUGE, ErrorModel
    from pipeline.nav.sequence_detect import Sequence
    from pipeline.process.passport import dumps_passport, fold_error_model, load_passport

    old = tmp_path / "old.toml"
    old.write_text(
        "[unit]\nserial = \"7\"  # stamped on the case\nlocation = \"shelf 3\"\n\n"
        "[gyro]\nbias_dph = [1.0, -2.0, 0.5]\nscale_factor_ppm = [100.0, 0.0, -50.0]\n"
        "misalignment_rad = [[0.0, 1e-4, 0.0], [0.0, 0.0, -2e-4], [3e-4, 0.0, 0.0]]\n\n"
        "[accelerometer]\nbias_ug = [10.0, 0.0, -20.0]\nscale_factor_ppm = [0.0, 30.0, 0.0]\n"
        "misalignment_rad = [[0.0, 0.0, 0.0], [1e-4, 0.0, 0.0], [0.0, 0.0, 0.0]]\n",
        encoding="utf-8")
    gm = np.array([[200.0, 50.0, np.nan], [-30.0, -100.0, 10.0], [20.0, 40.0, 300.0]])
    am = np.array([[80.0, 0.0, 0.0], [60.0, -40.0, 0.0], [-20.0, 10.0, 150.0]])
    nan3 = np.full(3, np.nan)
    model = ErrorModel(
        gyro_bias_dph=np.array([0.3, -0.1, 0.2]), gyro_matrix_ppm=gm,
        accel_bias_ug=np.array([40.0, -25.0, 60.0]), accel_matrix_ppm=am,
        gyro_bias_sigma_dph=nan3, gyro_matrix_sigma_ppm=gm * 0, accel_bias_sigma_ug=nan3,
        accel_matrix_sigma_ppm=am * 0, gyro_bias_observable=np.ones(3, bool),
        gyro_matrix_observable=np.isfinite(gm), accel_bias_observable=np.ones(3, bool),
        accel_matrix_observable=np.ones((3, 3), bool), gauge=GAUGE,
        sequence=Sequence((), (), (), (), 1.0), attitudes_c_b_n=np.zeros((0, 3, 3)),
        residual_before=np.zeros((0, 6)), residual_after=np.zeros((0, 6)), chi2_per_dof=1.0,
        passes=1, arw_radps_sqrts=nan3, vrw_mps_sqrts=nan3)
    new = fold_error_model(load_passport(old), model, not_observable=["gyro_matrix_xz_ppm"])
    text = dumps_passport(new)
    assert "# stamped on the case" in text and 'location = "shelf 3"' in text
    again = load_passport(_write(tmp_path / "new.toml", text))

    def compensate_with(table, bias_key, unit, x):
        scale = np.diag(np.asarray(table["scale_factor_ppm"], float) * 1e-6)
        m = np.eye(3) + scale + np.asarray(table["misalignment_rad"], float)
        return np.linalg.solve(m, x - np.asarray(table[bias_key], float) / unit)

    raw = np.array([3e-4, -1e-4, 5e-4])
    dph, ug = 180.0 / np.pi * 3600.0, 1e6 / 9.80665
    c = model.compensation()
    b, bm, a, amat = c.gyro_bias_radps, c.gyro_matrix, c.accel_bias_mps2, c.accel_matrix
    for section, key, unit, x, bias, matrix in (
            ("gyro", "bias_dph", dph, raw, b, bm),
            ("accelerometer", "bias_ug", ug, raw * 3e4, a, amat)):
        step = compensate_with(load_passport(old)[section], key, unit, x)
        twice = np.linalg.solve(np.eye(3) + matrix, step - bias)
        once = compensate_with(again[section], key, unit, x)
        assert np.allclose(once, twice, rtol=1e-12, atol=0.0)
    assert list(again["calibration"]["not_observable"]) == ["gyro_matrix_xz_ppm"]


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path
