"""``--format-spec UNIT.toml`` through the real command line (``python -m pipeline`` in a
subprocess): ingest of an invented unit's frames, inspect showing the source record, run to
the outputs, batch finding a folder's described dumps whatever their names and passing the
format file to each, and the mistakes one line each."""

from __future__ import annotations

import json
from pathlib import Path

import polars as pl
import pytest
from support import described_frames as fog
from support.cli_subprocess import assert_inspect_shows_source, assert_one_line_error, pipeline_cli

from pipeline.batch.stage import find_inputs, unit_source
from pipeline.ingest.rosbag import SourceOptions
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record


@pytest.fixture(scope="module")
def unit(tmp_path_factory) -> Path:
    """fog.bin (150 s of FOG-40 frames of a simulated unit) and its format file fog40.toml."""
    d = tmp_path_factory.mktemp("fog")
    record, _ = simulate_record(SimConfig(duration_s=150.0, seed=11))
    (d / "fog.bin").write_bytes(fog.fog_frames(record).tobytes())
    fog.write_spec(d)
    return d


def test_ingest_and_inspect(unit: Path, tmp_path: Path) -> None:
    out = tmp_path / "fog.mcap"
    done = pipeline_cli("ingest", str(unit / "fog.bin"), "--format-spec",
                        str(unit / "fog40.toml"), "-o", str(out), "--json")
    assert done.returncode == 0, done.stderr
    res = json.loads(done.stdout)
    assert res["source_format"] == "binary-spec"
    assert res["counters"]["samples"] == 15_000 and res["counters"]["faults"] == 0
    shown = assert_inspect_shows_source(out, "format=binary-spec", "format_spec=fog40.toml",
                                        "frame=flu", "axes=-y,x,z", "checksum=crc16-ccitt",
                                        "frame_bytes=40")
    assert "fog40.toml" in shown.split("attached", 1)[1]


def test_run_writes_the_outputs(unit: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    done = pipeline_cli("run", str(unit / "fog.bin"), "--format-spec", str(unit / "fog40.toml"),
                        "-o", str(out), "--latitude-deg", "55.75", "--heading-deg", "0", "-q")
    assert done.returncode == 0, done.stderr
    for name in ("fog.mcap", "fog.processed.mcap", "fog.passport.toml"):
        assert (out / name).stat().st_size > 0, name


def _described_folder(d: Path, unit: Path) -> None:
    """A folder of a unit's dumps named .dat, with what lies beside them: the format file,
    session files, a truth file, documents, a fleet table and its CSV copy, a hidden file."""
    record, _ = simulate_record(SimConfig(duration_s=20.0, seed=3))
    (d / "u1.dat").write_bytes(fog.fog_frames(record).tobytes())
    (d / "u1.dat.session.toml").write_text("latitude_deg = 55.75\nheading_ref_deg = 0.0\n")
    (d / "fog40.toml").write_bytes((unit / "fog40.toml").read_bytes())
    for name in ("u0.dat.truth.json", "README.md", "LICENSE", "README.txt", ".u1.dat.swp",
                 "fleet.parquet", "fleet.csv", "u0.mcap", "u0.rrd", "u0.report.html"):
        (d / name).write_text("not a dump\n")


def test_batch_takes_every_described_dump_whatever_its_suffix(unit: Path, tmp_path: Path) -> None:
    """`batch DIR --format-spec UNIT.toml` finds the unit's .dat dump (no suffix the detection
    knows) and nothing of what lies beside it; it runs to an ok row."""
    d = tmp_path / "dumps"
    d.mkdir()
    _described_folder(d, unit)
    assert find_inputs(str(d), d / "fog40.toml") == [d / "u1.dat"]
    (d / "u2.raw").write_text("not the described frames\n")
    (d / "extra.csv").write_text("a csv without a fleet table beside it\n")
    assert find_inputs(str(d), d / "fog40.toml") == [d / "extra.csv", d / "u1.dat",
                                                    d / "u2.raw"]
    (d / "u2.raw").unlink()
    (d / "extra.csv").unlink()
    out = tmp_path / "out"
    done = pipeline_cli("batch", str(d), "--format-spec", str(d / "fog40.toml"), "-o",
                        str(out), "--jobs", "1", "--align-s", "5", "--control-s", "10", "-q")
    assert done.returncode == 0, done.stderr
    rows = pl.read_parquet(out / "fleet.parquet")
    assert rows["input"].to_list() == [str(d / "u1.dat")]
    assert rows["status"].to_list() == ["ok"]


def test_batch_of_a_folder_without_described_dumps(unit: Path, tmp_path: Path) -> None:
    """Nothing but non-inputs: one line saying what --format-spec takes, exit 2."""
    d = tmp_path / "empty"
    d.mkdir()
    (d / "fog40.toml").write_bytes((unit / "fog40.toml").read_bytes())
    (d / "README.md").write_text("no dumps here\n")
    assert_one_line_error(["batch", str(d), "--format-spec", str(d / "fog40.toml"), "-o",
                           str(tmp_path / "out")], "no dumps or archives found",
                          "as --format-spec takes")


def test_batch_passes_the_format_file_to_dumps(unit: Path) -> None:
    options = SourceOptions(format_spec=unit / "fog40.toml", frame="frd", attach=False)
    assert unit_source(unit / "fog.bin", options) == SourceOptions(
        attach=False, format_spec=unit / "fog40.toml", frame="frd")


MISTAKES = [
    (["--format-spec", "{o}/missing.toml"], ("'--format-spec'", "does not exist")),
    (["--format-spec", "{d}/fog40.toml", "--format", "text"],
     ("--format text and --format-spec",)),
    (["--format", "binary-spec"], ("--format binary-spec: needs --format-spec",)),
    (["--format-spec", "{o}/bad.toml"], ("bad.toml: [binary] checksum.kind: expected one of",)),
    (["--format-spec", "{d}/fog40.toml", "--frame", "y,x,z"], ("--frame", "mirrors")),
]


@pytest.mark.parametrize(("extra", "words"), MISTAKES, ids=[" ".join(m[0]) for m in MISTAKES])
def test_mistakes_are_one_line(unit: Path, tmp_path: Path, extra, words) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(fog.SPEC_TOML.replace('"crc16-ccitt"', '"crc8"'))
    argv = ["ingest", str(unit / "fog.bin"), "-o", str(tmp_path / "a.mcap")]
    assert_one_line_error(argv + [a.format(d=unit, o=tmp_path) for a in extra], *words)
    assert not (tmp_path / "a.mcap").exists()


def test_a_dump_that_is_not_the_described_frames(unit: Path, tmp_path: Path) -> None:
    junk = tmp_path / "junk.bin"
    junk.write_bytes(bytes(range(256)) * 4)
    assert_one_line_error(["ingest", str(junk), "--format-spec", str(unit / "fog40.toml"), "-o",
                     str(tmp_path / "a.mcap")],
                    "junk.bin: no valid frame in 1024 bytes (expected sync 7E A5")
