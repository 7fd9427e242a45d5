"""Schema texts: own types identical to schemas/, parsable by mcap-ros2-support, topics table."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from mcap_ros2._dynamic import generate_dynamic

from pipeline.archive import schemas as sch
from pipeline.core.errors import ArchiveError

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("relpath", sorted(sch.OWN_MSG_FILES))
def test_embedded_own_types_equal_the_msg_files(relpath):
    assert (REPO / "schemas" / relpath).read_text() == sch.OWN_MSG_FILES[relpath]


def test_every_schema_parses_with_the_fields_we_encode():
    from pipeline.archive.codec import SPECS

    for name in sch.SCHEMAS:
        text = sch.schema_text(name)
        decoders = generate_dynamic(name, text)
        assert name in decoders
        # every MSG: dependency appears once, after an 80-character separator
        deps = re.findall(r"^={80}\nMSG: (\S+)$", text, flags=re.MULTILINE)
        assert len(deps) == len(set(deps)) == text.count("=" * 80)
        assert name in SPECS


def test_topics_table_matches_design_and_readme():
    readme = (REPO / "schemas" / "README.md").read_text()
    for topic, schema in sch.TOPICS.items():
        generic = re.sub(r"/nav/(free|controlled)/", "/nav/<mode>/", topic)
        generic = re.sub(r"/estimate/\w+/", "/estimate/<method>/", generic)
        if topic == "/nav/controlled/control_rate":
            generic = topic
        assert f"`{generic}` | `{schema}`" in readme, topic
    assert len(sch.TOPICS) == 4 + 3 * 2 + 1 + 3
    with pytest.raises(ArchiveError, match="not in the archive channel table"):
        sch.schema_for_topic("/imu/raw")
