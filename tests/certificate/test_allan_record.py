"""The ``allan`` record: process stores the Allan deviation behind the ``noise`` record, the
certificate draws it from there without reading /imu/data whole, and an archive processed
before the record existed gets the same curves streamed from /imu/data block by block.

Truth here is a direct, whole-record analysis (:func:`pipeline.nav.noise.analyse_noise`) of the
archive's own /imu/data: on a fault-free, undisturbed record process analyses exactly those
samples (fed to its accumulator in chunks), so the only difference is float reassociation of
the chunked sums (documented 1e-12 relative in pipeline/nav/calibration.py; 1e-9 allows for the
square roots and the fit's solves on top of it)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from pipeline.archive.metadata import allan_curves, allan_curves_from_record, noise_values
from pipeline.archive.reader import ArchiveReader
from pipeline.archive.writer import ArchiveWriter
from pipeline.certificate import data as cdata
from pipeline.certificate.data import load_certificate_data
from pipeline.certificate.stage import make_report
from pipeline.core.vocabulary import ALLAN_RECORD, NOISE_RECORD
from pipeline.ingest.stage import ingest
from pipeline.nav.noise import analyse_noise
from pipeline.process.stage import ProcessOptions, process
from pipeline.sim.config import SimConfig
from pipeline.sim.stage import simulate_to_file

RTOL = 1e-9  # chunked vs whole-record sums: reassociation only (module docstring)


def _metadata_records(path: Path) -> list[tuple[str, dict[str, str]]]:
    """Every metadata record, read with the mcap library (not the project's reader)."""
    with open(path, "rb") as fh:
        return [(m.name, dict(m.metadata)) for m in make_reader(fh).iter_metadata()]


@pytest.fixture(scope="module")
def clean(tmp_path_factory) -> tuple[Path, Path]:
    """(raw, processed) archives of a 240 s fault-free record at 100 Hz."""
    tmp = tmp_path_factory.mktemp("allan")
    dump = tmp / "clean.bin"
    simulate_to_file(SimConfig(duration_s=240.0, seed=11, serial="SN-11", unit="FOG-T",
                               start_utc="2026-03-04T05:06:07Z", gyro_bias_instability_dph=0.05,
                               gyro_quantization_urad=0.5), dump)
    raw = tmp / "clean.mcap"
    ingest(dump, raw, start_utc="2026-03-04T05:06:07Z")
    out = tmp / "clean.processed.mcap"
    process(raw, out, ProcessOptions())
    return raw, out


def _direct(archive: Path):
    """The whole-record analysis of the archive's /imu/data (rates x period = increments)."""
    reader = ArchiveReader(archive)
    imu = reader.read_imu()
    period_s = 1.0 / float(reader.metadata()["session"]["rate_hz"])
    return analyse_noise(imu["angular_velocity_radps"] * period_s,
                         imu["linear_acceleration_mps2"] * period_s, period_s)


def _assert_curves_close(got, want, rtol: float = RTOL) -> None:
    np.testing.assert_array_equal(got.taus_s, want.taus_s)
    for sensor in ("gyro", "accel"):
        np.testing.assert_allclose(got.band[sensor], want.band[sensor], rtol=rtol, atol=0)
        np.testing.assert_allclose(got.model[sensor], want.model[sensor], rtol=rtol, atol=0)
        np.testing.assert_allclose(got.edf[sensor], want.edf[sensor], rtol=rtol, atol=0)
        np.testing.assert_allclose(got.bias_instability_tau_s[sensor],
                                   want.bias_instability_tau_s[sensor], rtol=rtol)


def test_process_writes_the_allan_record_equal_to_a_direct_analysis(clean) -> None:
    _raw, processed = clean
    records = _metadata_records(processed)
    names = [n for n, _ in records]
    assert names.count(ALLAN_RECORD) == 1
    rec = dict(records)[ALLAN_RECORD]
    # every value is plain JSON / a float's repr: readable without this package
    taus = json.loads(rec["taus_s"])
    assert all(isinstance(v, float) for v in taus) and taus == sorted(taus)
    assert len(json.loads(rec["gyro_adev_x_dph"])) == len(taus)
    messages = ArchiveReader(processed).topics()["/imu/data"].message_count
    assert int(rec["n_samples"]) == messages == 24_000  # every sample quiet, none filled
    direct = _direct(processed)
    _assert_curves_close(allan_curves_from_record(rec), allan_curves(direct))
    assert float(rec["max_tau_s"]) == float(dict(records)[NOISE_RECORD]["max_tau_s"])
    # the band holds its curve and the noise record is the fit of these very curves
    curves = allan_curves_from_record(rec)
    for sensor in ("gyro", "accel"):
        lo, adev, hi = curves.band[sensor][1], curves.band[sensor][0], curves.band[sensor][2]
        assert (lo <= adev).all() and (adev <= hi).all()
    noise = dict(records)[NOISE_RECORD]
    for key, value in noise_values(direct).items():
        if isinstance(value, bool):
            assert noise[key] == ("true" if value else "false"), key
        elif isinstance(value, str):  # the fitted terms' names
            assert noise[key] == value, key
        else:
            assert float(noise[key]) == pytest.approx(value, rel=1e-6, abs=1e-15), key


def test_the_certificate_draws_the_stored_record_without_reading_imu_whole(
        clean, monkeypatch) -> None:
    _raw, processed = clean
    rec = dict(_metadata_records(processed))[ALLAN_RECORD]
    blocks = []
    original = ArchiveReader.iter_imu

    def counting(self, min_samples=0):
        for block in original(self, min_samples):
            blocks.append(len(block["log_time_ns"]))
            yield block

    def refuse(self):
        raise AssertionError("the certificate read /imu/data whole")

    monkeypatch.setattr(ArchiveReader, "read_imu", refuse)
    monkeypatch.setattr(ArchiveReader, "iter_imu", counting)
    data = load_certificate_data(processed)
    assert len(blocks) == 1 and blocks[0] < 24_000  # the first chunk only, for its time
    stored = allan_curves_from_record(rec)
    np.testing.assert_array_equal(data.series.allan_taus_s, stored.taus_s)
    np.testing.assert_array_equal(data.series.allan_gyro_dph, stored.band["gyro"])
    np.testing.assert_array_equal(data.series.allan_accel_ug, stored.band["accel"])
    np.testing.assert_array_equal(data.series.allan_model_gyro_dph, stored.model["gyro"])
    assert data.conditions.samples == 24_000
    assert data.conditions.record_s == pytest.approx(240.0, abs=1e-9)


def test_an_older_archive_without_the_record_gets_it_streamed(clean, tmp_path,
                                                                monkeypatch) -> None:
    _raw, processed = clean
    older = tmp_path / "older.processed.mcap"
    keep = [n for n, _ in _metadata_records(processed) if n != ALLAN_RECORD]
    with ArchiveWriter(older) as w:
        w.copy_from(processed, metadata=keep)
    assert ALLAN_RECORD not in dict(_metadata_records(older))
    direct = allan_curves(_direct(older))
    # blocks far smaller than the record: many accumulator updates across chunk boundaries
    monkeypatch.setattr(cdata, "NOISE_CHUNK", 1000)
    sizes = []
    original = ArchiveReader.iter_imu

    def counting(self, min_samples=0):
        for block in original(self, min_samples):
            sizes.append(len(block["log_time_ns"]))
            yield block

    monkeypatch.setattr(ArchiveReader, "iter_imu", counting)
    data = load_certificate_data(older)
    assert len(sizes) > 3 and max(sizes) < 24_000  # streamed, never the record at once
    s = data.series
    got = type(direct)(taus_s=s.allan_taus_s,
                       band={"gyro": s.allan_gyro_dph, "accel": s.allan_accel_ug},
                       model={"gyro": s.allan_model_gyro_dph, "accel": s.allan_model_accel_ug},
                       bias_instability_tau_s={k: np.array(v) for k, v in
                                               s.bias_instability_tau_s.items()},
                       edf=direct.edf, n_samples=direct.n_samples, period_s=direct.period_s,
                       max_tau_s=direct.max_tau_s)
    _assert_curves_close(got, direct)
    # and the page still has its five figures, the Allan one among them
    monkeypatch.undo()
    result = make_report(older)
    assert result.html.count("data:image/png;base64,") == 5


def test_a_damaged_allan_record_is_one_clear_error(clean, tmp_path) -> None:
    _raw, processed = clean
    bad = tmp_path / "bad.processed.mcap"
    records = _metadata_records(processed)
    keep = [n for n, _ in records if n != ALLAN_RECORD]
    rec = dict(records)[ALLAN_RECORD]
    rec["gyro_adev_y_dph"] = "[1.0, 2.0"
    with ArchiveWriter(bad) as w:
        w.copy_from(processed, metadata=keep)
        w.add_metadata(ALLAN_RECORD, rec)
    from pipeline.core.errors import ArchiveError

    with pytest.raises(ArchiveError, match="'allan': key 'gyro_adev_y_dph': expected a JSON array"):
        load_certificate_data(bad)


def test_reprocessing_keeps_one_allan_record(clean, tmp_path) -> None:
    _raw, processed = clean
    again = tmp_path / "again.mcap"
    process(processed, again, ProcessOptions())
    names = [n for n, _ in _metadata_records(again)]
    assert names.count(ALLAN_RECORD) == 1 and names.count(NOISE_RECORD) == 1


def test_channel_envelope_streams_a_long_channel_and_keeps_its_spike(tmp_path) -> None:
    """A 10 Hz channel of 30,000 messages (50 min) written in many chunks: the envelope over
    200 bins has 400 points, holds the one spike and the true extremes, and equals the min/max
    of the whole channel read at once bin by bin."""
    from pipeline.archive import codec
    from pipeline.archive import schemas as sch
    from pipeline.certificate.data import channel_envelope
    from pipeline.core.vocabulary import velocity_topic

    n = 30_000
    t0_ns = 1_000_000_000
    stamp = t0_ns + np.arange(1, n + 1, dtype=np.int64) * 100_000_000  # 10 Hz
    vec = np.zeros((n, 3))
    vec[:, 0] = np.sin(np.arange(n) / 700.0)
    vec[:, 1] = np.arange(n) * 1e-4
    vec[12_345, 0] = 9.0  # one spike in one sample
    path = tmp_path / "nav.mcap"
    topic = velocity_topic("free")
    with ArchiveWriter(path) as w:
        for a in range(0, n, 1000):  # many write calls: many chunks
            w.write_messages(topic, sch.VECTOR3_STAMPED, stamp[a:a + 1000],
                             codec.encode_vector3_stamped(stamp[a:a + 1000], vec[a:a + 1000]))
    reader = ArchiveReader(path)
    blocks = list(reader.iter_topic(topic, ("vector",)))
    assert len(blocks) > 1 and sum(len(b["log_time_ns"]) for b in blocks) == n
    t, y = channel_envelope(reader, topic, "vector", t0_ns, bins=200)
    assert len(t) == 400 and y.shape == (400, 3)
    assert y[:, 0].max() == 9.0 and y[:, 0].min() == pytest.approx(vec[:, 0].min(), abs=0)
    assert y[:, 1].max() == vec[:, 1].max() and y[:, 1].min() == 0.0
    # bin by bin equal to the whole channel's min/max (bins of the chunk index's time span)
    start, end = reader.topic_time_span_ns(topic)
    idx = (stamp - start) * 200 // (end - start + 1)
    for b in (0, 57, 123, 199):
        sel = idx == b
        assert y[2 * b, 1] == vec[sel, 1].min() and y[2 * b + 1, 1] == vec[sel, 1].max()
        assert t[2 * b] == pytest.approx(((stamp[sel] - t0_ns) * 1e-9).mean(), rel=1e-12)
    # a window of 100 messages is returned whole, every sample, in order
    tw, yw = channel_envelope(reader, topic, "vector", t0_ns, bins=200,
                              window_ns=(int(stamp[500]), int(stamp[599])))
    np.testing.assert_array_equal(yw, vec[500:600])
    np.testing.assert_allclose(tw, (stamp[500:600] - t0_ns) * 1e-9, rtol=1e-15)


def test_an_axis_that_ends_sooner_round_trips_with_null_and_only_at_the_end() -> None:
    # An axis analysed attitude by attitude (docs/method.md section 5b) holds NaN beyond its
    # longest attitude's taus: the record writes null there (JSON has no NaN) and reads it back
    # as NaN, the other values to the digit; a null anywhere but at the longest taus of a
    # measured series, or in the model, is a damaged record.
    from dataclasses import replace

    from pipeline.archive.metadata import allan_record
    from pipeline.core.errors import ArchiveError

    rng = np.random.default_rng(3)
    an = analyse_noise(1e-6 * rng.standard_normal((20_000, 3)),
                       1e-4 * rng.standard_normal((20_000, 3)), 0.01)
    avar = an.allan.avar.copy()
    avar[-2:, 4] = np.nan
    ax = an.accel[1]
    ends = replace(ax, avar_lo=np.where(np.isnan(avar[:, 4]), np.nan, ax.avar_lo),
                   avar_hi=np.where(np.isnan(avar[:, 4]), np.nan, ax.avar_hi),
                   edf=np.where(np.isnan(avar[:, 4]), np.nan, ax.edf))
    sooner = replace(an, allan=replace(an.allan, avar=avar),
                     accel=(an.accel[0], ends, an.accel[2]))
    rec = allan_record(sooner)
    assert json.loads(rec["accel_adev_y_ug"])[-2:] == [None, None]
    back = allan_curves_from_record(rec)
    want = allan_curves(sooner)
    np.testing.assert_array_equal(back.band["accel"], want.band["accel"])  # NaN == NaN here
    np.testing.assert_array_equal(back.model["accel"], want.model["accel"])
    for key, values in (("accel_adev_y_ug", [None, *json.loads(rec["accel_adev_y_ug"])[1:]]),
                        ("accel_model_adev_y_ug",
                         [*json.loads(rec["accel_model_adev_y_ug"])[:-1], None])):
        with pytest.raises(ArchiveError, match=key):
            allan_curves_from_record({**rec, key: json.dumps(values)})
