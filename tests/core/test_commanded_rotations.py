"""A session's commanded rotations: read from the file as a list or one string, written back,
refused in one line when an item is not an axis and an angle."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.core.errors import PipelineError
from pipeline.core.session import Session, dumps_session, load_session_file, parse_rotations


def test_a_list_and_a_string_read_alike_and_round_trip(tmp_path: Path) -> None:
    listed = tmp_path / "a.toml"
    listed.write_text('commanded_rotations = ["X+90", " y-180", "Z+45.5"]\n')
    text = tmp_path / "b.toml"
    text.write_text('[session]\ncommanded_rotations = "X+90, Y-180, Z+45.5"\n')
    a, b = load_session_file(listed), load_session_file(text)
    assert a.commanded_rotations == "X+90, y-180, Z+45.5"
    assert parse_rotations(a.commanded_rotations, "a") == parse_rotations(
        b.commanded_rotations or "", "b") == ((0, 90.0), (1, -180.0), (2, 45.5))
    again = tmp_path / "c.toml"
    again.write_text(dumps_session(Session(commanded_rotations=b.commanded_rotations)))
    assert load_session_file(again) == b
    assert Session.from_metadata(b.to_metadata()) == b


@pytest.mark.parametrize("value, item", [('["X+90", "W+90"]', "item 2 'W+90'"),
                                         ('"X+90, X"', "item 2 'X'"),
                                         ('"Z+nan"', "item 1 'Z+nan'")])
def test_a_bad_item_is_named(tmp_path: Path, value: str, item: str) -> None:
    path = tmp_path / "s.toml"
    path.write_text(f"commanded_rotations = {value}\n")
    with pytest.raises(PipelineError) as err:
        load_session_file(path)
    assert str(err.value).startswith(f"{path}: commanded_rotations: {item}: expected a body axis")


def test_not_a_list_of_strings_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text("commanded_rotations = [90, 180]\n")
    with pytest.raises(PipelineError, match="key commanded_rotations: expected a list"):
        load_session_file(path)
