# ruff: noqa: E501  (the standard ROS 2 definitions are kept verbatim, long lines included)
"""ROS 2 message definitions (``ros2msg`` schema texts) of every archive channel, and the topics.

Each schema text is the full concatenated definition the way ``ros2 bag`` and mcap-ros2-support
write it: the message's own ``.msg`` text, then every dependency after a line of 80 ``=`` and a
``MSG: pkg/Type`` line. The project's own types (package ``sins_calib``) are embedded here
verbatim from ``schemas/sins_calib/msg/*.msg`` (a test keeps the two identical), so the package
works without the source tree.

Channel table: docs/design.md §3 and ``schemas/README.md``.
"""

from __future__ import annotations

from pipeline.core.errors import ArchiveError
from pipeline.core.vocabulary import (
    CONTROL_RATE_TOPIC,
    IMU_DATA_TOPIC,
    IMU_STATUS_TOPIC,
    IMU_TEMPERATURE_TOPIC,
    INGEST_LOG_TOPIC,
    METHODS,
    MODES,
    attitude_error_topic,
    attitude_topic,
    gyro_bias_topic,
    velocity_topic,
)

SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
PROFILE = "ros2"
_SEPARATOR = "=" * 80

# --- standard ROS 2 definitions (ros2/rcl_interfaces, ros2/common_interfaces) ----------------

_TIME = """\
# This message communicates ROS Time defined here:
# https://design.ros2.org/articles/clock_and_time.html

# The seconds component, valid over all int32 values.
int32 sec

# The nanoseconds component, valid in the range [0, 1e9), to be added to the seconds component.
# e.g.
# The time -1.7 seconds is represented as {sec: -2, nanosec: 3e8}
# The time 1.7 seconds is represented as {sec: 1, nanosec: 7e8}
uint32 nanosec
"""

_HEADER = """\
# Standard metadata for higher-level stamped data types.
# This is generally used to communicate timestamped data
# in a particular coordinate frame.

# Two-integer timestamp that is expressed as seconds and nanoseconds.
builtin_interfaces/Time stamp

# Transform frame with which this data is associated.
string frame_id
"""

_QUATERNION = """\
# This represents an orientation in free space in quaternion form.

float64 x 0
float64 y 0
float64 z 0
float64 w 1
"""

_VECTOR3 = """\
# This represents a vector in free space.

# This is semantically different than a point.
# A vector is always anchored at the origin.
# When a transform is applied to a vector, only the rotational component is applied.

float64 x
float64 y
float64 z
"""

_IMU = """\
# This is a message to hold data from an IMU (Inertial Measurement Unit)
#
# Accelerations should be in m/s^2 (not in g's), and rotational velocity should be in rad/sec
#
# If the covariance of the measurement is known, it should be filled in (if all you know is the
# variance of each measurement, e.g. from the datasheet, just put those along the diagonal)
# A covariance matrix of all zeros will be interpreted as "covariance unknown", and to use the
# data a covariance will have to be assumed or gotten from some other source
#
# If you have no estimate for one of the data elements (e.g. your IMU doesn't produce an
# orientation estimate), please set element 0 of the associated covariance matrix to -1
# If you are interpreting this message, please check for a value of -1 in the first element of each
# covariance matrix, and disregard the associated estimate.

std_msgs/Header header

geometry_msgs/Quaternion orientation
float64[9] orientation_covariance # Row major about x, y, z axes

geometry_msgs/Vector3 angular_velocity
float64[9] angular_velocity_covariance # Row major about x, y, z axes

geometry_msgs/Vector3 linear_acceleration
float64[9] linear_acceleration_covariance # Row major x, y z
"""

_TEMPERATURE = """\
# Single temperature reading.

std_msgs/Header header # timestamp is the time the temperature was measured
                             # frame_id is the location of the temperature reading

float64 temperature     # Measurement of the Temperature in Degrees Celsius.

float64 variance        # 0 is interpreted as variance unknown.
"""

_QUATERNION_STAMPED = """\
# This represents an orientation with reference coordinate frame and timestamp.

std_msgs/Header header
Quaternion quaternion
"""

_VECTOR3_STAMPED = """\
# This represents a Vector3 with reference coordinate frame and timestamp

# Note that this follows vector semantics with it always anchored at the origin,
# so the rotational elements of a transform are the only parts applied when transforming.

std_msgs/Header header
Vector3 vector
"""

_LOG = """\
##
## Severity level constants
##
## These logging levels follow the Python Standard
## https://docs.python.org/3/library/logging.html#logging-levels
## And are implemented in rcutils as well
## https://github.com/ros2/rcutils/blob/35f29850064e0c33a4063cbc947ebbfeada11dba/include/rcutils/logging.h#L164-L172
## This leaves space for other standard logging levels to be inserted in the middle in the future,
## as well as custom user defined levels.
## Since there are several other logging enumeration standard for different implementations,
## other logging implementations may need to provide level mappings to match their internal implementations.
##

# Debug is for pedantic information, which is useful when debugging issues.
byte DEBUG=10

# Info is the standard informational level and is used to report expected
# information.
byte INFO=20

# Warning is for information that may potentially cause issues or possibly unexpected
# behavior.
byte WARN=30

# Error is for information that this node cannot resolve.
byte ERROR=40

# Information about a impending node shutdown.
byte FATAL=50

##
## Fields
##

# Timestamp when this message was generated by the node.
builtin_interfaces/Time stamp

# Corresponding log level, see above definitions.
uint8 level

# The name representing the logger this message came from.
string name

# The full log message.
string msg

# The file the message came from.
string file

# The function the message came from.
string function

# The line in the file the message came from.
uint32 line
"""

# --- the project's own types: identical to schemas/sins_calib/msg/*.msg ---------------------

IMU_STATUS_MSG = """\
# Status word of the inertial unit over a span of samples during which it did not change.
# One message per span; the stamp is the end of the first sample interval of the span
# (unit time, plus the session's start_utc where known).
#
# status bits (docs/formats.md §1): 0-2 gyro X/Y/Z valid, 3-5 accelerometer X/Y/Z valid,
# 8 built-in test failed; the other bits are 0. Axes are the body frame of the case:
# X right, Y forward (longitudinal), Z up.

builtin_interfaces/Time stamp

# The unit's status word, constant over the span.
uint16 status

# Unit sequence counters (u32, wrapping at 2^32) of the first and last sample of the span.
uint32 sequence_first
uint32 sequence_last

# Number of samples in the span actually present in the archive (gaps excluded).
uint32 sample_count
"""

GYRO_BIAS_ESTIMATE_MSG = """\
# Running estimate of the gyro biases of a stationary strapdown unit.
#
# Body frame of the unit's case (RFU): X right, Y forward (longitudinal axis), Z up.
# The bias is the gyro error beta = measured - true angular rate, in deg/h.
# header.stamp is the time the estimate refers to (end of its averaging window);
# header.frame_id is the body frame name.

std_msgs/Header header

# Estimator: "controlled", "traditional" or "direct".
string method

# Bias estimate along body X, Y, Z [deg/h].
float64[3] bias_dph

# 1-sigma uncertainty of bias_dph along body X, Y, Z [deg/h].
float64[3] sigma_dph

# Averaging or fit window, seconds of record time (0 at the start of the first sample).
float64 window_start_s
float64 window_end_s

# Gains of the controlled loop (docs/method.md §2): K1 [1/s] velocity damping,
# K2 [1/m] (rad/s per m/s) level control, K3 [1/s] heading control. 0 where not used.
float64 k1_per_s
float64 k2_per_m
float64 k3_per_s
"""

#: Own message files, path relative to the repository's schemas/ directory -> text.
OWN_MSG_FILES = {
    "sins_calib/msg/ImuStatus.msg": IMU_STATUS_MSG,
    "sins_calib/msg/GyroBiasEstimate.msg": GYRO_BIAS_ESTIMATE_MSG,
}

IMU = "sensor_msgs/msg/Imu"
TEMPERATURE = "sensor_msgs/msg/Temperature"
LOG = "rcl_interfaces/msg/Log"
QUATERNION_STAMPED = "geometry_msgs/msg/QuaternionStamped"
VECTOR3_STAMPED = "geometry_msgs/msg/Vector3Stamped"
IMU_STATUS = "sins_calib/msg/ImuStatus"
GYRO_BIAS_ESTIMATE = "sins_calib/msg/GyroBiasEstimate"

#: Each definition's own text and its direct dependencies ("pkg/Type" as written in MSG: lines).
_DEFINITIONS: dict[str, tuple[str, tuple[str, ...]]] = {
    "builtin_interfaces/Time": (_TIME, ()),
    "std_msgs/Header": (_HEADER, ("builtin_interfaces/Time",)),
    "geometry_msgs/Quaternion": (_QUATERNION, ()),
    "geometry_msgs/Vector3": (_VECTOR3, ()),
    "sensor_msgs/Imu": (
        _IMU,
        ("std_msgs/Header", "geometry_msgs/Quaternion", "geometry_msgs/Vector3"),
    ),
    "sensor_msgs/Temperature": (_TEMPERATURE, ("std_msgs/Header",)),
    "geometry_msgs/QuaternionStamped": (
        _QUATERNION_STAMPED,
        ("std_msgs/Header", "geometry_msgs/Quaternion"),
    ),
    "geometry_msgs/Vector3Stamped": (
        _VECTOR3_STAMPED,
        ("std_msgs/Header", "geometry_msgs/Vector3"),
    ),
    "rcl_interfaces/Log": (_LOG, ("builtin_interfaces/Time",)),
    "sins_calib/ImuStatus": (IMU_STATUS_MSG, ("builtin_interfaces/Time",)),
    "sins_calib/GyroBiasEstimate": (GYRO_BIAS_ESTIMATE_MSG, ("std_msgs/Header",)),
}


def _short(schema_name: str) -> str:
    pkg, *_, msg = schema_name.split("/")
    return f"{pkg}/{msg}"


def _dependencies(short_name: str) -> list[str]:
    """Every dependency of a definition, depth first, each once, in first-use order."""
    out: list[str] = []

    def visit(name: str) -> None:
        for dep in _DEFINITIONS[name][1]:
            if dep not in out:
                out.append(dep)
                visit(dep)

    visit(short_name)
    return out


def schema_text(schema_name: str) -> str:
    """The full concatenated ``ros2msg`` definition of ``schema_name`` (sensor_msgs/msg/Imu)."""
    short = _short(schema_name)
    if short not in _DEFINITIONS:
        raise ArchiveError(f"no ros2msg definition for schema {schema_name!r}; known: {SCHEMAS}")
    parts = [_DEFINITIONS[short][0]]
    for dep in _dependencies(short):
        parts.append(f"{_SEPARATOR}\nMSG: {dep}\n{_DEFINITIONS[dep][0]}")
    return "\n".join(parts)


#: Schema names of every archive channel type.
SCHEMAS = (
    IMU,
    TEMPERATURE,
    LOG,
    QUATERNION_STAMPED,
    VECTOR3_STAMPED,
    IMU_STATUS,
    GYRO_BIAS_ESTIMATE,
)

#: topic -> schema name (docs/design.md §3.1 channel table, with <mode> and <method> expanded);
#: the topic names are the vocabulary's (:mod:`pipeline.core.vocabulary`).
TOPICS: dict[str, str] = {
    IMU_DATA_TOPIC: IMU,
    IMU_TEMPERATURE_TOPIC: TEMPERATURE,
    IMU_STATUS_TOPIC: IMU_STATUS,
    INGEST_LOG_TOPIC: LOG,
    **{attitude_topic(mode): QUATERNION_STAMPED for mode in MODES},
    **{velocity_topic(mode): VECTOR3_STAMPED for mode in MODES},
    **{attitude_error_topic(mode): VECTOR3_STAMPED for mode in MODES},
    CONTROL_RATE_TOPIC: VECTOR3_STAMPED,
    **{gyro_bias_topic(method): GYRO_BIAS_ESTIMATE for method in METHODS},
}

#: Body frame name used as header.frame_id of body-frame messages; ENU for navigation-frame ones.
FRAME_BODY = "imu_rfu"
FRAME_NAV = "enu"


def schema_for_topic(topic: str) -> str:
    """The schema name of a topic of the channel table; ArchiveError for an unknown topic."""
    try:
        return TOPICS[topic]
    except KeyError:
        raise ArchiveError(
            f"topic {topic!r} is not in the archive channel table (schemas/README.md)"
        ) from None
