"""PSINS's 19-position record through the multi-position process with ``--verify`` and
``--passport-out``: the whole compensation, the accelerometers' quadratic term included.

Real files: PSINS's ``imusysclbt.bin`` ingested through its format file, once as the record
fitted and once, from a copy of the file, as the record ``--verify`` scores (PSINS's only
record with a quadratic term; noise-free, so what is left after the compensation is the
model's form and float32 storage, not noise). The processed archive is read back with the
mcap library, the passport with tomllib, the verification record's samples with numpy (the
reader PSINS's README gives).
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import tomllib

import numpy as np
import pytest
from mcap.reader import make_reader

from benchmarks.multiposition_peers import (
    PSINS_FORMAT,
    PSINS_G0_MPS2,
    PSINS_LAT_DEG,
    PSINS_RECORD,
)
from pipeline.core.session import Session
from pipeline.core.site import Site
from pipeline.core.units import MPS2_PER_UG, STANDARD_GRAVITY_MPS2, UGPG2_PER_S2PM
from pipeline.core.vocabulary import ERROR_MODEL_RECORD
from pipeline.ingest.rosbag import SourceOptions
from pipeline.ingest.stage import ingest
from pipeline.nav.earth import gravity_mps2
from pipeline.nav.multiposition import verify_error_model
from pipeline.process.error_model import process_error_model
from pipeline.process.stage import ProcessOptions

#: PSINS's true quadratic term, -Ka2 = -10, -20, -30 PSINS micro-g/g^2 (its micro-g is 1e-6 of
#: its g0), in the record's unit (standard gravity): sample_logs/psins-sysclbt/README.md.
K_TRUE_UGPG2 = -np.array([10.0, 20.0, 30.0]) * STANDARD_GRAVITY_MPS2 / PSINS_G0_MPS2
#: What the whole compensation leaves of a position's mean force on this record: float32's
#: rounding of a 10 ms dv (0.04 micro-g) and PSINS's 1 ms time offset (0.06 micro-g).
FORCE_AFTER_UG = 0.1
PERIOD_S = 0.01


@pytest.fixture(scope="module")
def psins(tmp_path_factory):
    """(processed archive, passport, model) of PSINS's record processed with --verify on
    the copy."""
    work = tmp_path_factory.mktemp("psins")
    other = work / "other.bin"
    shutil.copyfile(PSINS_RECORD, other)
    session = Session(latitude_deg=PSINS_LAT_DEG)
    for dump, archive in ((PSINS_RECORD, work / "clbt.mcap"), (other, work / "other.mcap")):
        ingest(dump, archive, session=session, source=SourceOptions(format_spec=PSINS_FORMAT))
    opts = ProcessOptions(verify=work / "other.mcap", passport_out=work / "clbt.passport.toml")
    result = process_error_model(work / "clbt.mcap", work / "clbt.processed.mcap", opts)
    return result.output, work / "clbt.passport.toml", result.model


def test_the_passport_carries_psins_quadratic_term(psins):
    """The passport (a blank one before) holds the fit's quadratic term, the truth within 1 %
    (the fit's own test's tolerance, tests/ingest/test_ingest_bare_rows.py)."""
    _, passport, model = psins
    k = tomllib.loads(passport.read_text(encoding="utf-8"))["accelerometer"]["quadratic_ugpg2"]
    np.testing.assert_allclose(k, model.accel_quadratic_ugpg2, rtol=1e-14)
    np.testing.assert_allclose(k, K_TRUE_UGPG2, rtol=0.01)


def test_verify_applies_the_quadratic_term_by_the_amount_it_predicts(psins):
    """--verify's force residual with the whole compensation is what float32 leaves; the same
    model without its quadratic term, scored on the same record, leaves the term itself: each
    position's (I + A)^-1 k f_e^2, f_e = C_p^T (0, 0, g) at the record's fitted attitudes, with
    PSINS's true k. The RMS over positions and axes agrees to 1 % (the fitted k's distance to
    the truth) plus what the compensation leaves."""
    processed, _, model = psins
    with open(processed, "rb") as fh:
        record = {m.name: dict(m.metadata) for m in make_reader(fh).iter_metadata()}[
            ERROR_MODEL_RECORD]
    assert record["verify_record"] == "other.mcap"
    force_with = float(record["verify_force_rms_after_ug"])
    assert force_with < FORCE_AFTER_UG
    assert float(record["verify_force_rms_before_ug"]) > 50.0  # the 24 and k uncompensated

    rows = np.fromfile(PSINS_RECORD, "<f4").reshape(-1, 7).astype(float)
    without = dataclasses.replace(model, accel_quadratic_ugpg2=np.full(3, np.nan),
                                  accel_quadratic_observable=np.zeros(3, bool))
    check = verify_error_model(rows[:, 0:3], rows[:, 3:6], PERIOD_S,
                               Site(latitude_deg=PSINS_LAT_DEG), without)
    _, force_without, _, _ = check.rms()
    g_n = np.array([0.0, 0.0, gravity_mps2(math.radians(PSINS_LAT_DEG), 0.0)])
    f_e = np.einsum("pji,j->pi", check.own.attitudes_c_b_n, g_n)
    accel = np.eye(3) + model.compensation().accel_matrix
    k_s2pm = K_TRUE_UGPG2 / UGPG2_PER_S2PM
    term_ug = np.linalg.solve(accel, (k_s2pm * f_e**2).T).T / MPS2_PER_UG
    predicted_ug = float(np.sqrt(np.mean(term_ug**2)))
    assert predicted_ug > 10.0  # 10-30 micro-g along each position's vertical axis
    assert abs(force_without - predicted_ug) < 0.01 * predicted_ug + FORCE_AFTER_UG
    assert force_without - force_with > 100.0 * FORCE_AFTER_UG
