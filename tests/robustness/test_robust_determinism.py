"""Determinism (issue 8): the same input and options give byte-identical archives.

What could vary between runs, and what the product does (checked below):

* MCAP Header ``library`` is ``sins-calibration-pipeline/<version>``: fixed per version;
* attachments' ``log_time`` and ``create_time`` are 0 (no wall clock);
* the output's own path is not recorded (the archives below go to different directories
  and names and still match byte for byte); the source dump's *name* and sha256 are recorded;
* the one recorded creation time is the ``date`` (local calendar day) in the passport-after
  attachment of the processed archive (pipeline/process/passport.py ``fold_gyro_bias``):
  processing the same archive on another day changes those 10 bytes and nothing else.
"""

from __future__ import annotations

import datetime as dt
import tomllib
from pathlib import Path

from mcap.reader import make_reader

from pipeline.archive.reader import ArchiveReader
from pipeline.archive.writer import LIBRARY
from pipeline.core.session import Session
from pipeline.core.vocabulary import PASSPORT_AFTER_ATTACHMENT
from pipeline.ingest.stage import ingest
from pipeline.process.stage import ProcessOptions, process
from pipeline.sim.config import SimConfig
from pipeline.sim.encode import write_bin
from pipeline.sim.faults import FaultSpec
from pipeline.sim.record import simulate_record

SESSION = Session(latitude_deg=55.75, heading_ref_deg=0.0, height_m=156.0)


def test_ingest_and_process_are_byte_identical(tmp_path: Path) -> None:
    rec, _ = simulate_record(SimConfig(duration_s=200.0))
    dump = tmp_path / "in" / "unit.bin"
    dump.parent.mkdir()
    # faults too, so /ingest/log and status channels are part of the comparison
    write_bin(rec, dump, FaultSpec(corrupt=2, drop=2, duplicate=1, nan=1, resync=1,
                                   invalid_status=1, seed=5))
    archives, processed = [], []
    for k in range(2):
        d = tmp_path / f"run{k}"
        d.mkdir()
        a = d / f"archive{k}.mcap"
        ingest(dump, a, session=SESSION)
        p = d / f"processed{k}.mcap"
        process(a, p, ProcessOptions(align_s=60.0, control_s=60.0))
        archives.append(a.read_bytes())
        processed.append(p.read_bytes())
    assert archives[0] == archives[1]
    assert processed[0] == processed[1]

    reader = ArchiveReader(tmp_path / "run0" / "processed0.mcap")
    with open(reader.path, "rb") as fh:
        header = make_reader(fh).get_header()
    assert header.library == LIBRARY
    attachments = reader.attachments()
    assert [(a.log_time, a.create_time) for a in attachments] == [(0, 0)] * len(attachments)
    after = next(a for a in attachments if a.name == PASSPORT_AFTER_ATTACHMENT)
    passport = tomllib.loads(after.data.decode())
    # the only wall-clock value: today's date (asserted so a new time-dependent field, or a
    # change of this one, is noticed here)
    assert passport["calibration"]["date"] == dt.date.today().isoformat()
    assert str(tmp_path) not in archives[0].decode("latin-1")
    assert str(tmp_path) not in processed[0].decode("latin-1")
