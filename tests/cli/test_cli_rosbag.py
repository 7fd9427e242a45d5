"""ROS bags through the real command line (``python -m pipeline`` in a subprocess): the source
options of ingest, run and batch, their mistakes one line each naming the flag, and one run of
a bag to the four outputs. The bags are written by ``rosbags`` (tests/support/ros_bags.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from support.cli_subprocess import assert_inspect_shows_source, assert_one_line_error, pipeline_cli
from support.ros_bags import write_bag

from pipeline.batch.stage import find_inputs, unit_source
from pipeline.ingest.rosbag import SourceOptions
from pipeline.sim.config import SimConfig
from pipeline.sim.record import simulate_record
from pipeline.sim.stage import simulate_to_file


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> Path:
    """A ROS 1 bag, a bare ROS 2 MCAP, a rosbag2 folder with two IMU topics and a temperature
    topic (all 30 s at 100 Hz), a unit dump and a folder that is not a bag."""
    d = tmp_path_factory.mktemp("bags")
    record, _ = simulate_record(SimConfig(duration_s=30.0, seed=3))
    write_bag(d / "one.bag", "ros1", record)
    write_bag(d / "bare", "ros2-mcap", record)
    write_bag(d / "two", "ros2-sqlite3", record, extra_imu_topic="/imu2",
              temperature_topic="/temp")
    simulate_to_file(SimConfig(duration_s=5.0, seed=1), d / "u.bin")
    (d / "notes").mkdir()
    (d / "notes" / "readme.md").write_text("not a bag\n")
    return d


MISTAKES = [
    (["ingest", "{d}/one.bag", "-o", "{o}/a.mcap", "--frame", "ned"],
     ("'--frame'", "'ned'", "rfu, flu, frd")),
    (["run", "{d}/one.bag", "-o", "{o}/out", "--frame", "y,x,z"], ("'--frame'", "mirrors")),
    (["ingest", "{d}/bare.mcap", "-o", "{o}/a.mcap", "--time", "utc"],
     ("'--time'", "'utc'", "header", "log")),
    (["ingest", "{d}/two", "-o", "{o}/a.mcap"],
     ("several sensor_msgs/msg/Imu topics (/imu/data_raw, /imu2)", "choose one with --topic")),
    (["run", "{d}/two", "-o", "{o}/out", "--topic", "/nope"], ("--topic /nope: no such topic",)),
    (["ingest", "{d}/two", "-o", "{o}/a.mcap", "--topic", "/imu2", "--temperature-topic",
      "/imu2"], ("--temperature-topic /imu2: carries sensor_msgs/msg/Imu",)),
    (["ingest", "{d}/u.bin", "-o", "{o}/a.mcap", "--topic", "/imu", "--frame", "frd"],
     ("--topic, --frame frd: only for a ROS bag",)),
    (["ingest", "{d}/one.bag", "-o", "{o}/a.mcap", "--format", "ros2"], ("'--format'",)),
    (["run", "{d}/notes", "-o", "{o}/out"],
     ("notes is a directory; to run every dump in it use pipeline batch",)),
]


@pytest.mark.parametrize(("argv", "words"), MISTAKES,
                         ids=[" ".join(m[0][:1] + m[0][4:]) for m in MISTAKES])
def test_mistakes_are_one_line_naming_the_flag(argv, words, bags, tmp_path) -> None:
    assert_one_line_error([a.format(d=bags, o=tmp_path) for a in argv], *words)
    assert list(tmp_path.iterdir()) == []


def test_ingest_a_rosbag2_folder_with_its_options_and_inspect_shows_the_source(
        bags, tmp_path) -> None:
    out = tmp_path / "two.mcap"
    done = pipeline_cli("ingest", str(bags / "two"), "-o", str(out), "--topic", "/imu2",
                        "--temperature-topic", "/temp", "--time", "log", "--frame", "y,-x,z",
                        "--no-attach", "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["source_format"] == "ros2-bag"
    shown = assert_inspect_shows_source(out, "format=ros2-bag", "topic=/imu2", "time=log",
                                        "frame=y,-x,z", "attached=false",
                                        "temperature_topic=/temp")
    assert "attached (none)" in shown


def test_format_forces_the_form(bags, tmp_path) -> None:
    done = pipeline_cli("ingest", str(bags / "one.bag"), "-o", str(tmp_path / "a.mcap"),
                        "--format", "ros1-bag", "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["source_format"] == "ros1-bag"
    assert_one_line_error(["ingest", str(bags / "one.bag"), "-o", str(tmp_path / "b.mcap"),
                     "--format", "bin"], "one.bag: no valid frame")


def test_run_a_bag_writes_the_four_outputs(tmp_path) -> None:
    record, _ = simulate_record(SimConfig(duration_s=150.0, seed=7))
    bag = write_bag(tmp_path / "unit", "ros2-mcap", record)
    out = tmp_path / "out"
    done = pipeline_cli("run", str(bag), "-o", str(out), "--latitude-deg", "55.75",
                        "--heading-deg", "0", "-q")
    assert done.returncode == 0, done.stderr
    for name in ("unit.mcap", "unit.processed.mcap", "unit.rrd", "unit.passport.toml",
                 "unit.report.html"):
        assert (out / name).stat().st_size > 0, name


def test_batch_finds_bags_beside_dumps_and_passes_their_options(bags) -> None:
    found = {p.name for p in find_inputs(str(bags))}
    assert found == {"one.bag", "bare.mcap", "two", "u.bin"}
    options = SourceOptions(topic="/imu2", time="log", frame="frd", attach=False)
    assert unit_source(bags / "two", options) == options
    assert unit_source(bags / "bare.mcap", options) == options
    assert unit_source(bags / "u.bin", options) == SourceOptions(attach=False)
