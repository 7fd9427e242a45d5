"""Fixtures of the archive tests."""

from __future__ import annotations

import pytest
from support.archive_samples import Truth, write_sample_archive


@pytest.fixture(scope="session")
def sample_archive(tmp_path_factory: pytest.TempPathFactory) -> Truth:
    return write_sample_archive(tmp_path_factory.mktemp("archive") / "sample.mcap")
