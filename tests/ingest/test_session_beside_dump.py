"""The session file beside a dump: simulate writes DUMP.session.toml, ingest picks it up and says
so, --session and the options win; process records which latitude and heading it used and where
each came from, and inspect shows it."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from pipeline.archive.inspect import format_inspection, inspect_archive
from pipeline.archive.reader import ArchiveReader
from pipeline.core.session import Session, dumps_session, load_session_file
from pipeline.ingest.stage import ingest
from pipeline.process.stage import ProcessOptions, process
from pipeline.sim.config import SimConfig
from pipeline.sim.stage import simulate_to_file

# Values unlike every default, so a fact that came from anywhere else shows.
CFG = SimConfig(duration_s=130.0, latitude_deg=48.25, longitude_deg=11.5, height_m=519.0,
                heading_deg=12.5, serial="SB-7", seed=4)


@pytest.fixture(scope="module")
def dump(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("beside") / "u.bin"
    simulate_to_file(CFG, path)
    return path


def test_simulate_writes_the_session_it_simulated(dump) -> None:
    data = tomllib.loads((dump.parent / "u.bin.session.toml").read_text())["session"]
    assert data == {"unit": CFG.unit, "serial": "SB-7", "latitude_deg": 48.25,
                    "longitude_deg": 11.5, "height_m": 519.0, "heading_ref_deg": 12.5,
                    "start_utc": CFG.start_utc}


def test_ingest_picks_up_the_session_beside_the_dump_and_says_so(dump, tmp_path) -> None:
    proc = subprocess.run([sys.executable, "-m", "pipeline", "ingest", str(dump), "-o",
                           str(tmp_path / "a.mcap")], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "session file       " + str(dump) + ".session.toml (found beside the dump" \
        in proc.stdout
    session = ArchiveReader(tmp_path / "a.mcap").session()
    assert (session.latitude_deg, session.heading_ref_deg, session.serial) == (48.25, 12.5,
                                                                               "SB-7")


def test_options_and_session_option_win_over_the_file_beside(dump, tmp_path) -> None:
    res = ingest(dump, tmp_path / "o.mcap", session=Session(latitude_deg=47.0))
    assert res.session.latitude_deg == 47.0 and res.session.heading_ref_deg == 12.5
    assert res.session_source["latitude_deg"] == "option --latitude-deg"
    assert res.session_source["heading_ref_deg"] == "session file u.bin.session.toml"
    other = tmp_path / "stand.toml"
    other.write_text("latitude_deg = 40.5\n")
    res = ingest(dump, tmp_path / "s.mcap", session_file=other)
    # --session replaces the file beside the dump, it is not merged with it.
    assert res.session.latitude_deg == 40.5 and res.session.heading_ref_deg is None
    assert not res.session_file_found


def test_processing_records_what_it_used_and_where_from(dump, tmp_path) -> None:
    archive = tmp_path / "p.mcap"
    ingest(dump, archive)
    out = tmp_path / "p.processed.mcap"
    process(archive, out, ProcessOptions(session=Session(heading_ref_deg=12.0)))
    rec = ArchiveReader(out).metadata()["processing"]
    assert rec["latitude_deg"] == "48.25"
    assert rec["source.latitude_deg"] == "session file u.bin.session.toml"
    assert rec["heading_ref_deg"] == "12.0"
    assert rec["source.heading_ref_deg"] == "option --heading-deg"
    text = format_inspection(inspect_archive(out))
    assert ("used     latitude 48.25 deg (session file u.bin.session.toml), heading_ref 12.0 "
            "deg (option --heading-deg)") in text


def test_session_file_carries_procedure_revision_and_operator(tmp_path) -> None:
    text = ('serial = "SB-7"\nprocedure = "TP-17"\nprocedure_revision = "C"\n'
            'operator = "I. Petrova"\n')
    (tmp_path / "a.toml").write_text(text)
    session = load_session_file(tmp_path / "a.toml")
    assert (session.procedure, session.procedure_revision, session.operator) == (
        "TP-17", "C", "I. Petrova")
    # the file the product writes reads back the same, and the metadata record keeps them
    (tmp_path / "b.toml").write_text(dumps_session(session))
    assert load_session_file(tmp_path / "b.toml") == session
    meta = session.to_metadata()
    assert meta["procedure"] == "TP-17" and meta["operator"] == "I. Petrova"
    assert Session.from_metadata(meta) == session
