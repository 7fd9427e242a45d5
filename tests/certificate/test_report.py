"""`pipeline report` end to end: the page rendered by headless Chromium, the PDF read back with
pypdf, spec pass and fail with the exit code, JSON. The values asserted are the archive's own
metadata (what the page must show), the simulated truth, and the site's closed forms."""

from __future__ import annotations

import json
import math
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from support.browser import PageText, chromium_dom
from support.cli_subprocess import pipeline_cli

from pipeline.archive.metadata.processing import sigma_dominant_key
from pipeline.core.units import DPH_PER_RADPS
from pipeline.nav.earth import RATE_RADPS, gravity_mps2


def _cli(*args: str) -> subprocess.CompletedProcess:
    return pipeline_cli(*args, timeout_s=300)


def _metadata(path: Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as fh:
        return {m.name: dict(m.metadata) for m in make_reader(fh).iter_metadata()}


@pytest.fixture(scope="module")
def page(processed, tmp_path_factory) -> tuple[Path, Path, str]:
    out = tmp_path_factory.mktemp("page")
    html, pdf = out / "unit.html", out / "unit.pdf"
    proc = _cli("report", str(processed), "-o", str(html), "--pdf", str(pdf),
                "--target-sigma-dph", "0.05")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    return html, pdf, chromium_dom(html)


def test_chromium_renders_the_certificate_with_the_archive_numbers(page, processed) -> None:
    _html, _pdf, dom = page
    parsed = PageText()
    parsed.feed(dom)
    text = parsed.text
    meta = _metadata(processed)
    assert "Calibration certificate: FOG-T s/n SN-0007" in text
    assert meta["session"]["source_sha256"] in text
    assert "2026-03-04T05:06:07Z" in text
    # procedure and its revision as the session file gave them; the operator it left out
    assert meta["session"]["procedure"] == "TP-17" and "operator" not in meta["session"]
    assert "test procedure TP-17 rev. C" in text
    # every estimate as the archive holds it, to the 4 decimals the page prints
    for method in ("controlled", "traditional", "direct"):
        rec = meta[f"gyro_bias.{method}"]
        for axis in "xyz":
            b, s = float(rec[f"{axis}_dph"]), float(rec[f"sigma_{axis}_dph"])
            assert f"{b:+.4f} ± {s:.4f}" in text, (method, axis)
    # the term that dominates each 1 sigma, as process wrote it into the processing record
    assert "The term that dominates each 1 sigma." in text
    for method in ("controlled", "traditional", "direct"):
        terms = [meta["processing"][sigma_dominant_key(method, a)] for a in "xyz"]
        assert f"{method} {' '.join(terms)}" in text, (method, terms)
    # the site's closed forms: WGS-84 normal gravity and the Earth rate's split at 55.75 deg
    lat = math.radians(55.75)
    assert f"{float(gravity_mps2(lat, 156.0)):.5f} m/s^2" in text
    assert f"{RATE_RADPS * math.cos(lat) * DPH_PER_RADPS:.4f}" in text
    # the ingest faults the simulator injected: one CRC error, one duplicate
    assert "frames corrupted 1" in text and "duplicates dropped 1" in text
    # the IEEE 952 table shows the archive's noise record: a resolved term with its interval,
    # an unresolved one as an upper bound only, never as a number that looks measured
    noise = meta["noise"]
    assert noise["gyro_arw_x_dpsh_resolved"] == "true"
    arw = [float(noise[f"gyro_arw_x_dpsh{k}"]) for k in ("", "_lo", "_hi")]
    assert f"{arw[0]:.3g} ({arw[1]:.3g} .. {arw[2]:.3g})" in text
    bounds = [k[: -len("_resolved")] for k, v in noise.items()
              if k.endswith("_resolved") and v == "false"]
    assert bounds, "a 300 s record cannot resolve every term"
    for key in bounds:
        assert f"< {float(noise[key]):.3g} (upper bound)" in text, key
    # the fit's taus, terms and chi-square per axis (issue 29), as the noise record holds them
    for sensor in ("gyro", "accel"):
        for a in "xyz":
            chi2, dof = float(noise[f"{sensor}_fit_chi2_dof_{a}"]), noise[f"{sensor}_fit_dof_{a}"]
            verdict = "fits" if noise[f"{sensor}_fit_ok_{a}"] == "true" else "does not fit"
            assert f"{chi2:.2f} ({int(float(dof))} dof): {verdict}" in text, (sensor, a)
            tau_max = float(noise[f"{sensor}_fit_tau_max_s_{a}"])
            assert tau_max == float(noise["max_tau_s"])
            assert f"{float(noise[f'{sensor}_fit_tau_min_s_{a}']):.3g} .. {tau_max:.3g} s" in text
    # what the archive lacks is said, never a NaN
    assert "operator not available in this archive" in text
    assert not re.search(r"\bnan\b", text, re.IGNORECASE)
    # five figures, embedded (no network, no file beside the page)
    assert len(parsed.images) == 5
    assert all(src.startswith("data:image/png;base64,") for src in parsed.images)
    assert "http://" not in dom.replace("http://www.w3.org", "")


def test_pdf_reads_back_with_the_same_content(page, processed) -> None:
    from pypdf import PdfReader

    _html, pdf, _dom = page
    reader = PdfReader(pdf)
    assert len(reader.pages) >= 2
    text = re.sub(r"\s+", " ", " ".join(p.extract_text() for p in reader.pages))
    assert "Calibration certificate: FOG-T s/n SN-0007" in text
    rec = _metadata(processed)["gyro_bias.traditional"]
    assert f"{float(rec['x_dph']):+.4f}" in text
    assert "Data sufficiency" in text and "Pass / fail" in text


def _spec(tmp_path: Path, limits: dict[str, float]) -> Path:
    body = "\n".join(f"{k} = {v!r}" for k, v in limits.items())
    path = tmp_path / "spec.toml"
    path.write_text(f'[spec]\nname = "test"\nmethod = "traditional"\n[limits]\n{body}\n')
    return path


def test_spec_pass_and_fail_with_exit_code(processed, tmp_path) -> None:
    rec = _metadata(processed)["gyro_bias.traditional"]
    bias = np.array([float(rec[f"{a}_dph"]) for a in "xyz"])
    sigma = np.array([float(rec[f"sigma_{a}_dph"]) for a in "xyz"])
    # limits just above the archive's values pass ...
    ok = _spec(tmp_path, {"gyro_bias_abs_dph": float(np.abs(bias).max()) + 0.01,
                          "gyro_bias_sigma_dph": float(sigma.max()) * 1.01})
    proc = _cli("report", str(processed), "-o", str(tmp_path / "ok.html"), "--spec", str(ok),
                "--json")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["spec"]["verdict"] == "PASS"
    # --json prints the noise record's keys as numbers and booleans
    noise = _metadata(processed)["noise"]
    assert result["gyro_arw_y_dpsh"] == float(noise["gyro_arw_y_dpsh"])
    assert result["max_tau_s"] == float(noise["max_tau_s"])
    assert result["gyro_arw_y_dpsh_resolved"] is True
    assert result["gyro_fit_ok_x"] is (noise["gyro_fit_ok_x"] == "true")
    assert result["gyro_fit_chi2_dof_x"] == float(noise["gyro_fit_chi2_dof_x"])
    assert result["accel_fit_terms_z"] == noise["accel_fit_terms_z"]
    margins = {(r["key"], r["axis"]): r["margin"] for r in result["spec"]["rows"]}
    assert margins["gyro_bias_abs_dph", "x"] == pytest.approx(
        float(np.abs(bias).max()) + 0.01 - abs(bias[0]))
    # ... one just under the largest |bias| fails on that axis only, exit code 3
    worst = int(np.argmax(np.abs(bias)))
    bad = _spec(tmp_path, {"gyro_bias_abs_dph": float(np.abs(bias).max()) - 0.01})
    proc = _cli("report", str(processed), "-o", str(tmp_path / "bad.html"), "--spec", str(bad),
                "--json")
    assert proc.returncode == 3, proc.stderr
    assert proc.stderr.count("\n") == 1 and "FAIL" in proc.stderr
    rows = json.loads(proc.stdout)["spec"]["rows"]
    assert [r["axis"] for r in rows if r["verdict"] == "fail"] == ["xyz"[worst]]
    assert "FAIL against test" in (tmp_path / "bad.html").read_text()


def test_report_refuses_a_raw_archive_and_bad_options(processed, tmp_path) -> None:
    raw = processed.with_name("unit-7.mcap")
    proc = _cli("report", str(raw), "-o", str(tmp_path / "r.html"))
    assert proc.returncode == 2 and "not a processed archive" in proc.stderr
    assert proc.stderr.count("\n") == 1
    proc = _cli("report", str(processed), "-o", str(tmp_path / "r.html"),
                "--target-sigma-dph", "-1")
    assert proc.returncode == 2 and "--target-sigma-dph" in proc.stderr
    assert not (tmp_path / "r.html").exists()


def test_thin_keeps_every_peak() -> None:
    from pipeline.certificate.plots import thin

    t = np.arange(100_000) * 0.1
    y = np.sin(t / 50.0)
    y[12_345] = 7.0  # one spike among 100,000 samples
    tt, yy = thin(t, y, 1000)
    assert len(tt) <= 1000
    assert yy.max() == 7.0 and yy.min() == pytest.approx(y.min(), abs=1e-12)
