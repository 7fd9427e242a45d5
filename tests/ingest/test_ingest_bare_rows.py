"""Bare arrays of rows through a format file (docs/formats.md §7): no sync, no counter, float
time (issues 30 and 31).

* PSINS's imusysclbt.bin through its format file gives the numpy reader's samples, value for
  value, with no finding, and the archive's ``source`` record says it had no sync;
* the multi-position fit on those samples recovers every one of PSINS's 24 stated true
  errors within the issue's tolerance, and its quadratic accelerometer term; the lever arms and
  the time offset act only where the fit does not read the accelerometers;
* rows of a simulated record with a float64 time column and faults injected: gaps, repeats
  (exact and with other content), rows out of order, a NaN time and a truncated last row are
  found from the time column, whatever the block sizes, and the samples are the simulator's;
* rows with neither counter nor time: time is the row's position / ``rate_hz``, and a missing
  row cannot be seen;
* rows with no counter and an integer clock that wraps: a gap across the wrap is found;
* the new keys' bad values: one line naming the file, the key and what was expected.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from support.bare_rows import rows_dtype, rows_toml

from benchmarks.multiposition_peers import (
    PSINS_FORMAT,
    PSINS_G0_MPS2,
    PSINS_LAT_DEG,
    PSINS_RECORD,
    psins_truth,
    read_psins_bin,
    tolerance,
)
from pipeline.core.errors import DumpFormatError
from pipeline.core.model import ImuRecord
from pipeline.core.site import Site
from pipeline.core.units import MPS2_PER_UG, STANDARD_GRAVITY_MPS2
from pipeline.core.vocabulary import SOURCE_RECORD
from pipeline.ingest.binary import decode_frames
from pipeline.ingest.formatspec import load_format_spec
from pipeline.ingest.rosbag import SourceOptions
from pipeline.ingest.stage import ingest
from pipeline.nav.multiposition import ErrorModel, calibrate_error_model
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record

#: Rows of 6 little-endian float32 (gyro rad, accel m/s) and a float64 time [s]: 32 bytes.
ROWS_F64_TOML = rows_toml("f64")
ROWS_DTYPE = rows_dtype("f64")
#: PSINS's lever-arm and timing error inside the static intervals the fit finds: the 1 ms
#: time offset times the Earth rate times g is 0.06 micro-g (and the lever arms' Earth-rate
#: term 3e-5 micro-g); 0.1 leaves room for the turns' smoothed tails, over a second away.
LEVER_IN_STATIC_UG = 0.1
#: ... and in the turns: 10 deg/s, 20 deg/s^2 over 1-6 cm and 1 ms of g x rate reach thousands.
LEVER_IN_TURNS_UG = 1000.0
#: What the compensation leaves of a position's mean force: float32's rounding of a 10 ms dv
#: (half a step, 0.04 micro-g, the same in every sample of a noise-free position) and the
#: time offset's 0.06 micro-g are below it; the unmodelled quadratic term left 10-30.
FORCE_AFTER_UG = 0.1
#: ... and of its mean rate: well under the issue's 0.005 deg/h.
RATE_AFTER_DPH = 0.002


def _spec(tmp_path: Path, text: str, name: str = "rows.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _rows(record: ImuRecord) -> np.ndarray:
    rows = np.zeros(len(record.time_s), ROWS_DTYPE)
    rows["gyro"] = record.dtheta_rad
    rows["accel"] = record.dv_mps
    rows["time"] = record.time_s
    return rows


@pytest.fixture(scope="module")
def simulated() -> ImuRecord:
    record, _ = simulate_record(SimConfig(duration_s=3.0, seed=7))
    return record


# --- PSINS's record ------------------------------------------------------------------------


def test_psins_record_decodes_as_the_numpy_reader() -> None:
    spec = load_format_spec(PSINS_FORMAT)
    assert spec.layout is not None and spec.layout.sync == b"" and spec.layout.counter is None
    out = decode_frames(PSINS_RECORD.read_bytes(), name=PSINS_RECORD.name, layout=spec.layout)
    ref = read_psins_bin(PSINS_RECORD)
    assert len(out.record) == 98_200 and out.diagnostics.faults == []
    np.testing.assert_array_equal(out.record.dtheta_rad, ref.dtheta_rad)
    np.testing.assert_array_equal(out.record.dv_mps, ref.dv_mps)
    np.testing.assert_array_equal(out.record.time_s, ref.time_s)
    np.testing.assert_array_equal(out.record.sequence, np.arange(98_200))
    # the 10 ms period from float32 stamps: each step is rounded to whole ns (0.5 ns, 5e-8 of
    # the period) and float32's 61 us steps late in the record average out; 1e-6 is far wider
    assert out.record.period_s == pytest.approx(0.01, rel=1e-6)


def test_psins_record_ingests_with_its_source_record(tmp_path: Path) -> None:
    out = tmp_path / "psins.mcap"
    ingest(PSINS_RECORD, out, source=SourceOptions(format_spec=PSINS_FORMAT))
    with open(out, "rb") as fh:
        reader = make_reader(fh)
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        n_imu = sum(1 for s, _, _ in reader.iter_messages(topics=["/imu/data"]))
    src = meta[SOURCE_RECORD]
    assert (src["format"], src["sync"], src["checksum"], src["frame_bytes"]) == (
        "binary-spec", "none", "none", "28")
    assert n_imu == 98_200


@pytest.fixture(scope="module")
def psins_fit() -> tuple[ImuRecord, ErrorModel]:
    """PSINS's record as the format file decodes it, and the multi-position fit on it."""
    spec = load_format_spec(PSINS_FORMAT)
    assert spec.layout is not None
    rec = decode_frames(PSINS_RECORD.read_bytes(), name="psins", layout=spec.layout).record
    return rec, calibrate_error_model(rec.dtheta_rad, rec.dv_mps, rec.period_s,
                                      Site(latitude_deg=PSINS_LAT_DEG))


def test_multiposition_fit_recovers_every_psins_coefficient(
        psins_fit: tuple[ImuRecord, ErrorModel]) -> None:
    """The fit on the samples the format file decodes, against the README's true errors:
    all 24 coefficients within issue 31 §3's tolerance (1 % or 1 ppm, 1 arcsec, 0.005 deg/h,
    5 micro-g), and the accelerometers' quadratic term within 1 % of PSINS's ``Ka2``.

    ``Ka2`` = 10, 20, 30 PSINS micro-g/g^2 enters as ``-Ka2_i f_i^2`` (PSINS's micro-g is 1e-6
    of its g0, 9.7803267715 m/s^2): in the record's unit (standard gravity) k = -Ka2 x
    9.80665 / 9.7803267715. Left out of the model it lands in the biases (-Ka2 at 1 g) and,
    through the tilt it leaves in the positions with the axis horizontal, in the gyro matrix
    (9-28 ppm) and the accelerometers' lower triangle.
    """
    _, model = psins_fit
    truth = psins_truth().keys()
    ours = {f"gyro_bias_{a}_dph": model.gyro_bias_dph[i] for i, a in enumerate("xyz")}
    ours |= {f"accel_bias_{a}_ug": model.accel_bias_ug[i] for i, a in enumerate("xyz")}
    for name, matrix in (("gyro", model.gyro_matrix_ppm), ("accel", model.accel_matrix_ppm)):
        ours |= {f"{name}_matrix_{a}{b}_ppm": matrix[i, j] for i, a in enumerate("xyz")
                 for j, b in enumerate("xyz")}
    off = {k: (ours[k] - t, tolerance(k, t)) for k, t in truth.items()}
    assert len(off) == 24
    assert all(abs(d) <= tol for d, tol in off.values()), {
        k: v for k, v in off.items() if abs(v[0]) > v[1]}
    k_true = -np.array([10.0, 20.0, 30.0]) * STANDARD_GRAVITY_MPS2 / PSINS_G0_MPS2
    assert model.accel_quadratic_observable.all()
    np.testing.assert_allclose(model.accel_quadratic_ugpg2, k_true, rtol=0.01)


def _lever_and_timing_ug(rec: ImuRecord) -> np.ndarray:
    """(N,) |specific-force error| [micro-g] of PSINS's lever arms and gyro-accelerometer time
    offset in each sample, as ``imuclbt.m`` makes it from the raw gyro: sensor i reads
    ``e_i . (dw/dt x r_i + w x (w x r_i))`` and ``tGA w x f`` less (README: r_x = 1, 2, 3 cm,
    r_y = 4, 5, 6 cm, r_z = 0, tGA = 1 ms)."""
    t = rec.period_s
    w = rec.dtheta_rad / t
    dw = np.vstack([np.zeros((1, 3)), np.diff(rec.dtheta_rad, axis=0) / t / t])
    arms = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [0.0, 0.0, 0.0]]) / 100.0
    lever = np.stack([(np.cross(dw, r) + np.cross(w, np.cross(w, r)))[:, i]
                      for i, r in enumerate(arms)], axis=1)
    timing = 1e-3 * np.cross(w, rec.dv_mps / t)
    return np.linalg.norm(lever + timing, axis=1) / MPS2_PER_UG


def test_psins_lever_arms_and_time_offset_act_outside_what_the_fit_reads(
        psins_fit: tuple[ImuRecord, ErrorModel]) -> None:
    """The terms PSINS simulates that the model lacks: the lever arms and the 1 ms time offset
    act on the accelerometers only while the table turns (rate and angular acceleration), and
    the fit reads the accelerometers only in the static intervals it finds. Inside those they
    stay below LEVER_IN_STATIC_UG (the Earth rate and the turns' smoothed tails), in the turns
    they reach LEVER_IN_TURNS_UG; and with the quadratic term modelled each position's
    residual after the compensation is what float32 storage leaves."""
    rec, model = psins_fit
    term = _lever_and_timing_ug(rec)
    static = np.zeros(len(term), bool)
    for iv in model.sequence.static:
        static[iv.first:iv.end] = True
    assert term[static].max() < LEVER_IN_STATIC_UG
    assert term[~static].max() > LEVER_IN_TURNS_UG
    assert np.abs(model.residual_after[:, :3]).max() < FORCE_AFTER_UG
    assert np.abs(model.residual_after[:, 3:]).max() < RATE_AFTER_DPH


# --- faults found from the time column -------------------------------------------------------


def _faulty_rows(rows: np.ndarray) -> bytes:
    """Rows 50..52 missing, row 80 twice, row 120 again later with other values, row 150 after
    row 153, a NaN time in row 200, and 10 bytes of a last row."""
    other = rows[120].copy()
    other["gyro"] += 1e-4
    nan_row = rows[200].copy()
    nan_row["time"] = np.nan
    order = (list(range(50)) + list(range(53, 81)) + [80] + list(range(81, 130)) + [-1]
             + list(range(130, 150)) + [151, 152, 153, 150] + list(range(154, 200)) + [-2]
             + list(range(201, len(rows))))
    extra = {-1: other, -2: nan_row}
    out = b"".join((extra[i] if i < 0 else rows[i]).tobytes() for i in order)
    return out + rows[-1].tobytes()[:10]


@pytest.mark.parametrize("blocks", [(1 << 22, 1 << 16), (97, 7)])
def test_faults_are_found_from_the_time_column(tmp_path: Path, simulated: ImuRecord,
                                               blocks: tuple[int, int]) -> None:
    spec = load_format_spec(_spec(tmp_path, ROWS_F64_TOML))
    assert spec.layout is not None
    out = decode_frames(_faulty_rows(_rows(simulated)), name="rows.bin", layout=spec.layout,
                        block_bytes=blocks[0], block_frames=blocks[1])
    d = out.diagnostics
    kinds = [(str(f.kind), f.seq_first) for f in d.faults]
    assert kinds == [("gap", 50), ("duplicate", 80), ("duplicate", 120), ("gap", 150),
                     ("time_jump", 150), ("bad_value", 200), ("truncated", None)]
    assert "exact duplicate" in d.faults[1].message
    assert "different content" in d.faults[2].message
    assert "out of order" in d.faults[4].message
    assert (d.gaps, d.samples_missing, d.duplicates_dropped) == (2, 4, 1)
    # kept: every simulated sample but the 3 missing, row 150 (out of order: dropped, and so
    # a gap where it was due) and row 200 (dropped for its time)
    idx = np.setdiff1d(np.arange(len(simulated.time_s)), [50, 51, 52, 150, 200])
    np.testing.assert_array_equal(out.record.sequence, idx)
    np.testing.assert_array_equal(out.record.time_s, simulated.time_s[idx])  # f64 kept exact
    # increments went through float32: a relative rounding of 2^-24 (6e-8)
    np.testing.assert_allclose(out.record.dtheta_rad, simulated.dtheta_rad[idx], rtol=6e-8,
                               atol=1e-30)
    np.testing.assert_allclose(out.record.dv_mps, simulated.dv_mps[idx], rtol=6e-8)
    assert out.record.period_s == pytest.approx(0.01, rel=1e-9)  # f64 stamps, ns ticks


def test_no_counter_no_time_counts_rows(tmp_path: Path, simulated: ImuRecord) -> None:
    text = ROWS_F64_TOML.replace('time = { offset = 24, type = "f64", unit = "s" }', "")
    spec = load_format_spec(_spec(tmp_path, text))
    assert spec.layout is not None and spec.layout.time is None
    rows = np.delete(_rows(simulated), [10, 11])  # invisible without a time column
    out = decode_frames(rows.tobytes(), name="rows.bin", layout=spec.layout)
    assert out.diagnostics.faults == [] and len(out.record) == len(simulated.time_s) - 2
    assert out.record.period_s == pytest.approx(0.01, rel=1e-12)
    np.testing.assert_allclose(out.record.time_s, np.arange(len(rows)) * 0.01, rtol=1e-12)


# --- bad keys --------------------------------------------------------------------------------


@pytest.mark.parametrize(("old", "new", "message"), [
    ('sync = ""', 'sync = "01 02 03 04 05 06 07 08 09"',
     'rows.toml: [binary] sync: expected 0 to 8 bytes ("": none, a bare array of rows)'),
    ("rate_hz = 100.0", "",
     "rows.toml: [binary] rate_hz: expected the sample rate [Hz] when there is no counter"),
    ('counter = "none"', 'counter = "nil"', "rows.toml: [binary] counter: expected a table"),
    ('checksum = "none"', 'checksum = "crc32"', "rows.toml: [binary] checksum: expected a "
     "table"),
])
def test_bad_bare_row_keys(tmp_path: Path, old: str, new: str, message: str) -> None:
    with pytest.raises(DumpFormatError) as err:
        load_format_spec(_spec(tmp_path, ROWS_F64_TOML.replace(old, new)))
    assert str(err.value).startswith(message), str(err.value)


def test_no_counter_integer_clock_that_wraps(tmp_path: Path, simulated: ImuRecord) -> None:
    """Rows with a u32 clock in us that wraps 10 samples in (2^32 us is 71.6 min): the steps
    are read modulo 2^32, so a gap across the wrap is found and time runs on unwrapped."""
    text = ROWS_F64_TOML.replace('type = "f64", unit = "s"', 'type = "u32", unit = "us"')
    text = text.replace("frame_bytes = 32", "frame_bytes = 28")
    spec = load_format_spec(_spec(tmp_path, text))
    layout = spec.layout
    assert layout is not None
    rows = np.zeros(len(simulated.time_s), [("gyro", "<f4", 3), ("accel", "<f4", 3),
                                            ("time", "<u4")])
    rows["gyro"], rows["accel"] = simulated.dtheta_rad, simulated.dv_mps
    start_us = (1 << 32) - 100_000  # 10 periods of 10 ms before the wrap
    time_us = start_us + 10_000 * np.arange(len(rows), dtype=np.int64)
    rows["time"] = (time_us % (1 << 32)).astype(np.uint32)
    kept = np.r_[0:8, 12:len(rows)]  # 8..11 missing, across the wrap at 10
    out = decode_frames(rows[kept].tobytes(), name="rows.bin", layout=layout, block_bytes=200)
    assert [(str(f.kind), f.seq_first, f.count) for f in out.diagnostics.faults] == [
        ("gap", 8, 4)]
    np.testing.assert_array_equal(out.record.sequence, kept)
    np.testing.assert_allclose(out.record.time_s, time_us[kept] * 1e-6, rtol=0, atol=1e-9)
    assert out.record.period_s == pytest.approx(0.01, rel=1e-12)
