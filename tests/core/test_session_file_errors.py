"""A session or truth file that cannot be read: one PipelineError naming the file, where the
fault is (byte or line) and what was expected, for each way such a file goes wrong."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from pipeline.core.errors import PipelineError
from pipeline.core.session import load_session_file, load_truth

# (loader, file name, content or None for a directory, fragments the one line must hold)
CASES: list[tuple[Callable[[Path], object], str, bytes | None, tuple[str, ...]]] = [
    (load_session_file, "s.toml", b"unit = \"A\"\nheight_m = =\n", ("s.toml: not valid TOML",
                                                                    "line 2")),
    (load_session_file, "s.toml", b"unit = \"\xff\"\n",
     ("s.toml: byte 8: not UTF-8 text; expected a session TOML file",)),
    (load_session_file, "s.toml", None, ("s.toml: is a directory; expected a session TOML",)),
    (load_truth, "t.json", b'{"seed": 1,,}', ("t.json: line 1: not valid JSON",
                                              "expected a truth object")),
    (load_truth, "t.json", b"[1, 2]", ("t.json: expected a JSON object at the top level",)),
    (load_truth, "t.json", b"{\n\xfe}", ("t.json: byte 2: not UTF-8 text; expected a truth JSON",)),
]


@pytest.mark.parametrize(("load", "name", "content", "expect"), CASES)
def test_unreadable_file_gives_one_line(tmp_path: Path, load: Callable[[Path], object],
                                        name: str, content: bytes | None,
                                        expect: tuple[str, ...]) -> None:
    path = tmp_path / name
    if content is None:
        path.mkdir()
    else:
        path.write_bytes(content)
    with pytest.raises(PipelineError) as err:
        load(path)
    message = str(err.value)
    assert "\n" not in message and message.startswith(str(path)), message
    for part in expect:
        assert part in message, message


def test_missing_files_are_named_with_their_kind(tmp_path: Path) -> None:
    with pytest.raises(PipelineError, match="none.toml: session file not found"):
        load_session_file(tmp_path / "none.toml")
    with pytest.raises(PipelineError, match="none.json: truth file not found"):
        load_truth(tmp_path / "none.json")
