"""Headless Chromium for the page tests (certificate and fleet): the DOM a real browser builds
from a page, and the visible text and image sources of that DOM. On CI Chromium must be there
(.ci/run installs it); elsewhere a machine without it skips these tests."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


class PageText(HTMLParser):
    """Visible text of a DOM (not style or script), and the ``<img>`` sources."""

    def __init__(self) -> None:
        super().__init__()
        self.parts: list[str] = []
        self.images: list[str] = []
        self._skip = 0

    def handle_starttag(self, tag, attrs):
        if tag in ("style", "script"):
            self._skip += 1
        if tag == "img":
            self.images.append(dict(attrs).get("src", ""))

    def handle_endtag(self, tag):
        if tag in ("style", "script"):
            self._skip -= 1

    def handle_data(self, data):
        if not self._skip:
            self.parts.append(data)

    @property
    def text(self) -> str:
        """The visible text with every run of white space as one blank."""
        return re.sub(r"\s+", " ", " ".join(self.parts))


def chromium_dom(html: Path) -> str:
    """The DOM headless Chromium builds from ``html`` (a file), after its scripts ran."""
    if CHROMIUM is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed on CI (.ci/run installs it)")
        pytest.skip("chromium not installed")
    proc = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu",
                           "--disable-dev-shm-usage", "--dump-dom", html.resolve().as_uri()],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout
