"""The vocabulary and the units: the names the archive spec fixes, the status bits of the
unit's frames, and the one-way imports (names and the science core pull in no MCAP, Rerun or
CLI module)."""

import math
import subprocess
import sys

from pipeline.archive import schemas as sch
from pipeline.core import units, vocabulary
from pipeline.core.vocabulary import Method, Mode


def test_channel_table_names_are_the_specified_ones():
    assert set(sch.TOPICS) == {
        "/imu/data", "/imu/temperature", "/imu/status", "/ingest/log",
        "/nav/free/attitude", "/nav/controlled/attitude",
        "/nav/free/velocity", "/nav/controlled/velocity",
        "/nav/free/attitude_error", "/nav/controlled/attitude_error",
        "/nav/controlled/control_rate",
        "/estimate/controlled/gyro_bias", "/estimate/traditional/gyro_bias",
        "/estimate/direct/gyro_bias",
    }
    assert vocabulary.gyro_bias_record(Method.DIRECT) == "gyro_bias.direct"
    assert [str(m) for m in vocabulary.MODES] == ["free", "controlled"]  # batch order


def test_pattern_names_refuse_an_unknown_mode_or_method():
    for build, bad in ((vocabulary.attitude_topic, "fre"), (vocabulary.gyro_bias_topic, "kalman")):
        try:
            build(bad)
        except ValueError:
            continue
        raise AssertionError(f"{build.__name__}({bad!r}) built a topic")
    assert vocabulary.velocity_topic("controlled") == vocabulary.velocity_topic(Mode.CONTROLLED)


def test_status_bits_as_the_frame_format_says():
    # formats: bits 0-2 gyro X/Y/Z valid, 3-5 accelerometer X/Y/Z valid, 8 built-in test failed
    assert vocabulary.STATUS_ALL_VALID == 0x3F and vocabulary.STATUS_BIT_FAILED == 0x100
    assert vocabulary.SYNC == bytes([0xAA, 0x44])
    assert vocabulary.LogLevel.WARN == 30 and vocabulary.LogLevel.ERROR == 40  # rcl Log


def test_units_are_consistent():
    assert math.isclose(units.DPH_PER_RADPS * units.RAD_PER_DEG, units.S_PER_H, rel_tol=1e-15)
    assert math.isclose(units.ARCSEC_PER_RAD * units.RAD_PER_ARCSEC, 1.0, rel_tol=1e-15)
    assert math.isclose(units.MPS2_PER_UG * units.UG_PER_MPS2, 1.0, rel_tol=1e-15)
    # 1 deg/sqrt(h) of ARW: 1 deg/h of rate noise over 1 h of averaging -> 1/60 deg/sqrt(s)
    assert math.isclose(units.RADPSS_PER_DPSH, math.radians(1.0) / 60.0, rel_tol=1e-15)


def test_samples_in_rounds_a_half_up_whatever_the_period_s_last_digits():
    # 0.1 s at 75 Hz is 7.5 samples: up, from the exact period, from one a record's clock
    # measured (13,333.33335 us over 240 s) and from the float 1 / 75; 12.5 at 125 Hz too.
    for period_s in (1 / 75, 13_333.33335e-6, 13_333.33332e-6):
        assert units.samples_in(0.1, period_s) == 8
        assert units.samples_in(1.0, period_s) == 75
    assert units.samples_in(0.1, 1 / 125) == 13
    # Elsewhere it is round(): the float 0.1 / 0.01 is 10.000000000000002.
    for duration_s, period_s in ((0.1, 0.01), (0.1, 1 / 333), (60.0, 1 / 400), (1.0, 1 / 2000),
                                 (7.0, 0.75), (0.37, 0.1)):
        assert units.samples_in(duration_s, period_s) == round(duration_s / period_s)


def test_names_and_science_import_no_mcap_rerun_or_cli():
    code = ("import sys, pipeline.core.vocabulary, pipeline.core.units, pipeline.core.runlength, "
            "pipeline.nav.calibration; "
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
            "('mcap', 'mcap_ros2', 'rerun', 'typer') or m == 'pipeline.cli.app'); print(bad)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"
