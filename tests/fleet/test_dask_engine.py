"""`pipeline batch --engine dask` on a real Dask LocalCluster of two worker processes (one per
module): rows identical to the local engine's, and a worker process killed (SIGKILL) in the
middle of a unit's task: once, the unit is run again and its row is as without the kill; twice,
it becomes an error row and the exit code says so. No mocks: the CLI runs in a subprocess as a
client of the cluster, the test finds the worker executing the unit and kills its process."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import dask
import polars as pl
import pytest
from distributed import Client, LocalCluster

from pipeline.engines import ALLOWED_WORKER_DEATHS
from pipeline.simulate import SimConfig, simulate_to_file

SESSION = """\
serial = "SN-D"
latitude_deg = 55.75
longitude_deg = 37.62
height_m = 156.0
heading_ref_deg = 0.0
"""
PATH_COLUMNS = ("processed", "rrd", "passport")


@pytest.fixture(scope="module")
def cluster():
    with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_WORKER_DEATHS}):
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                          dashboard_address=None) as lc, Client(lc) as client:
            yield lc.scheduler_address, client


@pytest.fixture(scope="module")
def dumps(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("dask_units")
    # d0 200 s (a few seconds of work); d1, the unit whose worker is killed, 600 s so that its
    # task is still running when the test has found the worker and the retry has started.
    for i, duration_s in enumerate((200.0, 600.0)):
        simulate_to_file(SimConfig(duration_s=duration_s, seed=70 + i), tmp / f"d{i}.bin")
    (tmp / "stand.toml").write_text(SESSION)
    return tmp


def _batch_cmd(dumps: Path, out: Path, *engine: str) -> list[str]:
    return [sys.executable, "-m", "pipeline", "batch", str(dumps), "-o", str(out), "--session",
            str(dumps / "stand.toml"), *engine]


def _rows(fleet: Path) -> pl.DataFrame:
    return pl.read_parquet(fleet).drop(PATH_COLUMNS)


def _executing(client: Client) -> dict[str, list[str]]:
    def keys(dask_worker) -> list[str]:
        return [str(ts.key) for ts in dask_worker.state.executing]

    return client.run(keys, on_error="ignore")  # a worker that just died answers nothing


def _kill_worker_running(client: Client, unit: str, proc: subprocess.Popen) -> None:
    """SIGKILL the worker process that is executing ``unit``'s task (waits until one is)."""
    deadline = time.monotonic() + 400
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        for addr, keys in _executing(client).items():
            if any(k.startswith(f"unit-{unit}-") for k in keys):
                time.sleep(0.5)  # well inside the task: it lasts seconds
                pid = client.run(os.getpid, workers=[addr], on_error="ignore").get(addr)
                if pid is not None:
                    os.kill(pid, signal.SIGKILL)
                    return
        time.sleep(0.1)
    raise AssertionError(f"{unit} never ran")


def _wait_workers(client: Client, n: int) -> None:
    client.wait_for_workers(n, timeout=60)


def test_dask_rows_identical_to_local(cluster, dumps, tmp_path) -> None:
    address, _ = cluster
    local = subprocess.run(_batch_cmd(dumps, tmp_path / "local", "--engine", "local"),
                           capture_output=True, text=True, timeout=600)
    assert local.returncode == 0, local.stderr
    remote = subprocess.run(
        _batch_cmd(dumps, tmp_path / "dask", "--engine", "dask", "--scheduler", address),
        capture_output=True, text=True, timeout=600)
    assert remote.returncode == 0, remote.stderr
    a, b = _rows(tmp_path / "local" / "fleet.parquet"), _rows(tmp_path / "dask" / "fleet.parquet")
    assert a.height == 2 and (a["status"] == "ok").all()
    assert a.equals(b)  # row for row, every estimate to the bit
    assert "[2/2]" in remote.stderr


def test_worker_killed_once_the_unit_is_retried(cluster, dumps, tmp_path) -> None:
    address, client = cluster
    _wait_workers(client, 2)
    reference = subprocess.run(_batch_cmd(dumps, tmp_path / "ref", "--engine", "local"),
                               capture_output=True, text=True, timeout=600)
    assert reference.returncode == 0, reference.stderr
    proc = subprocess.Popen(
        _batch_cmd(dumps, tmp_path / "out", "--engine", "dask", "--scheduler", address),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _kill_worker_running(client, "d1", proc)
    stdout, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 0, stderr
    rows = _rows(tmp_path / "out" / "fleet.parquet")
    assert (rows["status"] == "ok").all()
    assert rows.equals(_rows(tmp_path / "ref" / "fleet.parquet"))


def test_worker_killed_twice_gives_an_error_row_and_exit_1(cluster, dumps, tmp_path) -> None:
    address, client = cluster
    _wait_workers(client, 2)
    proc = subprocess.Popen(
        _batch_cmd(dumps, tmp_path / "out", "--engine", "dask", "--scheduler", address),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _kill_worker_running(client, "d1", proc)
    _kill_worker_running(client, "d1", proc)
    stdout, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 1, stderr
    rows = {Path(r["input"]).name: r for r in _rows(tmp_path / "out" / "fleet.parquet")
            .iter_rows(named=True)}
    assert rows["d0.bin"]["status"] == "ok"
    assert rows["d1.bin"]["status"] == "error"
    assert "failed twice" in rows["d1.bin"]["error"] and "KilledWorker" in rows["d1.bin"]["error"]
    assert "1 of 2 input(s) of this batch failed" in stderr
