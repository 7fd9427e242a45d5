"""Property-based tests of the vendor text reader on hostile input (issue 8).

Properties:

* any bytes, and any soup of text-export pieces: the reader terminates and raises nothing but
  PipelineError;
* a valid export with one data line damaged (random text, the other separator, a field too many
  or too few, a non-number, NaN/inf, a non-UTF-8 byte): either the file still reads (the damage
  happened to be a valid line) or the error names that line;
* mixed decimal marks in a ';' file read as the same numbers (',' and '.' are unambiguous there);
* a file without its header row is refused, naming the line taken for the header.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.core.errors import DumpFormatError, PipelineError
from pipeline.ingest.text import decode_text

SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

HEADER = ["time_s", "gyro_x_dps", "gyro_y_dps", "gyro_z_dps",
          "acc_x_mps2", "acc_y_mps2", "acc_z_mps2", "temp_c"]
META = ["# unit: BINS-TEK", "# serial: 0173", "# rate_hz: 100", "# latitude_deg: 55.7558"]
N_ROWS = 12


def _rows(sep: str, decimal: str) -> list[list[str]]:
    """N_ROWS data rows of exactly known values as text fields (t = 0.01 k s)."""
    rows = []
    for k in range(1, N_ROWS + 1):
        vals = [f"{0.01 * k:.2f}", f"{1e-4 * k:.6f}", "0.004167", f"{-3e-3 + 1e-5 * k:.6f}",
                "0.0012", "-0.0009", f"{9.8155 + 1e-4 * k:.4f}", "31.25"]
        rows.append([v.replace(".", decimal) for v in vals])
    return rows


def _export(rows: list[list[str]], sep: str, header: bool = True) -> list[str]:
    lines = list(META)
    if header:
        lines.append(sep.join(HEADER))
    lines += [sep.join(r) for r in rows]
    return lines


FORMS = st.sampled_from([(";", ","), (";", "."), (",", ".")])


# --- any input -------------------------------------------------------------------------------

_TEXT_PIECES = st.one_of(
    st.sampled_from(["#", "# rate_hz: ", "# rate_hz: 0", "# rate_hz: -1", "# key", ";", ",",
                     "\n", "\r\n", "\n\n", "time_s", ";".join(HEADER), ",".join(HEADER),
                     "0,01", "1e400", "nan", "-inf", "0.02", "\ufeff", "\x00"]),
    st.text(max_size=20),
    st.binary(max_size=8).map(lambda b: b.decode("latin-1")),
)


@SETTINGS
@given(raw=st.one_of(
    st.binary(max_size=2000),
    st.lists(_TEXT_PIECES, max_size=60).map(lambda p: "".join(p).encode("utf-8")),
    st.lists(st.binary(max_size=30), max_size=20).map(
        lambda p: (";".join(HEADER) + "\n").encode() + b"\n".join(p)),
))
def test_any_input_gives_a_record_or_a_pipeline_error(raw: bytes) -> None:
    try:
        rec, diag, _session = decode_text(raw, name="fuzz.csv")
    except PipelineError as exc:
        assert str(exc).startswith("fuzz.csv: ")
        return
    assert len(rec) >= 1
    assert np.isfinite(rec.dtheta_rad).all() and np.isfinite(rec.dv_mps).all()
    assert (np.diff(rec.time_s) > 0).all()


# --- one damaged line ------------------------------------------------------------------------


def _damage(draw, fields: list[str], sep: str, decimal: str) -> tuple[str, bytes | None]:
    """One damaged version of a data line: (text, or None and the raw bytes)."""
    other = "," if sep == ";" else ";"
    kind = draw(st.sampled_from(["random", "separator", "extra", "missing", "word", "nonfinite",
                                 "non_utf8", "empty_field"]))
    line = sep.join(fields)
    j = draw(st.integers(0, len(fields) - 1))
    if kind == "random":
        return draw(st.text(alphabet=st.characters(codec="utf-8", exclude_characters="\n\r"),
                            min_size=1, max_size=40)), None
    if kind == "separator":
        return line.replace(sep, other), None
    if kind == "extra":
        return line + sep + "1" + decimal + "5", None
    if kind == "missing":
        return sep.join(fields[:j] + fields[j + 1:]), None
    if kind == "word":
        return sep.join(fields[:j] + [draw(st.sampled_from(["abc", "1.2.3", "--1", "0x10", "1e",
                                                             "", " "]))] + fields[j + 1:]), None
    if kind == "nonfinite":
        bad = draw(st.sampled_from(["nan", "NaN", "inf", "-inf", "1e400"]))
        return sep.join(fields[:j] + [bad] + fields[j + 1:]), None
    if kind == "empty_field":
        return sep.join(fields[:j] + [""] + fields[j + 1:]), None
    pos = draw(st.integers(0, len(line)))
    bad_byte = draw(st.sampled_from([b"\xff", b"\xc3", b"\x80", b"\xed\xa0\x80"]))
    return "", line[:pos].encode() + bad_byte + line[pos:].encode()


@st.composite
def damaged_export(draw):
    sep, decimal = draw(FORMS)
    rows = _rows(sep, decimal)
    lines = _export(rows, sep)
    i = draw(st.integers(0, N_ROWS - 1))
    text, raw_line = _damage(draw, rows[i], sep, decimal)
    at = len(META) + 1 + i  # index in ``lines``
    encoded = [ln.encode() for ln in lines]
    encoded[at] = raw_line if raw_line is not None else text.encode()
    return b"\n".join(encoded) + b"\n", at + 1, encoded[at]


@SETTINGS
@given(case=damaged_export())
def test_a_damaged_line_is_named_or_harmless(case) -> None:
    raw, line_no, damaged = case
    try:
        rec, _diag, _session = decode_text(raw, name="d.csv")
    except DumpFormatError as exc:
        assert re.search(rf"\bline {line_no}\b", str(exc)), f"{exc} (damaged line {line_no}: " \
                                                           f"{damaged!r})"
        return
    # it still read: the damaged line must have been blank or still a valid, increasing row
    assert len(rec) in (N_ROWS, N_ROWS - 1)
    assert np.isfinite(rec.dtheta_rad).all() and np.isfinite(rec.dv_mps).all()


# --- mixed decimal marks, missing header -----------------------------------------------------


@SETTINGS
@given(mask=st.lists(st.booleans(), min_size=N_ROWS * 8, max_size=N_ROWS * 8))
def test_mixed_decimal_marks_in_a_semicolon_file_read_the_same(mask: list[bool]) -> None:
    clean = _rows(";", ".")
    mixed = [[v.replace(".", ",") if m else v for v, m in zip(r, mask[8 * i: 8 * i + 8],
                                                              strict=True)]
             for i, r in enumerate(clean)]
    a, _, _ = decode_text(("\n".join(_export(clean, ";")) + "\n").encode(), name="a.csv")
    b, _, _ = decode_text(("\n".join(_export(mixed, ";")) + "\n").encode(), name="b.csv")
    np.testing.assert_array_equal(a.time_s, b.time_s)
    np.testing.assert_array_equal(a.dtheta_rad, b.dtheta_rad)
    np.testing.assert_array_equal(a.dv_mps, b.dv_mps)
    np.testing.assert_array_equal(a.temperature_c, b.temperature_c)


@pytest.mark.parametrize("sep,decimal", [(";", ","), (",", ".")])
def test_missing_header_row_is_refused_naming_the_line(sep: str, decimal: str) -> None:
    raw = ("\n".join(_export(_rows(sep, decimal), sep, header=False)) + "\n").encode()
    first_data_line = len(META) + 1
    with pytest.raises(DumpFormatError,
                       match=rf"m\.csv: line {first_data_line}: header row lacks column"):
        decode_text(raw, name="m.csv")
    body_only = ("\n".join(sep.join(r) for r in _rows(sep, decimal)) + "\n").encode()
    with pytest.raises(DumpFormatError, match=r"m\.csv: line 1: header row lacks column"):
        decode_text(body_only, name="m.csv")


def test_clean_export_reads_exactly() -> None:
    """The base file of the properties above reads to its known values (deg/s -> rad x T)."""
    for sep, decimal in ((";", ","), (";", "."), (",", ".")):
        rec, diag, session = decode_text(("\n".join(_export(_rows(sep, decimal), sep)) + "\n")
                                         .encode(), name="c.csv")
        k = np.arange(1, N_ROWS + 1)
        np.testing.assert_allclose(rec.time_s, 0.01 * k, rtol=0, atol=1e-15)
        # gyro x = 1e-4 k deg/s over T = 0.01 s (rate_hz 100 in the header)
        np.testing.assert_allclose(rec.dtheta_rad[:, 0], np.deg2rad(1e-4 * k) * 0.01, rtol=1e-15)
        assert session.rate_hz == 100.0 and diag.faults == []
