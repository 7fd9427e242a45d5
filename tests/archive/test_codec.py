"""Bulk CDR codec against mcap-ros2-support's own encoder and decoder, byte for byte."""

from __future__ import annotations

import numpy as np
import pytest
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

from pipeline.archive import codec
from pipeline.archive import schemas as sch
from pipeline.core.errors import ArchiveError
from pipeline.core.vocabulary import LogLevel

# Stamps across the int32 seconds range, with odd nanoseconds (split into sec/nanosec exactly).
STAMPS_NS = np.array([0, 1, 999_999_999, 10_000_000, 1_296_724_500_123_456_789, 2**31 * 10**9 - 1])
N = len(STAMPS_NS)
RNG = np.random.default_rng(20240603)


def _xyz(v):
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _stamp(ns):
    return {"sec": int(ns // 10**9), "nanosec": int(ns % 10**9)}


def _header(ns, frame_id):
    return {"stamp": _stamp(ns), "frame_id": frame_id}


def _ros_encoder(schema_name):
    return serialize_dynamic(schema_name, sch.schema_text(schema_name))[schema_name]


def _ros_decoder(schema_name):
    return generate_dynamic(schema_name, sch.schema_text(schema_name))[schema_name]


def _cases(frame_id):
    """(schema, our (N, size) buffer, list of mcap_ros2 message dicts) for every fixed type."""
    w, f = RNG.normal(0, 1e-3, (N, 3)), RNG.normal(0, 9.8, (N, 3))
    cov_w, cov_f = RNG.random(9), RNG.random((N, 9))
    temp = RNG.normal(30, 5, N)
    vec, quat = RNG.normal(size=(N, 3)), RNG.normal(size=(N, 4))
    bias, sigma = RNG.normal(size=(N, 3)), RNG.random((N, 3))
    win0, win1, k = RNG.random(N), RNG.random(N) + 1, RNG.random((3, N))
    status = RNG.integers(0, 2**9, N)
    seq_first = RNG.integers(0, 2**32, N)
    seq_last, count = RNG.integers(0, 2**32, N), RNG.integers(0, 2**32, N)
    imu = [
        {
            "header": _header(t, frame_id),
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
            "orientation_covariance": [-1.0] + [0.0] * 8,
            "angular_velocity": _xyz(w[i]),
            "angular_velocity_covariance": [float(c) for c in cov_w],
            "linear_acceleration": _xyz(f[i]),
            "linear_acceleration_covariance": [float(c) for c in cov_f[i]],
        }
        for i, t in enumerate(STAMPS_NS)
    ]
    return [
        (
            sch.IMU,
            codec.encode_imu(
                STAMPS_NS,
                w,
                f,
                frame_id=frame_id,
                angular_velocity_covariance=cov_w,
                linear_acceleration_covariance=cov_f,
            ),
            imu,
        ),
        (
            sch.TEMPERATURE,
            codec.encode_temperature(STAMPS_NS, temp, variance_c2=0.25, frame_id=frame_id),
            [
                {"header": _header(t, frame_id), "temperature": float(temp[i]), "variance": 0.25}
                for i, t in enumerate(STAMPS_NS)
            ],
        ),
        (
            sch.VECTOR3_STAMPED,
            codec.encode_vector3_stamped(STAMPS_NS, vec, frame_id=frame_id),
            [
                {"header": _header(t, frame_id), "vector": _xyz(vec[i])}
                for i, t in enumerate(STAMPS_NS)
            ],
        ),
        (
            sch.QUATERNION_STAMPED,
            codec.encode_quaternion_stamped(STAMPS_NS, quat, frame_id=frame_id),
            [
                {
                    "header": _header(t, frame_id),
                    "quaternion": dict(zip("xyzw", map(float, quat[i]), strict=True)),
                }
                for i, t in enumerate(STAMPS_NS)
            ],
        ),
        (
            sch.GYRO_BIAS_ESTIMATE,
            codec.encode_gyro_bias_estimate(
                STAMPS_NS,
                bias,
                sigma,
                method="trad" + frame_id,  # a second string of another length
                window_start_s=win0,
                window_end_s=win1,
                k1_per_s=k[0],
                k2_per_m=k[1],
                k3_per_s=k[2],
                frame_id=frame_id,
            ),
            [
                {
                    "header": _header(t, frame_id),
                    "method": "trad" + frame_id,
                    "bias_dph": [float(b) for b in bias[i]],
                    "sigma_dph": [float(s) for s in sigma[i]],
                    "window_start_s": float(win0[i]),
                    "window_end_s": float(win1[i]),
                    "k1_per_s": float(k[0, i]),
                    "k2_per_m": float(k[1, i]),
                    "k3_per_s": float(k[2, i]),
                }
                for i, t in enumerate(STAMPS_NS)
            ],
        ),
        (
            sch.IMU_STATUS,
            codec.encode_imu_status(STAMPS_NS, status, seq_first, seq_last, count),
            [
                {
                    "stamp": _stamp(t),
                    "status": int(status[i]),
                    "sequence_first": int(seq_first[i]),
                    "sequence_last": int(seq_last[i]),
                    "sample_count": int(count[i]),
                }
                for i, t in enumerate(STAMPS_NS)
            ],
        ),
    ]


# frame_id lengths 0..8 move every later field through all alignment phases (mod 8).
@pytest.mark.parametrize(
    "frame_id", ["", "b", "ab", "imu", "imu_", "imu_r", "imu_rf", "imu_rfu", "enu_rfu_"]
)
def test_fixed_encoders_match_mcap_ros2_byte_for_byte(frame_id):
    for schema_name, ours, messages in _cases(frame_id):
        encode = _ros_encoder(schema_name)
        assert ours.dtype == np.uint8 and ours.shape[0] == N
        for i, message in enumerate(messages):
            ref = encode(message)
            assert bytes(ours[i]) == ref, f"{schema_name} message {i} frame_id={frame_id!r}"


@pytest.mark.parametrize("frame_id", ["", "imu", "imu_rfu"])
def test_decoders_read_mcap_ros2_bytes_to_the_same_values(frame_id):
    for schema_name, _ours, messages in _cases(frame_id):
        encode, decode_ref = _ros_encoder(schema_name), _ros_decoder(schema_name)
        buf = np.frombuffer(b"".join(encode(m) for m in messages), dtype=np.uint8).reshape(N, -1)
        cols = codec.decode(schema_name, buf)
        np.testing.assert_array_equal(cols["stamp_ns"], STAMPS_NS)
        for i, message in enumerate(messages):
            ref = decode_ref(encode(message))  # mcap_ros2's view of the same bytes
            if schema_name == sch.IMU:
                assert cols["frame_id"] == ref.header.frame_id
                w = ref.angular_velocity
                assert tuple(cols["angular_velocity"][i]) == (w.x, w.y, w.z)
                a = ref.linear_acceleration
                assert tuple(cols["linear_acceleration"][i]) == (a.x, a.y, a.z)
                assert list(cols["linear_acceleration_covariance"][i]) == list(
                    ref.linear_acceleration_covariance
                )
                assert cols["orientation_covariance"][i][0] == -1.0
                q = ref.orientation
                assert tuple(cols["orientation"][i]) == (q.x, q.y, q.z, q.w)
            elif schema_name == sch.TEMPERATURE:
                assert cols["temperature"][i] == ref.temperature
                assert cols["variance"][i] == ref.variance
            elif schema_name == sch.VECTOR3_STAMPED:
                v = ref.vector
                assert tuple(cols["vector"][i]) == (v.x, v.y, v.z)
            elif schema_name == sch.QUATERNION_STAMPED:
                q = ref.quaternion
                assert tuple(cols["quaternion"][i]) == (q.x, q.y, q.z, q.w)
            elif schema_name == sch.GYRO_BIAS_ESTIMATE:
                assert cols["method"] == ref.method
                assert list(cols["bias_dph"][i]) == list(ref.bias_dph)
                assert list(cols["sigma_dph"][i]) == list(ref.sigma_dph)
                for key in ("window_start_s", "window_end_s", "k1_per_s", "k2_per_m", "k3_per_s"):
                    assert cols[key][i] == getattr(ref, key)
            elif schema_name == sch.IMU_STATUS:
                for key in ("status", "sequence_first", "sequence_last", "sample_count"):
                    assert cols[key][i] == getattr(ref, key)


def test_log_encoder_and_decoder_match_mcap_ros2():
    encode, decode_ref = _ros_encoder(sch.LOG), _ros_decoder(sch.LOG)
    entries = [
        (0, "ingest", "", "", "", 0),
        (
            1_500_000_007,
            "ingest",
            "CRC error at byte 5200 (seq 100..101)",
            "unit.bin",
            "crc_error",
            0,
        ),
        (3, "ingest", "bad number 'x' in column gyro_x_dps", "unit.csv", "bad_value", 117),
        (4, "ingest", "température ≠ ASCII", "δ.bin", "gap", 2**32 - 1),  # UTF-8 multibyte
    ]
    for t, name, msg, file, function, line in entries:
        ours = codec.encode_log(
            t, level=LogLevel.WARN, name=name, msg=msg, file=file, function=function, line=line
        )
        ref_msg = {
            "stamp": _stamp(t),
            "level": 30,
            "name": name,
            "msg": msg,
            "file": file,
            "function": function,
            "line": line,
        }
        assert ours == encode(ref_msg)
        back = codec.decode_one(sch.LOG, ours)
        assert (
            back["stamp_ns"],
            back["name"],
            back["msg"],
            back["file"],
            back["function"],
            back["line"],
            back["level"],
        ) == (t, name, msg, file, function, line, 30)
        ref = decode_ref(ours)
        assert (ref.msg, ref.line) == (msg, line)


def test_decode_rejects_foreign_bytes():
    buf = codec.encode_vector3_stamped(STAMPS_NS, np.zeros((N, 3)), frame_id="enu")
    big_endian = buf.copy()
    big_endian[:, 1] = 0  # encapsulation kind 0 = CDR big-endian: not what we write
    with pytest.raises(ArchiveError, match="little-endian CDR"):
        codec.decode(sch.VECTOR3_STAMPED, big_endian)
    with pytest.raises(ArchiveError, match="bytes"):
        codec.decode(sch.IMU, buf)  # a Vector3Stamped buffer is too short for an Imu layout
    mixed = np.concatenate(
        [buf[:1], codec.encode_vector3_stamped(STAMPS_NS[:1], np.zeros((1, 3)), frame_id="ned")]
    )
    with pytest.raises(ArchiveError, match="not constant"):
        codec.decode(sch.VECTOR3_STAMPED, mixed)
