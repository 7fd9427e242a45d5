"""The certificate inside the processed archive: `pipeline run` writes <stem>.report.html and
attaches the same bytes as `report.html` (read back with the mcap library), reprocessing keeps
one copy, the archive stays byte-identical across reruns, and a failing spec exits 3."""

from __future__ import annotations

import shutil
from pathlib import Path

from mcap.reader import make_reader
from support.cli_subprocess import pipeline_cli as _cli

from pipeline.process.stage import REPORT_ATTACHMENT, ProcessOptions, process
from pipeline.run import certificate_attachment


def _attachments(path: Path) -> dict[str, tuple[str, bytes]]:
    with open(path, "rb") as fh:
        out = {}
        for att in make_reader(fh).iter_attachments():
            assert att.name not in out, f"two attachments named {att.name}"
            out[att.name] = (att.media_type, bytes(att.data))
        return out


def test_run_writes_and_attaches_the_certificate_and_exits_3_on_a_failing_spec(
        processed, tmp_path) -> None:
    raw = processed.with_name("unit-7.mcap")
    spec = tmp_path / "spec.toml"
    # |bias| of a 0.6..1.1 deg/h unit cannot meet 0.1 deg/h: the spec fails on every axis
    spec.write_text('[spec]\nname = "tight"\n[limits]\ngyro_bias_abs_dph = 0.1\n')
    out = tmp_path / "out"
    proc = _cli("run", str(raw), "-o", str(out), "--spec", str(spec),
                "--pdf", str(out / "unit-7.pdf"))
    assert proc.returncode == 3, proc.stderr
    assert proc.stderr.strip().endswith("see the report)") and proc.stderr.count("\n") == 1
    assert "spec tight: FAIL" in proc.stdout
    html = (out / "unit-7.report.html").read_bytes()
    assert b"FAIL against tight" in html
    assert (out / "unit-7.pdf").read_bytes().startswith(b"%PDF")
    atts = _attachments(out / "unit-7.processed.mcap")
    assert atts[REPORT_ATTACHMENT] == ("text/html", html)
    # the other attachments are still there, unchanged in name
    assert {"passport_before.toml", "passport_after.toml", "unit-7.bin"} <= set(atts)


def test_reprocessing_keeps_one_certificate_and_is_byte_identical(processed, tmp_path) -> None:
    raw = processed.with_name("unit-7.mcap")
    outputs = []
    for k in range(2):
        d = tmp_path / f"run{k}"
        d.mkdir()
        src = d / f"input{k}.mcap"
        shutil.copyfile(raw, src)
        out = d / f"processed{k}.mcap"
        process(src, out, ProcessOptions(attach=certificate_attachment()))
        outputs.append(out)
    assert outputs[0].read_bytes() == outputs[1].read_bytes()
    # processing the processed archive again replaces its certificate, never adds a second
    again = tmp_path / "again.mcap"
    process(outputs[0], again, ProcessOptions(attach=certificate_attachment()))
    html = _attachments(again)[REPORT_ATTACHMENT][1]
    assert html.count(b"<html") == 1
