"""`pipeline batch --engine dask` on a real Dask cluster of two worker processes, no mocks:
the CLI runs in a subprocess, either as a client of the module's LocalCluster (``--scheduler``)
or starting its own (no ``--scheduler``). Its rows are identical to the local engine's, row for
row; the fleet table is written once, at the end; a worker process killed (SIGKILL) in the
middle of a unit's task once means the unit is run again and its row is as without the kill,
twice means an error row and exit code 1.

Time: the local engine's reference rows are made once for the module, every unit is a 200 s
record (the shortest the three estimators take, a few seconds of work), and the tests that
need a cluster share one (its workers stay warm between tests: imports and the numba cache are
paid once)."""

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
from distributed import Client
from support.cli_subprocess import pipeline_cli

from pipeline.batch.engines import ALLOWED_WORKER_DEATHS, DASK_CONFIG, local_cluster
from pipeline.sim.config import SimConfig
from pipeline.sim.stage import simulate_to_file

SESSION = """\
serial = "SN-D"
latitude_deg = 55.75
longitude_deg = 37.62
height_m = 156.0
heading_ref_deg = 0.0
"""
PATH_COLUMNS = ("processed", "rrd", "passport")
#: 60 s levelling + 60 s control + free flight for the traditional fit: a few seconds per unit.
DURATION_S = 200.0
UNITS = ("d0.bin", "d1.bin")  # d1 is the unit whose worker is killed


@pytest.fixture(scope="module")
def cluster():
    """The engine's own local cluster of two worker processes (as the CLI starts it without
    --scheduler), shared by the module's tests."""
    with dask.config.set(DASK_CONFIG):
        lc, client = local_cluster(2)
        with lc, client:
            yield lc.scheduler_address, client


@pytest.fixture(scope="module")
def dumps(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("dask_units")
    for i, name in enumerate(UNITS):
        simulate_to_file(SimConfig(duration_s=DURATION_S, seed=70 + i), tmp / name)
    (tmp / "stand.toml").write_text(SESSION)
    return tmp


def _batch_cmd(spec: Path | str, out: Path, dumps: Path, *engine: str) -> list[str]:
    return [sys.executable, "-m", "pipeline", "batch", str(spec), "-o", str(out), "--session",
            str(dumps / "stand.toml"), *engine]


def _rows(fleet: Path) -> pl.DataFrame:
    return pl.read_parquet(fleet).drop(PATH_COLUMNS)


@pytest.fixture(scope="module")
def local_rows(dumps, tmp_path_factory) -> pl.DataFrame:
    """The local engine's rows of the two units: the reference of every dask test (one
    worker: one process start and import instead of two, for two units of seconds)."""
    out = tmp_path_factory.mktemp("local")
    proc = pipeline_cli("batch", dumps, "-o", str(out), "--session",
                        str(dumps / "stand.toml"), "--engine", "local", "--jobs", "1")
    assert proc.returncode == 0, proc.stderr
    rows = _rows(out / "fleet.parquet")
    assert rows.height == 2 and (rows["status"] == "ok").all()
    return rows


def _executing(client: Client) -> dict[str, list[str]]:
    def keys(dask_worker) -> list[str]:
        return [str(ts.key) for ts in dask_worker.state.executing]

    return client.run(keys, on_error="ignore")  # a worker that just died answers nothing


def _kill_worker_running(client: Client, unit: str, proc: subprocess.Popen) -> None:
    """SIGKILL the worker process that is executing ``unit``'s task (waits until one is).

    Polled every 0.05 s; a unit's task lasts seconds (a worker that was restarted imports the
    pipeline first), so the kill lands inside it."""
    deadline = time.monotonic() + 400
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        for addr, keys in _executing(client).items():
            if any(k.startswith(f"unit-{unit}-") for k in keys):
                pid = client.run(os.getpid, workers=[addr], on_error="ignore").get(addr)
                if pid is not None:
                    os.kill(pid, signal.SIGKILL)
                    return
        time.sleep(0.05)
    raise AssertionError(f"{unit} never ran")


def test_cluster_workers_start_without_the_nanny_malloc_setting(cluster) -> None:
    """The workers of the engine's local cluster: no MALLOC_TRIM_THRESHOLD_ (it makes every
    large array a fresh mmap: 13x the page faults, pipeline/batch/engines.py), no profiler, one
    thread, a worker death survived once."""
    address, client = cluster

    def settings() -> tuple:
        import dask

        return (os.environ.get("MALLOC_TRIM_THRESHOLD_"), os.environ.get("OMP_NUM_THREADS"),
                dask.config.get("distributed.worker.profile.enabled"))

    assert set(client.run(settings).values()) == {(None, "1", False)}
    assert set(client.nthreads().values()) == {1}
    assert client.run_on_scheduler(
        lambda dask_scheduler: dask_scheduler.allowed_failures) == ALLOWED_WORKER_DEATHS


def test_dask_rows_identical_to_local(cluster, dumps, local_rows, tmp_path) -> None:
    address, _ = cluster
    remote = subprocess.run(
        _batch_cmd(dumps, tmp_path / "dask", dumps, "--engine", "dask", "--scheduler",
                   address),
        capture_output=True, text=True, timeout=600)
    assert remote.returncode == 0, remote.stderr
    assert _rows(tmp_path / "dask" / "fleet.parquet").equals(local_rows)  # every bit
    assert "[2/2]" in remote.stderr


def test_dask_without_scheduler_starts_its_own_cluster(dumps, local_rows, tmp_path) -> None:
    """No --scheduler: the CLI starts a LocalCluster of --jobs worker processes for the batch.
    A bad input beside the two units gives an error row and exit code 1; the table appears
    once, complete, after every unit's outputs (polled while the batch runs)."""
    inputs = tmp_path / "in"
    inputs.mkdir()
    for name in UNITS:
        for suffix in ("", ".session.toml"):
            (inputs / f"{name}{suffix}").write_bytes((dumps / f"{name}{suffix}").read_bytes())
    (inputs / "bad.bin").write_bytes(bytes(range(256)) * 12)  # no sync word: no frame at all
    out = tmp_path / "out"
    fleet = out / "fleet.parquet"
    stderr_path = tmp_path / "stderr.txt"
    with open(stderr_path, "w") as err:
        proc = subprocess.Popen(_batch_cmd(inputs, out, dumps, "--engine", "dask", "--jobs", "2"),
                                stdout=subprocess.DEVNULL, stderr=err, text=True)
        seen: set[tuple[int, int, int]] = set()
        deadline = time.monotonic() + 600
        while proc.poll() is None and time.monotonic() < deadline:
            try:
                st = fleet.stat()
            except FileNotFoundError:
                time.sleep(0.02)
                continue
            if not seen:  # first sight: every unit's outputs were written before the table
                assert all((out / f"{Path(n).stem}.processed.mcap").is_file() for n in UNITS)
            seen.add((st.st_ino, st.st_size, st.st_mtime_ns))
            time.sleep(0.02)
        returncode = proc.wait(timeout=60)
    stderr = stderr_path.read_text()
    assert returncode == 1, stderr
    assert "[3/3]" in stderr and "1 of 3 input(s) of this batch failed" in stderr
    final = fleet.stat()
    assert seen <= {(final.st_ino, final.st_size, final.st_mtime_ns)}  # one write, by rename
    assert not [p.name for p in out.iterdir() if p.name.endswith(".part")]
    rows = _rows(fleet)
    assert rows.height == 3
    bad = rows.filter(pl.col("input").str.ends_with("bad.bin"))
    assert bad["status"].to_list() == ["error"] and "bad.bin" in bad["error"][0]
    # The same units as the local reference, copied into another folder: equal but the input.
    good = rows.filter(pl.col("status") == "ok").drop("input")
    assert good.equals(local_rows.drop("input"))


def test_worker_killed_once_the_unit_is_retried(cluster, dumps, local_rows, tmp_path) -> None:
    address, client = cluster
    client.wait_for_workers(2, timeout=60)
    proc = subprocess.Popen(
        _batch_cmd(dumps, tmp_path / "out", dumps, "--engine", "dask", "--scheduler",
                   address),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _kill_worker_running(client, "d1", proc)
    stdout, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 0, stderr
    assert _rows(tmp_path / "out" / "fleet.parquet").equals(local_rows)


def test_worker_killed_twice_gives_an_error_row_and_exit_1(cluster, dumps, tmp_path) -> None:
    address, client = cluster
    client.wait_for_workers(2, timeout=60)
    proc = subprocess.Popen(
        _batch_cmd(dumps, tmp_path / "out", dumps, "--engine", "dask", "--scheduler",
                   address),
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
