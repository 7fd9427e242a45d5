"""Rates from 50 Hz to 2 kHz: the rate comes from the record, and every stage works at it.

A dump simulated at the lowest and the highest rate the pipeline supports is ingested and
processed with the defaults; the archive states the rate, the three estimates recover the
simulated biases, and the navigator outputs stay at 10 Hz where the rate divides into it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from pipeline.archive.reader import ArchiveReader
from pipeline.core.vocabulary import MODES, truth_path_for, velocity_topic
from pipeline.ingest.stage import ingest
from pipeline.process.stage import ProcessOptions, process
from pipeline.sim.config import SimConfig
from pipeline.sim.stage import simulate_to_file

#: 240 s: alignment 60 s, control 60 s, and 180 s of free navigation for the traditional fit.
DURATION_S = 240.0


# 75 and 333 Hz: rates whose 10 Hz output block is not a whole number of samples (8 and 33
# samples, 9.375 and 10.09 outputs a second), so the traditional fit's epochs are not whole
# seconds of the quiet flags (they failed to line up before).
@pytest.mark.parametrize("rate_hz", [50.0, 75.0, 333.0, 2000.0])
def test_lowest_and_highest_rate_calibrate_with_the_rate_of_the_record(tmp_path: Path,
                                                                       rate_hz: float) -> None:
    dump = tmp_path / "unit.bin"
    cfg = SimConfig(duration_s=DURATION_S, rate_hz=rate_hz, seed=3,
                    gyro_bias_dph=(0.8, -1.1, 0.6))
    simulate_to_file(cfg, dump)
    truth = json.loads(truth_path_for(dump).read_text())
    archive = tmp_path / "unit.mcap"
    ingest(dump, archive)  # the session the simulator wrote beside the dump: no rate given
    # The dump's unit time counts whole microseconds; ingest's period is the mean step, so
    # within 1 us over the number of steps of the simulated one (13,333.33 us at 75 Hz, not
    # the most common step, 13,333 us: 75.0019 Hz), and exact at 50 and 2000 Hz.
    period_us = 1e6 / float(ArchiveReader(archive).session().rate_hz)
    assert abs(period_us - 1e6 / rate_hz) <= 1.0 / (DURATION_S * rate_hz - 1)
    if rate_hz in (50.0, 2000.0):
        assert float(ArchiveReader(archive).session().rate_hz) == rate_hz
    result = process(archive, tmp_path / "unit.processed.mcap", ProcessOptions())
    true_b = np.asarray(truth["effective_gyro_bias_dph"])
    ests = result.estimates()
    assert set(ests) == {"controlled", "traditional", "direct"}
    for method, est in ests.items():
        # Within 4 sigma of the truth on every axis (the sigmas are the record's own, from
        # its noise at this rate; 4 sigma fails by chance once in ~5,000 axes).
        err = np.abs(est.bias_dph - true_b)
        assert np.all(err < 4 * est.sigma_dph), (method, err, est.sigma_dph)
    # Navigator outputs of round(rate / 10) samples, 10 Hz where the rate allows: 180 s of
    # navigation, 1800 rows per mode at 50 and 2000 Hz (1687 at 75 Hz, 1816 at 333 Hz).
    samples_per_output = max(1, round(rate_hz / 10.0))
    counts = dict.fromkeys(MODES, 0)
    with open(tmp_path / "unit.processed.mcap", "rb") as fh:
        for _schema, channel, _msg in make_reader(fh).iter_messages(
                topics=[velocity_topic(m) for m in MODES]):
            counts[channel.topic.split("/")[2]] += 1
    assert counts == dict.fromkeys(
        MODES, int(round((DURATION_S - 60.0) * rate_hz)) // samples_per_output)
