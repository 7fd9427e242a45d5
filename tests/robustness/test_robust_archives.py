"""Archives that are not ours or are damaged (issue 8): each gives one clear error line.

The foreign files are written with the mcap library's own ``Writer`` (not the project's
writer), so they are what another tool could hand us: valid MCAP that lacks ``/imu/data``, has
``/imu/data`` in another schema or encoding, or has its IMU messages out of time order; plus one
of our own archives cut in half. Every case is checked through the API (ArchiveError) and
through the CLI (``pipeline process`` and ``pipeline inspect``): non-zero exit code, exactly one
line on stderr naming the file, no traceback.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from pipeline.archive import codec
from pipeline.archive import schemas as sch
from pipeline.archive.reader import read_imu_record
from pipeline.cli.app import main
from pipeline.core.errors import ArchiveError, PipelineError
from pipeline.core.session import Session
from pipeline.ingest.stage import ingest
from pipeline.sim.config import SimConfig
from pipeline.sim.encode import write_bin
from pipeline.sim.record import simulate_record

REPO = Path(__file__).resolve().parents[2]
SESSION = {"latitude_deg": "55.75", "heading_ref_deg": "0.0", "height_m": "156.0",
           "rate_hz": "100.0"}
N = 500


def _mcap(path: Path, build) -> Path:
    """Write ``path`` with the mcap library's Writer; ``build(writer)`` adds the content."""
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2", library="someone-else/1.0")
        build(w)
        w.add_metadata("session", SESSION)
        w.finish()
    with open(path, "rb") as fh:  # a valid MCAP by the library's own reader
        assert make_reader(fh).get_summary() is not None
    return path


def _imu_payloads(t_ns: np.ndarray) -> np.ndarray:
    rate = np.tile([0.0, 4.1e-5, 6.0e-5], (t_ns.size, 1))
    acc = np.tile([0.0, 0.0, 9.815], (t_ns.size, 1))
    return codec.encode_imu(t_ns, rate, acc)


def foreign_no_imu(path: Path) -> Path:
    def build(w: Writer) -> None:
        sid = w.register_schema("Pose", "jsonschema", b'{"type": "object"}')
        cid = w.register_channel("/pose", "json", sid)
        for k in range(20):
            w.add_message(cid, log_time=k * 10**7, publish_time=k * 10**7,
                          data=json.dumps({"x": k}).encode())
    return _mcap(path, build)


def foreign_json_imu(path: Path) -> Path:
    """/imu/data under the right name, but JSON: a schema name alone must not be trusted."""
    def build(w: Writer) -> None:
        sid = w.register_schema(sch.IMU, "jsonschema", b'{"type": "object"}')
        cid = w.register_channel("/imu/data", "json", sid)
        for k in range(N):
            w.add_message(cid, log_time=(k + 1) * 10**7, publish_time=(k + 1) * 10**7,
                          data=json.dumps({"angular_velocity": [0, 0, k]}).encode().ljust(40))
    return _mcap(path, build)


def foreign_vector_imu(path: Path) -> Path:
    def build(w: Writer) -> None:
        sid = w.register_schema(sch.VECTOR3_STAMPED, "ros2msg",
                                sch.schema_text(sch.VECTOR3_STAMPED).encode())
        cid = w.register_channel("/imu/data", "cdr", sid)
        t = (np.arange(N) + 1) * 10**7
        for k, payload in enumerate(codec.encode_vector3_stamped(t, np.ones((N, 3)))):
            w.add_message(cid, log_time=int(t[k]), publish_time=int(t[k]), data=bytes(payload))
    return _mcap(path, build)


def foreign_unordered(path: Path) -> Path:
    """Our IMU type and encoding, but log times shuffled (a merge gone wrong)."""
    def build(w: Writer) -> None:
        sid = w.register_schema(sch.IMU, "ros2msg", sch.schema_text(sch.IMU).encode())
        cid = w.register_channel("/imu/data", "cdr", sid)
        t = (np.arange(N) + 1) * 10**7
        order = np.random.default_rng(0).permutation(N)
        payloads = _imu_payloads(t)
        for k in order.tolist():
            w.add_message(cid, log_time=int(t[k]), publish_time=int(t[k]),
                          data=bytes(payloads[k]), sequence=k)
    return _mcap(path, build)


@pytest.fixture(scope="module")
def own_archive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("own")
    rec, _ = simulate_record(SimConfig(duration_s=30.0))
    write_bin(rec, d / "u.bin")
    ingest(d / "u.bin", d / "u.mcap",
           session=Session(latitude_deg=55.75, heading_ref_deg=0.0, height_m=156.0))
    return d / "u.mcap"


def truncated(own: Path, path: Path) -> Path:
    data = own.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return path


CASES = {
    "truncated": (None, r"truncated MCAP file"),
    "no_imu": (foreign_no_imu, r"no channel /imu/data \(channels: /pose\)"),
    "json_imu": (foreign_json_imu, r"/imu/data has message encoding 'json'"),
    "vector_imu": (foreign_vector_imu, r"/imu/data has schema 'geometry_msgs/msg/Vector3Stamped'"),
    "unordered": (foreign_unordered, r"/imu/data: log times not strictly increasing"),
}


@pytest.fixture(scope="module")
def bad_archives(own_archive: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("bad")
    out = {}
    for name, (make, _pattern) in CASES.items():
        path = d / f"{name}.mcap"
        out[name] = truncated(own_archive, path) if make is None else make(path)
    return out


@pytest.mark.parametrize("case", list(CASES))
def test_reader_raises_archive_error(bad_archives: dict[str, Path], case: str) -> None:
    with pytest.raises(ArchiveError, match=CASES[case][1]) as info:
        read_imu_record(bad_archives[case])
    assert str(info.value).startswith(str(bad_archives[case]))


def _cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    with pytest.raises(SystemExit) as info:
        main(argv)
    return int(info.value.code or 0), capsys.readouterr().err


@pytest.mark.parametrize("case", list(CASES))
def test_cli_process_one_line_error(bad_archives: dict[str, Path], case: str, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "p.mcap"
    code, err = _cli(["process", str(bad_archives[case]), "-o", str(out)], capsys)
    assert code != 0
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pipeline: error: "), err
    assert str(bad_archives[case]) in lines[0] and "Traceback" not in err
    assert not out.exists() and list(tmp_path.iterdir()) == []  # nothing left behind


@pytest.mark.parametrize("case", list(CASES))
def test_cli_inspect_one_line_error(bad_archives: dict[str, Path], case: str,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    code, err = _cli(["inspect", str(bad_archives[case])], capsys)
    assert code != 0
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pipeline: error: "), err
    assert str(bad_archives[case]) in lines[0] and "Traceback" not in err


def test_cli_in_a_real_process_prints_no_traceback(bad_archives: dict[str, Path]) -> None:
    """The same through the interpreter: exit code 2 (PipelineError), one stderr line."""
    res = subprocess.run([sys.executable, "-m", "pipeline", "process",
                          str(bad_archives["truncated"]), "-o", str(bad_archives["truncated"])
                          + ".out.mcap"], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert res.returncode == PipelineError.exit_code
    assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr, res.stderr
    assert "truncated MCAP file" in res.stderr


def test_a_foreign_but_proper_imu_archive_reads(tmp_path: Path) -> None:
    """The mcap library's Writer repeats Schema and Channel records inside its chunks; the fast
    reader must still find the fixed-size IMU messages (it refused them as 'varying size')."""
    t = (np.arange(N) + 1) * 10**7

    def build(w: Writer) -> None:
        sid = w.register_schema(sch.IMU, "ros2msg", sch.schema_text(sch.IMU).encode())
        cid = w.register_channel("/imu/data", "cdr", sid)
        for k, payload in enumerate(_imu_payloads(t)):
            w.add_message(cid, log_time=int(t[k]), publish_time=int(t[k]), data=bytes(payload),
                          sequence=k)

    rec, session = read_imu_record(_mcap(tmp_path / "ok.mcap", build))
    assert len(rec) == N and session.latitude_deg == 55.75
    np.testing.assert_array_equal(rec.sequence, np.arange(N))
    # mean rates x the period (rate_hz 100 in the session): exact products of the stored doubles
    np.testing.assert_array_equal(rec.dtheta_rad, np.tile([0.0, 4.1e-5, 6.0e-5], (N, 1)) * 0.01)
    np.testing.assert_array_equal(rec.dv_mps[:, 2], np.full(N, 9.815 * 0.01))
