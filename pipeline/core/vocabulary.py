"""The project's vocabulary: every name that is one of a set, written once.

Navigator modes, estimator methods, the MCAP topics of the archive (built from the mode and the
method where the channel table has a pattern), the entity paths of the Rerun recording, ingest
fault kinds and counters, log levels, the unit's status bits and the frame sync bytes. Every
other module takes these names from here; a value that is one of a set is an enum
(``StrEnum`` members compare, hash and format as their plain strings, so ``"free" == Mode.FREE``
and ``f"{Mode.FREE}"`` is ``free``).

Names only: this module imports nothing of MCAP, Rerun or the CLI (the science core
:mod:`pipeline.nav` may import it). Schema texts and the topic -> schema table stay with the
archive (:mod:`pipeline.archive.schemas`), which takes its topic names from here.
"""

from __future__ import annotations

from enum import IntEnum, IntFlag, StrEnum
from pathlib import Path

# --- modes and methods -------------------------------------------------------------------------


class Mode(StrEnum):
    """Navigator mode: free inertial, or with control angular rates (package docstring)."""

    FREE = "free"
    CONTROLLED = "controlled"


#: Modes in batch order of the navigator's result (free = 0, controlled = 1).
MODES: tuple[Mode, ...] = tuple(Mode)


class Method(StrEnum):
    """Gyro-bias estimator."""

    CONTROLLED = "controlled"
    TRADITIONAL = "traditional"
    DIRECT = "direct"


#: Methods in the order tables list them.
METHODS: tuple[Method, ...] = tuple(Method)
#: ``--passport-method`` value that picks the estimate with the smallest mean 1 sigma.
PASSPORT_AUTO = "auto"


class GapPolicy(StrEnum):
    """What the process stage does with gaps in ``/imu/data`` (``--gaps``)."""

    FILL = "fill"
    SPAN = "span"
    REFUSE = "refuse"


class KalibrBound(StrEnum):
    """Which value of each term ``pipeline noise --kalibr`` writes (``--kalibr-bound``): the
    estimate, or the upper end of its 68 % or 95 % interval."""

    ESTIMATE = "estimate"
    UPPER68 = "upper68"
    UPPER95 = "upper95"


class DumpForm(StrEnum):
    """Form of a unit dump, decided from its content."""

    BIN = "bin"
    TEXT = "text"
    PSINS = "psins"
    ROS2_MCAP = "ros2-mcap"
    ROS2_BAG = "ros2-bag"
    ROS1_BAG = "ros1-bag"
    ULOG = "ulog"
    MAT = "mat"
    #: A unit's own binary frames read as a format file's [binary] table says.
    BINARY_SPEC = "binary-spec"


class PassportMethod(StrEnum):
    """The estimate folded into the passport (``--passport-method``): PASSPORT_AUTO (the
    smallest 1 sigma) or one of METHODS (tests/cli/test_cli_mistakes.py checks they agree)."""

    AUTO = "auto"
    CONTROLLED = "controlled"
    TRADITIONAL = "traditional"
    DIRECT = "direct"


# --- the simulator's choices (pipeline simulate) ------------------------------------------------


class SimPreset(StrEnum):
    """Base configuration of the simulator (``pipeline.sim.config.PRESETS``)."""

    DEFAULT = "default"
    PAPER = "paper"
    NAVIGATION = "navigation"
    TACTICAL = "tactical"
    MEMS = "mems"


class Procedure(StrEnum):
    """Kind of calibration record (``--procedure``, session key ``procedure``): one static
    position, several positions joined by rotations, or decided from the record (AUTO)."""

    STATIC = "static"
    MULTIPOSITION = "multiposition"
    AUTO = "auto"


class SimulatedForm(StrEnum):
    """Form of a simulated dump: binary frames or the vendor text export."""

    BIN = "bin"
    CSV = "csv"


class Separator(StrEnum):
    """Column separator of the text export."""

    SEMICOLON = ";"
    COMMA = ","


class DecimalMark(StrEnum):
    """Decimal mark of the text export."""

    COMMA = ","
    POINT = "."


# --- MCAP topics (the archive's channel table) ---------------------------------------------------

IMU_DATA_TOPIC = "/imu/data"
IMU_TEMPERATURE_TOPIC = "/imu/temperature"
IMU_STATUS_TOPIC = "/imu/status"
INGEST_LOG_TOPIC = "/ingest/log"
#: Topics an ingested archive holds.
INPUT_TOPICS = (IMU_DATA_TOPIC, IMU_TEMPERATURE_TOPIC, IMU_STATUS_TOPIC, INGEST_LOG_TOPIC)

_NAV = "/nav/"
_ESTIMATE = "/estimate/"
#: Prefixes of the topics a processed archive adds (not copied when it is processed again).
DERIVED_TOPIC_PREFIXES = (_NAV, _ESTIMATE)


def attitude_topic(mode: str) -> str:
    """``/nav/<mode>/attitude`` (geometry_msgs/msg/QuaternionStamped, C_b^n)."""
    return f"{_NAV}{Mode(mode)}/attitude"


def velocity_topic(mode: str) -> str:
    """``/nav/<mode>/velocity`` (geometry_msgs/msg/Vector3Stamped, ENU m/s)."""
    return f"{_NAV}{Mode(mode)}/velocity"


def attitude_error_topic(mode: str) -> str:
    """``/nav/<mode>/attitude_error`` (geometry_msgs/msg/Vector3Stamped, Phi rad)."""
    return f"{_NAV}{Mode(mode)}/attitude_error"


#: The control angular rate of the controlled mode (geometry_msgs/msg/Vector3Stamped, rad/s).
CONTROL_RATE_TOPIC = f"{_NAV}{Mode.CONTROLLED}/control_rate"


def gyro_bias_topic(method: str) -> str:
    """``/estimate/<method>/gyro_bias`` (sins_calib/msg/GyroBiasEstimate)."""
    return f"{_ESTIMATE}{Method(method)}/gyro_bias"


# --- metadata records and attachments ------------------------------------------------------------

SESSION_RECORD = "session"
#: Where each field of the ``session`` record came from (field -> source).
SESSION_SOURCE_RECORD = "session_source"
TRUTH_RECORD = "truth"
INGEST_RECORD = "ingest"
#: The source of an archive ingested from a ROS bag: format, topic, frame, map, sha256.
SOURCE_RECORD = "source"
PROCESSING_RECORD = "processing"
#: The record's noise terms (IEEE 952) with their confidence intervals.
NOISE_RECORD = "noise"
#: The Allan deviation behind the noise record (per tau, with its 68 % band and fitted model),
#: what the certificate plots (:func:`pipeline.archive.metadata.allan_record`).
ALLAN_RECORD = "allan"
#: The unit's 24-coefficient error model from a multi-position record
#: (:mod:`pipeline.archive.metadata.error_model`).
ERROR_MODEL_RECORD = "error_model"
#: Prefix of the ``gyro_bias.<method>`` records.
GYRO_BIAS_RECORD_PREFIX = "gyro_bias."


def gyro_bias_record(method: str) -> str:
    """``gyro_bias.<method>``: the final estimate of one method."""
    return f"{GYRO_BIAS_RECORD_PREFIX}{Method(method)}"


PASSPORT_BEFORE_ATTACHMENT = "passport_before.toml"
PASSPORT_AFTER_ATTACHMENT = "passport_after.toml"
#: The calibration certificate a processed archive may carry (:mod:`pipeline.certificate`).
REPORT_ATTACHMENT = "report.html"

# --- file names ----------------------------------------------------------------------------------

#: The simulator's truth beside its dump: DUMP + this (x.bin -> x.bin.truth.json).
TRUTH_SUFFIX = ".truth.json"
#: A processed archive: the stem of its raw archive + this.
PROCESSED_SUFFIX = ".processed.mcap"
#: An operator's session file beside its dump: DUMP + this (x.bin -> x.bin.session.toml).
SESSION_SUFFIX = ".session.toml"


def sidecar_path(dump_path: Path, suffix: str) -> Path:
    """The file beside a dump named the dump's name + ``suffix`` (:data:`TRUTH_SUFFIX`,
    :data:`SESSION_SUFFIX`: x.bin -> x.bin.truth.json, x.bin.session.toml)."""
    dump_path = Path(dump_path)
    return dump_path.with_name(dump_path.name + suffix)


def truth_path_for(dump_path: Path) -> Path:
    """DUMP.truth.json beside the dump (x.bin -> x.bin.truth.json)."""
    return sidecar_path(dump_path, TRUTH_SUFFIX)


# --- body axes ---------------------------------------------------------------------------------

#: The body axes X right, Y forward, Z up, as the viewer and the reports name them.
AXES: tuple[str, ...] = ("X", "Y", "Z")
#: The same axes as metadata keys, table columns and record fields spell them (``x_dph``).
AXIS_KEYS: tuple[str, ...] = tuple(a.lower() for a in AXES)

# --- Rerun entity paths (what the recording logs and the blueprint shows) -----------------------

INGEST_LOG_ENTITY = INGEST_LOG_TOPIC
FINAL_ESTIMATES_ENTITY = "/estimates/final"
GYRO_RATE_ENTITY = "/imu/gyro_rate_dph"
SPECIFIC_FORCE_ENTITY = "/imu/specific_force_mps2"
TEMPERATURE_ENTITY = "/imu/temperature_c"
CONTROL_RATE_ENTITY = f"{CONTROL_RATE_TOPIC}_dph"
UNIT_ENTITY = "/unit"
TRUTH = "truth"


def velocity_error_entity(mode: str) -> str:
    """``/nav/<mode>/velocity_error_mps``: ENU velocity error E, N [m/s]."""
    return f"{_NAV}{Mode(mode)}/velocity_error_mps"


def attitude_error_entity(mode: str) -> str:
    """``/nav/<mode>/attitude_error_arcsec``: Phi E, N, U [arcsec]."""
    return f"{attitude_error_topic(mode)}_arcsec"


def estimate_axis_entity(axis: str) -> str:
    """``/estimate/<axis>``: every method's estimate of one body axis, and the truth."""
    return f"{_ESTIMATE}{axis}"


def estimate_entity(axis: str, method: str) -> str:
    """``/estimate/<axis>/<method>``; ``method`` may also be :data:`TRUTH` or a method name an
    archive of a later version carries."""
    return f"{estimate_axis_entity(axis)}/{method}"


def unit_entity(mode: str) -> str:
    """``/unit/<mode>``: the 3-D case of one mode."""
    return f"{UNIT_ENTITY}/{Mode(mode)}"


# --- ingest findings ---------------------------------------------------------------------------


class FaultKind(StrEnum):
    """Kind of an ingest finding (:class:`pipeline.core.model.Fault`)."""

    CRC_ERROR = "crc_error"
    RESYNC = "resync"
    GARBAGE = "garbage"
    TRUNCATED = "truncated"
    GAP = "gap"
    DUPLICATE = "duplicate"
    TIME_JUMP = "time_jump"
    INVALID_STATUS = "invalid_status"
    BIT_FAILED = "bit_failed"
    BAD_VALUE = "bad_value"
    OTHER_FRAME_TYPE = "other_frame_type"
    UNKNOWN_VERSION = "unknown_version"
    OUT_OF_ORDER = "out_of_order"
    JITTER = "jitter"
    RATE_CHANGE = "rate_change"


#: Fault kinds that cost samples or mean the data are wrong (logged as ERROR); the rest WARN.
ERROR_KINDS = frozenset({
    FaultKind.CRC_ERROR,
    FaultKind.BAD_VALUE,
    FaultKind.BIT_FAILED,
    FaultKind.TIME_JUMP,
    FaultKind.UNKNOWN_VERSION,
})


class IngestCounter(StrEnum):
    """Keys of the ``ingest`` metadata record, in the order it lists them."""

    SAMPLES = "samples"
    FRAMES_READ = "frames_read"
    FRAMES_VALID = "frames_valid"
    FRAMES_CORRUPTED = "frames_corrupted"
    RESYNCS = "resyncs"
    GAPS = "gaps"
    SAMPLES_MISSING = "samples_missing"
    DUPLICATES_DROPPED = "duplicates_dropped"
    FAULTS = "faults"
    STATUS_PROBLEMS = "status_problems"
    BAD_VALUES = "bad_values"


#: Counters of the ``ingest`` record that the fleet table reports.
FAULT_COUNTERS: tuple[IngestCounter, ...] = (
    IngestCounter.FRAMES_CORRUPTED,
    IngestCounter.RESYNCS,
    IngestCounter.GAPS,
    IngestCounter.SAMPLES_MISSING,
    IngestCounter.DUPLICATES_DROPPED,
    IngestCounter.STATUS_PROBLEMS,
    IngestCounter.BAD_VALUES,
)


class LogLevel(IntEnum):
    """Severity levels of rcl_interfaces/msg/Log (the ``/ingest/log`` messages)."""

    DEBUG = 10
    INFO = 20
    WARN = 30
    ERROR = 40
    FATAL = 50


# --- the unit's binary frames (docs/formats.md §1) ---------------------------------------------


class Status(IntFlag):
    """Bits of the unit's 16-bit status word; the other bits are 0."""

    GYRO_X_VALID = 1 << 0
    GYRO_Y_VALID = 1 << 1
    GYRO_Z_VALID = 1 << 2
    ACCEL_X_VALID = 1 << 3
    ACCEL_Y_VALID = 1 << 4
    ACCEL_Z_VALID = 1 << 5
    BIT_FAILED = 1 << 8


# Plain ints for numpy (an IntFlag operand does not keep a uint16 array's dtype).
#: Valid bits of the gyros and accelerometers, body X, Y, Z.
STATUS_GYRO_VALID = (int(Status.GYRO_X_VALID), int(Status.GYRO_Y_VALID), int(Status.GYRO_Z_VALID))
STATUS_ACCEL_VALID = (
    int(Status.ACCEL_X_VALID), int(Status.ACCEL_Y_VALID), int(Status.ACCEL_Z_VALID)
)
#: Every sensor valid bit set (0x003f): the status of a healthy sample.
STATUS_ALL_VALID = sum(STATUS_GYRO_VALID) + sum(STATUS_ACCEL_VALID)
#: Built-in test failed.
STATUS_BIT_FAILED = int(Status.BIT_FAILED)

#: The two sync bytes that start every frame (AA 44).
SYNC = b"\xaa\x44"
SYNC0, SYNC1 = SYNC[0], SYNC[1]
