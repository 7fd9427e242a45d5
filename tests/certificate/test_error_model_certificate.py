"""The certificate of a multi-position record: its error model, sequence and spec limits.

Real files: the simulator writes a 300 s turntable sequence (the shortest its 18 positions fit
in), `run` ingests, fits and writes the certificate, which is read back from the HTML file and
from the processed archive's attachment with the archive's own reader; `pipeline report` runs in
a subprocess as a user runs it.
"""

from __future__ import annotations

import dataclasses
import json
from html import unescape
from html.parser import HTMLParser

import numpy as np
import pytest

from pipeline.archive.metadata.error_model import (
    NOISE_TERMS,
    ErrorModelRecord,
    coefficient_keys,
    noise_keys,
)
from pipeline.archive.reader import ArchiveReader
from pipeline.core.spec import OFF_DIAGONAL, SPEC_FAILED_EXIT_CODE
from pipeline.core.units import DPH_PER_RADPS, MPS2_PER_UG
from pipeline.core.vocabulary import ERROR_MODEL_RECORD, REPORT_ATTACHMENT
from pipeline.nav.sequence_detect import Sequence
from pipeline.process.error_model import process_error_model
from pipeline.process.stage import ProcessOptions
from pipeline.run import RunOptions, certificate_attachment, run
from pipeline.sim.config import PRESETS
from pipeline.sim.stage import simulate_to_file
from tests.support.cli_subprocess import pipeline_cli

#: Gyro cross-couplings [rad] (row = sensor axis, column = input axis). The accelerometers get
#: none, so that the accelerometer-triad gauge leaves the gyro matrix as simulated (I + A is
#: then diagonal, already lower-triangular: no rotation to carry into B).
GYRO_MISALIGN = ((0.0, 8e-4, -4e-4), (1.2e-3, 0.0, 3e-4), (-6e-4, 2e-4, 0.0))
ZERO = ((0.0, 0.0, 0.0),) * 3

#: Limits each set so that the truth clears it, or misses it, by at least 8 of the fit's 1 sigma
#: at this record (gyro bias 0.057 deg/h, scale 5-8 ppm, cross-coupling 12-25 ppm, accelerometer
#: bias 6.4 ug): the verdict the truth implies is the certificate's, noise aside.
SPEC = """[spec]
name = "MP class B"

[limits]
gyro_bias_abs_dph = [1.5, 1.5, 0.7]
gyro_scale_max_ppm = 400
gyro_misalign_max_ppm = 1000
accel_bias_max_ug = 100
accel_scale_max_ppm = 200
accel_misalign_max_ppm = 150
"""


class _Rows(HTMLParser):
    """Every table row of a page as its cells' texts."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[list[str]] = []
        self._cell: list[str] | None = None

    def handle_starttag(self, tag: str, attrs: object) -> None:
        if tag == "tr":
            self.rows.append([])
        elif tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag: str) -> None:
        if tag in ("td", "th") and self._cell is not None:
            self.rows[-1].append("".join(self._cell).strip())
            self._cell = None

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)


def _rows(html: str) -> list[list[str]]:
    parser = _Rows()
    parser.feed(html)
    return parser.rows


@pytest.fixture(scope="module")
def unit(tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("mpcert")
    cfg = dataclasses.replace(
        PRESETS["default"], procedure="multiposition", duration_s=300.0, seed=11,
        gyro_scale_ppm=(300.0, -200.0, 500.0), gyro_misalign_rad=GYRO_MISALIGN,
        accel_scale_ppm=(100.0, -50.0, 300.0), accel_misalign_rad=ZERO,
        accel_bias_ug=(50.0, -30.0, 150.0))
    dump = tmp / "mp-unit.bin"
    simulate_to_file(cfg, dump)
    spec = tmp / "spec.toml"
    spec.write_text(SPEC)
    result = run(dump, tmp / "out", RunOptions(spec=spec))
    truth = json.loads(dump.with_name("mp-unit.bin.truth.json").read_text())["error_model"]
    return {"result": result, "truth": truth, "spec": spec, "tmp": tmp}


def test_certificate_holds_every_coefficient_as_the_record_does(unit):
    """Each of the 24 coefficients' row shows the record's value and 1 sigma (to the 4
    decimals the page prints), the gauge-fixed ones as such; the file and the archive's
    attachment are the same page."""
    paths = unit["result"].paths
    html = paths.report.read_text(encoding="utf-8")
    reader = ArchiveReader(paths.processed)
    attached = {a.name: a.data for a in reader.attachments()}[REPORT_ATTACHMENT]
    assert attached.decode("utf-8") == html
    record = ErrorModelRecord.from_record(reader.metadata()[ERROR_MODEL_RECORD])
    by_key = {r[1]: r for r in _rows(html) if len(r) == 6}
    for key in coefficient_keys():
        value, sigma, observable = record.value(key)
        assert observable, key
        row = by_key[key]
        assert float(row[3]) == pytest.approx(value, abs=5e-5), key
        if sigma == 0.0:  # A_xy, A_xz, A_yz: fixed by the gauge
            assert row[4] == "0 (fixed by the gauge)" and value == 0.0, key
        else:
            assert float(row[4]) == pytest.approx(sigma, abs=5e-5), key
    assert "A_xy = A_xz = A_yz = 0" in html
    # the simulator's commanded rotations, which the rotations found matched
    assert record.commanded_rotations.startswith("X+90, X+90")
    assert (f"They are the session's commanded rotations ({record.commanded_rotations})"
            in unescape(html))
    # the noise the 1 sigma counts, per axis, as the record states it (4 significant digits)
    for n, (sensor, _) in enumerate(NOISE_TERMS):
        row = by_key[noise_keys()[3 * n].replace("_x_", "_<i>_")]
        assert row[0].startswith(sensor)
        for shown, level in zip(row[3:], record.noise_levels[3 * n:3 * n + 3], strict=True):
            assert float(shown) == pytest.approx(level, rel=5e-4, abs=1e-12)
    # the sequence: 18 positions, 17 rotations of 90 or 180 deg about a body axis
    positions = [r for r in _rows(html) if len(r) == 4 and r[0].startswith("position ")]
    rotations = [r for r in _rows(html) if r and r[0].startswith("rotation ")]
    assert len(positions) == len(record.static_s) == 18
    assert len(rotations) == len(record.rotations_s) == 17
    for r in rotations:
        angle = abs(float(r[3].split()[0]))
        assert min(abs(angle - 90.0), abs(angle - 180.0)) < 0.1, r


def test_spec_limits_pass_and_fail_as_the_truth_implies(unit):
    """Every limit's verdict is what the simulated truth's magnitude against the limit gives,
    its margin the limit minus the certificate's |value|; one fails, so the whole is FAIL."""
    truth = unit["truth"]
    report = unit["result"].processed.report
    spec = report.spec
    rows = {(r.key, r.axis): r for r in spec.rows}
    keys = {
        "gyro_bias_abs_dph": [(a, f"gyro_bias_{a}_dph") for a in "xyz"],
        "gyro_scale_max_ppm": [(a, f"gyro_matrix_{a}{a}_ppm") for a in "xyz"],
        "gyro_misalign_max_ppm": [(p, f"gyro_matrix_{p}_ppm") for p in OFF_DIAGONAL],
        "accel_bias_max_ug": [(a, f"accel_bias_{a}_ug") for a in "xyz"],
        "accel_scale_max_ppm": [(a, f"accel_matrix_{a}{a}_ppm") for a in "xyz"],
        "accel_misalign_max_ppm": [(p, f"accel_matrix_{p}_ppm") for p in OFF_DIAGONAL],
    }
    model = report.data.model
    failed = []
    for spec_key, pairs in keys.items():
        for axis, coefficient in pairs:
            row = rows[spec_key, axis]
            expected = "pass" if abs(truth[coefficient]) <= row.limit else "fail"
            assert row.verdict == expected, (spec_key, axis)
            assert row.margin == pytest.approx(row.limit - abs(model.value(coefficient)[0]))
            if expected == "fail":
                failed.append((spec_key, axis))
    # the ones the limits were set to catch
    assert sorted(failed) == sorted([("gyro_bias_abs_dph", "z"), ("gyro_scale_max_ppm", "z"),
                                     ("gyro_misalign_max_ppm", "yx"),
                                     ("accel_bias_max_ug", "z"),
                                     ("accel_scale_max_ppm", "z")])
    assert spec.verdict == "FAIL"
    html = unit["result"].paths.report.read_text(encoding="utf-8")
    assert "FAIL against MP class B" in html


def test_report_command_rewrites_the_same_certificate_and_exits_on_the_failed_spec(unit):
    """`pipeline report PROCESSED.mcap` gives the page `run` attached (same archive name),
    and exits with the spec's code since a limit fails."""
    paths = unit["result"].paths
    out = unit["tmp"] / "again.html"
    proc = pipeline_cli("report", str(paths.processed), "-o", str(out), "--spec",
                        str(unit["spec"]))
    assert proc.returncode == SPEC_FAILED_EXIT_CODE, proc.stderr
    assert "Traceback" not in proc.stderr
    assert out.read_text(encoding="utf-8") == paths.report.read_text(encoding="utf-8")


def test_a_coefficient_the_sequence_cannot_observe_shows_as_not_observable(unit):
    """Fitted over the first five positions only (four turns, all about X), the gyros' response
    to rates about Y and Z (their Y and Z columns, but for the X column's input) cannot be told
    from the Earth rate: the page says "not observable" instead of a number, and their spec
    rows are not available, so the spec cannot pass."""
    raw = unit["result"].paths.archive
    full = unit["result"].processed.model.sequence
    assert set(full.axis[:4]) == {0}  # the simulated sequence starts with four turns about X
    sub = Sequence(full.static[:5], full.rotations[:4], full.angle_deg[:4], full.axis[:4],
                   full.block_s)
    out = unit["tmp"] / "five.processed.mcap"
    result = process_error_model(raw, out, ProcessOptions(
        attach=certificate_attachment(unit["spec"])), sequence=sub)
    html = result.report.html
    by_key = {r[1]: r for r in _rows(html) if len(r) == 6}
    missing = [k for k in coefficient_keys() if not result.record.value(k)[2]]
    for key in ("gyro_matrix_yy_ppm", "gyro_matrix_zz_ppm", "gyro_matrix_xz_ppm"):
        assert key in missing, key
    for key in coefficient_keys():
        value, sigma, observable = result.record.value(key)
        if observable:
            assert by_key[key][5] in ("yes", "gauge"), key
        else:
            assert by_key[key][3:] == ["not observable", "not observable", "no"], key
    rows = {(r.key, r.axis): r for r in result.report.spec.rows}
    assert rows["gyro_scale_max_ppm", "x"].verdict == "pass"  # about X: seen
    assert rows["gyro_scale_max_ppm", "z"].verdict == "not available"
    assert rows["gyro_misalign_max_ppm", "xz"].verdict == "not available"
    assert result.report.spec.verdict in ("FAIL", "INCOMPLETE")
    attached = {a.name: a.data for a in ArchiveReader(out).attachments()}
    assert attached[REPORT_ATTACHMENT].decode("utf-8") == html


def test_each_positions_residual_before_and_after_the_compensation(unit):
    """The verification table holds every position's residual as the record does. Against the
    white noise of a position's mean (the fit's white levels over the interval's length: about
    20 ug and 0.24 deg/h at 6 s), the raw residual carries the simulated errors (biases of
    50-150 ug and 0.8-1.2 deg/h, scale and cross-coupling terms up to 1200 ppm of 1 g): its mean
    square per component is over 10 such variances; compensated, only the noise is left: every
    component within 4.5 of them (1e-5 a component for Gaussian noise) and the mean square
    under 2 (1 expected, less for the degrees of freedom the fit takes)."""
    paths = unit["result"].paths
    model = unit["result"].processed.model
    record = ErrorModelRecord.from_record(
        ArchiveReader(paths.processed).metadata()[ERROR_MODEL_RECORD])
    before, after = np.array(record.residual_before), np.array(record.residual_after)
    assert before.shape == after.shape == (18, 6)
    rows = [r for r in _rows(paths.report.read_text(encoding="utf-8"))
            if len(r) == 5 and r[0].startswith("position ")]
    shown = np.array([[float(x) for x in r[1:]] for r in rows])
    norms = np.column_stack([np.linalg.norm(before[:, :3], axis=1),
                             np.linalg.norm(after[:, :3], axis=1),
                             np.linalg.norm(before[:, 3:], axis=1),
                             np.linalg.norm(after[:, 3:], axis=1)])
    # as printed: force to 0.1 ug, rate to 1e-4 deg/h
    assert np.abs(shown - norms)[:, :2].max() <= 0.05
    assert np.abs(shown - norms)[:, 2:].max() <= 5e-5
    length_s = np.array([b - a for a, b in record.static_s])[:, None]
    sigma = np.hstack([model.vrw_mps_sqrts / MPS2_PER_UG / np.sqrt(length_s),
                       model.arw_radps_sqrts * DPH_PER_RADPS / np.sqrt(length_s)])
    for part in (slice(0, 3), slice(3, 6)):
        assert np.mean((before[:, part] / sigma[:, part]) ** 2) > 10.0
        assert np.abs(after[:, part] / sigma[:, part]).max() < 4.5
        assert np.mean((after[:, part] / sigma[:, part]) ** 2) < 2.0


def test_the_fleet_judges_the_record_as_its_certificate_does(unit):
    """The fleet table's row of the same run, checked against the same spec, gives the
    certificate's verdict and fails exactly the limits the certificate fails."""
    from pipeline.core.spec import load_spec
    from pipeline.fleet.analytics import spec_verdicts
    from pipeline.fleet.table import result_row, rows_to_frame

    result = unit["result"]
    table = rows_to_frame([result_row(result.source, None, result)])
    verdicts = spec_verdicts(table, load_spec(unit["spec"]))
    spec = result.processed.report.spec
    assert verdicts["verdict"].to_list() == [spec.verdict]
    failed = sorted(f"{r.key}.{r.axis}" for r in spec.rows if r.verdict == "fail")
    assert sorted(verdicts["failed"].to_list()[0].split()) == failed
