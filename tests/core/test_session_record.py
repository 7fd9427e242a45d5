"""The ``session`` record read back: every field (Session.to_metadata / from_metadata), and
its text facts alone (Session.text_facts) from an archive whose numbers are damaged."""

from __future__ import annotations

from pipeline.core.session import Session

FULL = Session(unit="BINS-TEK", serial="0173", site="plant 2", latitude_deg=55.7558,
               longitude_deg=37.6173, height_m=156.0, heading_ref_deg=0.0, rate_hz=100.0,
               start_utc="2011-02-03T09:15:00Z", source_name="u.bin", source_sha256="ab" * 32,
               source_format="bin", heading_ref_sigma_deg=0.05, procedure="TP-17",
               procedure_revision="C", operator="I. Petrova")


def test_the_record_round_trips() -> None:
    assert Session.from_metadata(FULL.to_metadata()) == FULL


def test_text_facts_leave_damaged_numbers_out() -> None:
    record = FULL.to_metadata() | {"latitude_deg": "not a number"}
    facts = Session.text_facts(record)
    assert facts.serial == "0173" and facts.source_sha256 == "ab" * 32
    assert facts.start_utc == "2011-02-03T09:15:00Z" and facts.operator == "I. Petrova"
    assert facts.latitude_deg is None and facts.rate_hz is None


def test_an_earlier_versions_revision_key_is_read() -> None:
    record = {"procedure": "TP-17", "revision": "B"}
    assert Session.text_facts(record).procedure_revision == "B"
