"""`pipeline fleet`: the page rendered by real headless Chromium holds the numbers of --json,
its plots decode as PNG, and a bad table is one line on stderr. Real CLI in subprocesses on a
synthetic fleet with two units whose sessions scatter more than their 1 sigma and one outlier."""

from __future__ import annotations

import base64
import json
import subprocess
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from support.browser import PageText, chromium_dom
from support.cli_subprocess import pipeline_cli

from pipeline.fleet.synthetic import synthetic_fleet

SPEC = """\
[spec]
name = "FOG class B"
method = "traditional"
[limits]
gyro_bias_abs_dph = 1.0
gyro_bias_sigma_dph = 0.05
gyro_arw_dpsh = 0.02
"""


def _cli(*args: str) -> subprocess.CompletedProcess:
    return pipeline_cli(*args, timeout_s=300)


@pytest.fixture(scope="module")
def fleet(tmp_path_factory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("fleet_page")
    turn_on = np.zeros(30)
    turn_on[[4, 9]] = 0.3  # ten times the traditional 1 sigma
    table = synthetic_fleet(30, 6, seed=12, turn_on_dph=turn_on)
    table = table.with_columns(
        pl.when(pl.col("serial") == "SN-00020").then(pl.col("gyro_arw_x_dpsh") * 3)
        .otherwise(pl.col("gyro_arw_x_dpsh")))
    path = tmp / "fleet.parquet"
    table.write_parquet(path)
    (tmp / "spec.toml").write_text(SPEC)
    return path, tmp / "spec.toml"


def test_page_in_chromium_shows_the_json_numbers(fleet, tmp_path) -> None:
    table, spec = fleet
    html = tmp_path / "fleet.html"
    proc = _cli("fleet", str(table), "-o", str(html), "--spec", str(spec), "--json")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    flagged = {r["serial"] for r in result["repeatability"]
               if r["flagged"] and r["method"] == "traditional"}
    assert flagged == {"SN-00004", "SN-00009"}
    outliers = {(r["serial"], r["quantity"]) for r in result["outliers"]}
    assert ("SN-00020", "gyro_arw_x_dpsh") in outliers
    assert result["spec"]["sessions"]["PASS"] + result["spec"]["sessions"]["FAIL"] == 180
    parsed = PageText()
    parsed.feed(chromium_dom(html))
    text = parsed.text
    assert "Fleet report" in text and "30 serials, 180 sessions" in text
    for r in result["repeatability"]:
        if r["method"] == "traditional" and r["serial"] in flagged:
            assert f"{r['std_dph']:.4f}" in text and f"{r['std_lo_dph']:.4f}" in text
    z = next(r["robust_z"] for r in result["outliers"]
             if (r["serial"], r["quantity"]) == ("SN-00020", "gyro_arw_x_dpsh"))
    assert f"{z:+.1f}" in text
    c = result["spec"]["latest_session_per_serial"]
    assert f"{c['PASS']} / {c['FAIL']} / {c['INCOMPLETE']}" in text
    assert len(parsed.images) >= 4
    for src in parsed.images:
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_table_is_one_line_and_no_page(tmp_path) -> None:
    bad = tmp_path / "fleet.parquet"
    bad.write_text("not parquet")
    proc = _cli("fleet", str(bad), "-o", str(tmp_path / "x.html"))
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and str(bad) in proc.stderr
    assert not (tmp_path / "x.html").exists()
