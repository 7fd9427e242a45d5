"""Synthetic dumps of a stationary strapdown unit with known truth (the project's test oracle).

The unit is fixed to the Earth at (latitude, longitude, height) with attitude C = C_b^n from
(heading, pitch, roll) (package conventions: ENU navigation frame, RFU body frame X right,
Y forward, Z up). True body rate w^b = C^T w_ie^n, true specific force f^b = C^T (0, 0, g) with
g the WGS-84 normal gravity. Both are constant in the body frame, so the increments a real unit
reports (integrals over the interval along its own, moving, sensor axes) are exact:

    dtheta = w T        (constant rotation axis)
    dv     = f^b T      (the integrating accelerometer's increment in the sensor frame)

The navigator turns dv into the body frame at the interval start with the rotation term
dtheta x dv / 2, as it must for real data (pipeline.nav.strapdown). Sensor model on each increment:

    measured = (I + diag(scale) + misalignment) true + bias T + white noise (+ bias random walk T)
               (+ flicker T + ramp t T + temperature coefficient (temp - temp_end) T), then
               quantized (the coloured IEEE 952 terms: :mod:`pipeline.sim.noise`)

White noise per sample: angle std = ARW[rad/sqrt(s)] sqrt(T), velocity std = VRW[m/s/sqrt(s)]
sqrt(T). The truth dict carries every parameter and the effective biases a static method sees
(docs/method.md §5): bias + (scale + misalignment) w_ie^b, body X, Y, Z.
"""

from __future__ import annotations

import dataclasses
import json
import math
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.core.errors import PipelineError
from pipeline.core.fileio import atomic_output, check_output_path, sha256_file
from pipeline.core.model import ImuRecord
from pipeline.core.session import Session, default_session_path, dumps_session
from pipeline.core.units import (
    DPH_PER_RADPS,
    MPS2_PER_UG,
    MPSS_PER_MPSH,
    RADPSS_PER_DPSH,
    RATIO_PER_PPM,
    S_PER_H,
    SQRTS_PER_SQRTH,
)
from pipeline.core.vocabulary import (
    STATUS_ALL_VALID,
    STATUS_BIT_FAILED,
    SYNC,
    FaultKind,
    truth_path_for,
)
from pipeline.ingest.dumpformat import (
    CRC_SPAN,
    FRAME_DTYPE,
    FRAME_SIZE,
    FRAME_TYPE_INERTIAL,
    PAYLOAD_VERSION,
    TEMPERATURE_LSB_C,
    TEXT_COLUMNS,
)
from pipeline.nav.earth import earth_rate_enu, gravity_mps2
from pipeline.nav.rotations import dcm_from_euler
from pipeline.sim.noise import flicker_rate, quantize_increments

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]
_ZERO3: Vec3 = (0.0, 0.0, 0.0)
_ZERO33: Mat3 = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@dataclass(frozen=True)
class SimConfig:
    """Everything that defines a simulated stationary record. Units are in the field names.

    Vectors are body X (right), Y (forward), Z (up). ``gyro_misalign_rad`` and
    ``accel_misalign_rad`` are 3x3 small-angle matrices with zero diagonal: row i, column j is
    the sensitivity of axis i to the true input on axis j. Scale factors in ppm (1e-6).
    ``*_bias_rw_*`` are bias random walks (bias std after time t = value * sqrt(t)): the IEEE
    952 rate random walk K. IEEE 952 terms (:mod:`pipeline.sim.noise`; 0 = off):
    ``gyro_quantization_urad`` / ``accel_quantization_mps`` Q (dithered counter of step sqrt(6) Q),
    ``gyro_bias_instability_dph`` / ``accel_bias_instability_ug`` B (flicker between
    correlation times ``flicker_tau_min_s`` and ``flicker_tau_max_s``, 0 = the record length),
    ``gyro_rate_ramp_dphph`` / ``accel_rate_ramp_ugph`` R; ``gyro_temp_coeff_dph_per_c``: gyro
    bias per deg C of the warm-up curve's departure from ``temp_end_c`` (X, Y, Z).
    Temperature: ``temp_start_c`` -> ``temp_end_c`` exponential warm-up with time constant
    ``temp_tau_s`` plus white noise ``temp_noise_c`` (std per sample).
    ``time_start_s`` is the unit time (since power-on) at the start of the first interval;
    ``sequence_start`` the unit's sequence counter of the first sample (u32 on the wire).
    """

    duration_s: float = 900.0
    rate_hz: float = 100.0
    latitude_deg: float = 55.75
    longitude_deg: float = 37.62
    height_m: float = 156.0
    heading_deg: float = 0.0
    pitch_deg: float = 0.0
    roll_deg: float = 0.0
    gyro_bias_dph: Vec3 = (1.0, -0.8, 1.2)
    accel_bias_ug: Vec3 = (50.0, -30.0, 80.0)
    gyro_scale_ppm: Vec3 = _ZERO3
    gyro_misalign_rad: Mat3 = _ZERO33
    accel_scale_ppm: Vec3 = _ZERO3
    accel_misalign_rad: Mat3 = _ZERO33
    arw_dpsh: float = 0.01
    vrw_mpsh: float = 0.03
    gyro_bias_rw_dph_per_sqrt_h: float = 0.0
    accel_bias_rw_ug_per_sqrt_h: float = 0.0
    gyro_quantization_urad: float = 0.0
    accel_quantization_mps: float = 0.0
    gyro_bias_instability_dph: float = 0.0
    accel_bias_instability_ug: float = 0.0
    flicker_tau_min_s: float = 1.0
    flicker_tau_max_s: float = 0.0
    gyro_rate_ramp_dphph: float = 0.0
    accel_rate_ramp_ugph: float = 0.0
    gyro_temp_coeff_dph_per_c: Vec3 = _ZERO3
    temp_start_c: float = 30.0
    temp_end_c: float = 35.0
    temp_tau_s: float = 600.0
    temp_noise_c: float = 0.01
    seed: int = 1
    time_start_s: float = 12.345
    sequence_start: int = 0
    serial: str = "SIM-0001"
    unit: str = "SIM-FOG"
    start_utc: str = "2011-02-03T09:15:00Z"

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def n_samples(self) -> int:
        return int(round(self.duration_s * self.rate_hz))

    def validate(self) -> None:
        """Raise PipelineError naming the field for values the simulator cannot use."""
        def bad(name: str, expected: str) -> PipelineError:
            return PipelineError(f"simulate: {name}={getattr(self, name)!r}: expected {expected}")

        if not (self.rate_hz > 0 and math.isfinite(self.rate_hz)):
            raise bad("rate_hz", "a positive number of samples per second")
        if not (self.duration_s > 0 and math.isfinite(self.duration_s)) or self.n_samples < 1:
            raise bad("duration_s", "a positive duration holding at least one sample")
        if not -90.0 <= self.latitude_deg <= 90.0:
            raise bad("latitude_deg", "a latitude in [-90, 90] deg")
        if not -90.0 < self.pitch_deg < 90.0:
            raise bad("pitch_deg", "a pitch in (-90, 90) deg")
        for name in ("arw_dpsh", "vrw_mpsh", "gyro_bias_rw_dph_per_sqrt_h",
                     "accel_bias_rw_ug_per_sqrt_h", "temp_noise_c", "gyro_quantization_urad",
                     "accel_quantization_mps", "gyro_bias_instability_dph",
                     "accel_bias_instability_ug", "flicker_tau_max_s"):
            if not getattr(self, name) >= 0:
                raise bad(name, "a non-negative noise density")
        if not 0 <= self.sequence_start < 2**32:
            raise bad("sequence_start", "an unsigned 32-bit counter value in [0, 2^32)")
        if not self.time_start_s >= 0:
            raise bad("time_start_s", "a non-negative unit time in seconds")
        if not (self.flicker_tau_min_s > 0 and math.isfinite(self.flicker_tau_min_s)):
            raise bad("flicker_tau_min_s", "a positive correlation time in seconds")
        for name in ("gyro_rate_ramp_dphph", "accel_rate_ramp_ugph"):
            if not math.isfinite(getattr(self, name)):
                raise bad(name, "a finite rate ramp")
        if self.temp_tau_s <= 0:
            raise bad("temp_tau_s", "a positive warm-up time constant in seconds")
        for name in ("gyro_bias_dph", "accel_bias_ug", "gyro_scale_ppm", "accel_scale_ppm",
                     "gyro_temp_coeff_dph_per_c"):
            if np.shape(getattr(self, name)) != (3,):
                raise bad(name, "three numbers X, Y, Z")
        for name in ("gyro_misalign_rad", "accel_misalign_rad"):
            m = np.asarray(getattr(self, name), dtype=float)
            if m.shape != (3, 3) or np.any(np.diag(m) != 0.0):
                raise bad(name, "a 3x3 matrix with zero diagonal")
        for name in ("temp_start_c", "temp_end_c", "temp_noise_c"):
            value = getattr(self, name)
            if not abs(value) < 300:
                raise bad(name, "a temperature in deg C within the i16 range of the dump")

    def to_dict(self) -> dict:
        """JSON-able dict of every field (tuples as lists)."""
        return json.loads(json.dumps(dataclasses.asdict(self)))


#: Named configurations: "default" is the unit class of the paper (900 s), "paper" is the
#: paper's 4250 s record.
PRESETS: dict[str, SimConfig] = {
    "default": SimConfig(),
    "paper": SimConfig(duration_s=4250.0),
}


def sensor_matrix(scale_ppm: Vec3, misalign_rad: Mat3) -> np.ndarray:
    """(3, 3) I + diag(scale) + misalignment: measured = M @ true (before bias and noise)."""
    scale = np.diag(np.asarray(scale_ppm, float) * RATIO_PER_PPM)
    return np.eye(3) + scale + np.asarray(misalign_rad, float)


@dataclass(frozen=True)
class TrueKinematics:
    """The exact stationary kinematics of the unit: C_b_n (3, 3); gyro_rate_radps (3,) w_ie^b
    body [rad/s]; specific_force_mps2 (3,) f^b body [m/s^2]; gravity_mps2; dtheta_rad (3,) and
    dv_mps (3,) exact increments over one period as the sensors report them (along the moving
    sensor axes)."""

    C_b_n: np.ndarray
    gyro_rate_radps: np.ndarray
    specific_force_mps2: np.ndarray
    gravity_mps2: float
    dtheta_rad: np.ndarray
    dv_mps: np.ndarray


def true_kinematics(cfg: SimConfig) -> TrueKinematics:
    """The exact stationary kinematics of the unit (:class:`TrueKinematics`)."""
    lat = math.radians(cfg.latitude_deg)
    c_b_n = dcm_from_euler(
        math.radians(cfg.heading_deg), math.radians(cfg.pitch_deg), math.radians(cfg.roll_deg)
    )
    g = float(gravity_mps2(lat, cfg.height_m))
    w_b = c_b_n.T @ earth_rate_enu(lat)
    f_b = c_b_n.T @ np.array([0.0, 0.0, g])
    t = cfg.period_s
    dv = f_b * t
    return TrueKinematics(
        C_b_n=c_b_n,
        gyro_rate_radps=w_b,
        specific_force_mps2=f_b,
        gravity_mps2=g,
        dtheta_rad=w_b * t,
        dv_mps=dv,
    )


def _temperature_c(cfg: SimConfig, record_t_s: np.ndarray,
                   rng: np.random.Generator | None) -> np.ndarray:
    """Warm-up curve start -> end with time constant tau, plus white noise [deg C] (none
    without ``rng``)."""
    rise = cfg.temp_start_c - cfg.temp_end_c
    curve = cfg.temp_end_c + rise * np.exp(-record_t_s / cfg.temp_tau_s)
    if rng is None:
        return curve
    return curve + cfg.temp_noise_c * rng.standard_normal(len(record_t_s))


def simulate_record(cfg: SimConfig, *, bias_series: bool = False) -> tuple[ImuRecord, dict]:
    """Simulate a stationary record: float64 increments and its JSON-able truth dict.

    ``time_s`` = time_start_s + k T (k = 1..N, end of each interval), ``sequence`` =
    sequence_start + k - 1 (unwrapped int64), status all valid. Deterministic in ``cfg.seed``.
    Truth keys: "config" (every parameter), "effective_gyro_bias_dph" and
    "effective_accel_bias_ug" (body X, Y, Z; bias + (scale + misalignment) x true input),
    the true kinematics (C_b_n, rates, specific force, gravity), the record-mean of the
    bias random walks (zero when off) and of every time-varying gyro bias part
    ("gyro_bias_varying_mean_dph": walk + flicker + ramp + temperature), and "noise_terms": the
    IEEE 952 coefficients put in, in the units of the ``noise`` record. ``bias_series``: also
    "gyro_bias_series_dph" (N, 3) numpy array of that time-varying part per sample (not JSON;
    for Monte Carlo scoring against the bias over an estimate's own window).
    """
    cfg.validate()
    n = cfg.n_samples
    t = cfg.period_s
    rng = np.random.default_rng(cfg.seed)
    kin = true_kinematics(cfg)
    m_g = sensor_matrix(cfg.gyro_scale_ppm, cfg.gyro_misalign_rad)
    m_a = sensor_matrix(cfg.accel_scale_ppm, cfg.accel_misalign_rad)
    bias_g_radps = np.asarray(cfg.gyro_bias_dph, float) / DPH_PER_RADPS
    bias_a_mps2 = np.asarray(cfg.accel_bias_ug, float) * MPS2_PER_UG

    # Deterministic part, identical every sample.
    dtheta0 = m_g @ kin.dtheta_rad + bias_g_radps * t
    dv0 = m_a @ kin.dv_mps + bias_a_mps2 * t
    # Fixed draw order (gyro noise, accel noise, temperature, gyro RW, accel RW) keeps a seed's
    # record the same whichever options are zero.
    noise_g = rng.standard_normal((n, 3))
    noise_a = rng.standard_normal((n, 3))
    k = np.arange(1, n + 1, dtype=np.int64)
    record_t = k * t
    temperature = _temperature_c(cfg, record_t, rng)
    rw_g = rng.standard_normal((n, 3))
    rw_a = rng.standard_normal((n, 3))

    dtheta = np.empty((n, 3))
    dtheta[:] = dtheta0
    dtheta += noise_g * (cfg.arw_dpsh * RADPSS_PER_DPSH * math.sqrt(t))
    dv = np.empty((n, 3))
    dv[:] = dv0
    dv += noise_a * (cfg.vrw_mpsh * MPSS_PER_MPSH * math.sqrt(t))

    # Bias random walk: bias_k = sum of steps of std q sqrt(T); adds bias_k T to the increment.
    q_g = cfg.gyro_bias_rw_dph_per_sqrt_h / DPH_PER_RADPS / SQRTS_PER_SQRTH  # rad/s per sqrt(s)
    q_a = cfg.accel_bias_rw_ug_per_sqrt_h * MPS2_PER_UG / SQRTS_PER_SQRTH  # m/s^2 per sqrt(s)
    rw_mean_g = np.zeros(3)
    rw_mean_a = np.zeros(3)
    if q_g > 0:
        walk_g = np.cumsum(rw_g, axis=0) * (q_g * math.sqrt(t))
        dtheta += walk_g * t
        rw_mean_g = walk_g.mean(axis=0)
    if q_a > 0:
        walk = np.cumsum(rw_a, axis=0) * (q_a * math.sqrt(t))
        dv += walk * t
        rw_mean_a = walk.mean(axis=0)
    varying_g = walk_g if q_g > 0 else None
    varying_g = _coloured_terms(cfg, rng, record_t, dtheta, dv, varying_g)
    dtheta = quantize_increments(dtheta, cfg.gyro_quantization_urad * 1e-6, rng)
    dv = quantize_increments(dv, cfg.accel_quantization_mps, rng)

    record = ImuRecord(
        time_s=cfg.time_start_s + record_t,
        dtheta_rad=dtheta,
        dv_mps=dv,
        period_s=t,
        temperature_c=temperature,
        status=np.full(n, STATUS_ALL_VALID, dtype=np.uint16),
        sequence=cfg.sequence_start + k - 1,
    )

    w_b = kin.gyro_rate_radps
    f_b = kin.specific_force_mps2
    eff_g = bias_g_radps + (m_g - np.eye(3)) @ w_b
    eff_a = bias_a_mps2 + (m_a - np.eye(3)) @ f_b
    truth = {
        "config": cfg.to_dict(),
        "n_samples": n,
        "period_s": t,
        "effective_gyro_bias_dph": (eff_g * DPH_PER_RADPS).tolist(),
        "effective_accel_bias_ug": (eff_a / MPS2_PER_UG).tolist(),
        "gyro_bias_dph": list(map(float, cfg.gyro_bias_dph)),
        "accel_bias_ug": list(map(float, cfg.accel_bias_ug)),
        "gyro_bias_rw_mean_dph": (rw_mean_g * DPH_PER_RADPS).tolist(),
        "accel_bias_rw_mean_ug": (rw_mean_a / MPS2_PER_UG).tolist(),
        "C_b_n": kin.C_b_n.tolist(),
        "earth_rate_body_radps": w_b.tolist(),
        "specific_force_body_mps2": f_b.tolist(),
        "gravity_mps2": kin.gravity_mps2,
        "frames": "ENU navigation; body X right, Y forward, Z up",
        "gyro_bias_varying_mean_dph": (np.zeros(3) if varying_g is None
                                       else varying_g.mean(axis=0) * DPH_PER_RADPS).tolist(),
        "noise_terms": noise_truth(cfg),
    }
    if bias_series:
        truth["gyro_bias_series_dph"] = (np.zeros((n, 3)) if varying_g is None
                                         else varying_g * DPH_PER_RADPS)
    return record, truth


def noise_truth(cfg: SimConfig) -> dict[str, dict[str, float]]:
    """The IEEE 952 coefficients of ``cfg`` per sensor, named and scaled like the ``noise``
    record's keys (same for the three axes)."""
    return {
        "gyro": {"quantization_urad": cfg.gyro_quantization_urad, "arw_dpsh": cfg.arw_dpsh,
                 "bias_instability_dph": cfg.gyro_bias_instability_dph,
                 "rrw_dphpsh": cfg.gyro_bias_rw_dph_per_sqrt_h,
                 "rate_ramp_dphph": cfg.gyro_rate_ramp_dphph},
        "accel": {"quantization_mps": cfg.accel_quantization_mps, "vrw_mpsph": cfg.vrw_mpsh,
                  "bias_instability_ug": cfg.accel_bias_instability_ug,
                  "rrw_ugpsh": cfg.accel_bias_rw_ug_per_sqrt_h,
                  "rate_ramp_ugph": cfg.accel_rate_ramp_ugph},
    }


def _coloured_terms(cfg: SimConfig, rng: np.random.Generator, record_t: np.ndarray,
                    dtheta: np.ndarray, dv: np.ndarray,
                    varying_g: np.ndarray | None) -> np.ndarray | None:
    """Add flicker, ramp and temperature terms to the increments in place (drawn after every
    other draw, only when on); return the gyro's time-varying bias [rad/s] (None if none)."""
    n, t = len(record_t), cfg.period_s
    tau_max = cfg.flicker_tau_max_s or cfg.duration_s
    extra_g = np.zeros((n, 3))
    on = False
    if cfg.gyro_bias_instability_dph > 0:
        extra_g += flicker_rate(rng, n, t, cfg.gyro_bias_instability_dph / DPH_PER_RADPS,
                                cfg.flicker_tau_min_s, tau_max)
        on = True
    if cfg.accel_bias_instability_ug > 0:
        dv += flicker_rate(rng, n, t, cfg.accel_bias_instability_ug * MPS2_PER_UG,
                           cfg.flicker_tau_min_s, tau_max) * t
    mid_t = record_t - 0.5 * t  # the ramp's mean over each interval
    if cfg.gyro_rate_ramp_dphph != 0:
        extra_g += (cfg.gyro_rate_ramp_dphph / DPH_PER_RADPS / S_PER_H * mid_t)[:, None]
        on = True
    if cfg.accel_rate_ramp_ugph != 0:
        dv += (cfg.accel_rate_ramp_ugph * MPS2_PER_UG / S_PER_H * mid_t)[:, None] * t
    coeff = np.asarray(cfg.gyro_temp_coeff_dph_per_c, float) / DPH_PER_RADPS
    if np.any(coeff != 0):
        curve = _temperature_c(dataclasses.replace(cfg, temp_noise_c=0.0), record_t, None)
        extra_g += (curve - cfg.temp_end_c)[:, None] * coeff
        on = True
    if not on:
        return varying_g
    dtheta += extra_g * t
    return extra_g if varying_g is None else varying_g + extra_g


# --- dump writers -----------------------------------------------------------------------------


@dataclass(frozen=True)
class FaultSpec:
    """Faults to inject into a binary dump (all off by default); positions drawn from ``seed``.

    Counts are numbers of events. ``drop``: gaps of 1..``drop_max_frames`` frames each (the unit
    time jumps with the sequence). ``invalid_status``: spans of 1..``invalid_status_max_samples``
    samples with one sensor-valid bit cleared; ``bit_failed``: such spans with status bit 8
    (built-in test failed) set. ``resync``: 1..``resync_max_bytes`` junk bytes
    inserted between two frames. ``garbage_bytes``: junk before the first frame.
    Junk bytes never contain 0xAA, so they cannot start a false sync.
    """

    corrupt: int = 0
    drop: int = 0
    drop_max_frames: int = 5
    duplicate: int = 0
    garbage_bytes: int = 0
    truncate_last: bool = False
    other_type: int = 0
    invalid_status: int = 0
    invalid_status_max_samples: int = 50
    nan: int = 0
    bit_failed: int = 0
    resync: int = 0
    resync_max_bytes: int = 30
    seed: int = 0

    @property
    def n_events(self) -> int:
        return (self.corrupt + self.drop + self.duplicate + self.other_type
                + self.invalid_status + self.nan + self.bit_failed + self.resync)


def record_to_frames(record: ImuRecord) -> np.ndarray:
    """(N,) FRAME_DTYPE array of a record: f32 increments, i16 0.01 deg C, u64 us, u32 sequence.

    The CRC field is left 0 (see :func:`fill_crc`).
    """
    n = len(record)
    frames = np.zeros(n, dtype=FRAME_DTYPE)
    frames["sync"] = np.frombuffer(SYNC, dtype=np.uint8)
    frames["frame_type"] = FRAME_TYPE_INERTIAL
    frames["version"] = PAYLOAD_VERSION
    seq = np.asarray(record.sequence, dtype=np.int64)
    frames["sequence"] = (seq & 0xFFFFFFFF).astype(np.uint32)
    frames["time_us"] = np.rint(np.asarray(record.time_s) * 1e6).astype(np.uint64)
    frames["dtheta_rad"] = record.dtheta_rad.astype(np.float32)
    frames["dv_mps"] = record.dv_mps.astype(np.float32)
    temp = np.nan_to_num(np.asarray(record.temperature_c, float), nan=0.0)
    frames["temperature_centi_c"] = np.clip(np.rint(temp / TEMPERATURE_LSB_C), -32768, 32767)
    frames["status"] = record.status
    return frames


def fill_crc(frames: np.ndarray) -> None:
    """Set each frame's CRC-32 (zlib.crc32 of bytes 0..47) in place."""
    raw = memoryview(frames.tobytes())
    frames["crc32"] = np.fromiter(
        (zlib.crc32(raw[j:j + CRC_SPAN]) for j in range(0, len(frames) * FRAME_SIZE, FRAME_SIZE)),
        dtype=np.uint32, count=len(frames),
    )


def _junk(rng: np.random.Generator, n: int) -> bytes:
    """n random bytes without 0xAA (the first sync byte)."""
    b = rng.integers(0, 255, size=n, dtype=np.uint8)
    b[b >= 0xAA] += 1  # 0..254 -> 0..0xA9, 0xAB..0xFF
    return b.tobytes()


def _other_type_frame(rng: np.random.Generator) -> bytes:
    """A CRC-valid 52-byte frame of type 0x02 with random payload."""
    payload = rng.integers(0, 256, CRC_SPAN - 4, dtype=np.uint8).tobytes()
    head = SYNC + bytes([0x02, PAYLOAD_VERSION]) + payload
    return head + zlib.crc32(head).to_bytes(4, "little")


def _place_events(spec: FaultSpec, n: int, rng: np.random.Generator) -> list[tuple[int, str, int]]:
    """(frame index, kind, run length) of every event, in disjoint slots, sorted by index."""
    counts = ((FaultKind.CRC_ERROR, spec.corrupt), (FaultKind.GAP, spec.drop),
              (FaultKind.DUPLICATE, spec.duplicate), (FaultKind.OTHER_FRAME_TYPE, spec.other_type),
              (FaultKind.INVALID_STATUS, spec.invalid_status), (FaultKind.BAD_VALUE, spec.nan),
              (FaultKind.BIT_FAILED, spec.bit_failed), (FaultKind.RESYNC, spec.resync))
    kinds = [kind for kind, count in counts for _ in range(count)]
    if not kinds:
        return []
    lo, hi = 10, n - 10  # keep the first and last frames clean (garbage, truncation)
    longest = max(spec.drop_max_frames, spec.invalid_status_max_samples, 1)
    width = (hi - lo) // len(kinds)
    if width < longest + 6:
        raise PipelineError(
            f"simulate: {len(kinds)} fault events of up to {longest} frames do not fit, "
            f"non-overlapping, in a record of {n} frames; expected fewer faults or a longer record"
        )
    rng.shuffle(kinds)
    events = []
    for slot, kind in enumerate(kinds):
        run = 1
        if kind == FaultKind.GAP:
            run = int(rng.integers(1, spec.drop_max_frames + 1))
        elif kind in (FaultKind.INVALID_STATUS, FaultKind.BIT_FAILED):
            run = int(rng.integers(1, spec.invalid_status_max_samples + 1))
        start = lo + slot * width + 3
        events.append((int(rng.integers(start, start + width - run - 5)), kind, run))
    return sorted(events)


def encode_bin(record: ImuRecord, faults: FaultSpec | None = None) -> tuple[bytes, list[dict]]:
    """The bytes of a binary dump of ``record`` with ``faults`` injected, and the fault list.

    Each fault is {kind, offset, seq_first, seq_last, count} with ``kind`` as in
    :class:`pipeline.core.model.Fault`, ``offset`` the byte offset in the returned bytes and
    ``seq_*`` unwrapped record sequence numbers (as in ImuRecord.sequence):

    - garbage: junk at offset 0, count = bytes, no seq.
    - crc_error: the frame at offset has one byte flipped (bytes 16..47); its sample is lost.
    - gap: frames seq_first..seq_last (count) were dropped; offset is the next frame's.
    - duplicate: the frame at offset repeats the previous frame exactly.
    - other_frame_type: a CRC-valid type 0x02 frame at offset (52 bytes), no seq.
    - invalid_status: count frames from offset with one valid bit cleared ("status" key).
    - bad_value: the frame at offset has a NaN increment, valid CRC ("field" key).
    - bit_failed: count frames from offset with status bit 8 (built-in test failed) set.
    - resync: count junk bytes at offset between two frames; seq_first is the next frame's.
    - truncated: the last frame cut to count bytes at offset ("count" = bytes kept).
    """
    spec = faults or FaultSpec()
    n = len(record)
    rng = np.random.default_rng(spec.seed)
    frames = record_to_frames(record)
    seq = np.asarray(record.sequence, dtype=np.int64)
    events = _place_events(spec, n, rng)
    extra: dict[int, dict] = {}
    for i, kind, run in events:
        if kind == FaultKind.INVALID_STATUS:
            bit = int(rng.integers(0, 6))
            frames["status"][i:i + run] &= np.uint16(~(1 << bit) & 0xFFFF)
            extra[i] = {"status": int(frames["status"][i])}
        elif kind == FaultKind.BIT_FAILED:
            frames["status"][i:i + run] |= np.uint16(STATUS_BIT_FAILED)
            extra[i] = {"status": int(frames["status"][i])}
        elif kind == FaultKind.BAD_VALUE:
            col, axis = ("dtheta_rad", "dv_mps")[int(rng.integers(0, 2))], int(rng.integers(0, 3))
            frames[col][i, axis] = np.float32("nan")
            extra[i] = {"field": f"{col}[{axis}]"}
    fill_crc(frames)
    raw = bytearray(frames.tobytes())
    for i, kind, _run in events:
        if kind == FaultKind.CRC_ERROR:
            pos = i * FRAME_SIZE + int(rng.integers(16, CRC_SPAN))
            raw[pos] ^= int(rng.integers(1, 256))

    out = bytearray()
    report: list[dict] = []

    def add(kind: str, offset: int, first: int | None, last: int | None, count: int,
            **more: object) -> None:
        report.append({"kind": kind, "offset": offset, "seq_first": first, "seq_last": last,
                       "count": count, **more})

    if spec.garbage_bytes > 0:
        add(FaultKind.GARBAGE, 0, None, None, spec.garbage_bytes)
        out += _junk(rng, spec.garbage_bytes)
    last_full = n - 1 if spec.truncate_last and n > 0 else n
    cursor = 0  # next frame index to copy
    for i, kind, run in events:
        if kind == FaultKind.DUPLICATE:
            out += raw[cursor * FRAME_SIZE:(i + 1) * FRAME_SIZE]
            add(kind, len(out), int(seq[i]), int(seq[i]), 1)
            out += raw[i * FRAME_SIZE:(i + 1) * FRAME_SIZE]
            cursor = i + 1
            continue
        out += raw[cursor * FRAME_SIZE:i * FRAME_SIZE]
        cursor = i
        if kind == FaultKind.GAP:
            cursor = i + run
            add(kind, len(out), int(seq[i]), int(seq[i + run - 1]), run)
        elif kind == FaultKind.OTHER_FRAME_TYPE:
            add(kind, len(out), None, None, 1)
            out += _other_type_frame(rng)
        elif kind == FaultKind.RESYNC:
            nbytes = int(rng.integers(1, spec.resync_max_bytes + 1))
            add(kind, len(out), int(seq[i]), None, nbytes)
            out += _junk(rng, nbytes)
        else:  # crc_error, invalid_status, bit_failed, bad_value: the frames stay in place
            add(kind, len(out), int(seq[i]), int(seq[i + run - 1]), run, **extra.get(i, {}))
    out += raw[cursor * FRAME_SIZE:last_full * FRAME_SIZE]
    if last_full < n:
        keep = int(rng.integers(8, FRAME_SIZE))
        add(FaultKind.TRUNCATED, len(out), int(seq[-1]), int(seq[-1]), keep)
        out += raw[last_full * FRAME_SIZE:last_full * FRAME_SIZE + keep]
    return bytes(out), report


def write_bin(record: ImuRecord, path: Path, faults: FaultSpec | None = None) -> list[dict]:
    """Write ``record`` as a binary dump (docs/formats.md §1) atomically; return the faults.

    See :func:`encode_bin` for the fault entries.
    """
    data, report = encode_bin(record, faults)
    with atomic_output(Path(path)) as tmp:
        tmp.write_bytes(data)
    return report


#: Printed decimals of the text export. Rounding error std is q/sqrt(12) for a step q: gyro
#: 1e-10 deg/s (1.7e-12 rad/s; ~2e-8 of the default 1.7e-3 deg/s per-sample noise), accel
#: 1e-8 m/s^2 (~6e-7 of the default 5e-3 m/s^2 per-sample noise), time 1 us, temperature 1e-3
#: deg C: all far below 1 % of the white noise, and a noise-free record keeps ~1e-12 rad/s.
CSV_DECIMALS = {"time_s": 6, "gyro": 10, "acc": 8, "temp_c": 3}


def csv_metadata(cfg: SimConfig) -> dict[str, object]:
    """The `#` header of a text export for a simulated unit (docs/formats.md §2)."""
    return {
        "unit": cfg.unit,
        "serial": cfg.serial,
        "rate_hz": f"{cfg.rate_hz:g}",
        "latitude_deg": repr(float(cfg.latitude_deg)),
        "longitude_deg": repr(float(cfg.longitude_deg)),
        "height_m": repr(float(cfg.height_m)),
        "heading_deg": repr(float(cfg.heading_deg)),
        "start_utc": cfg.start_utc,
    }


def encode_csv(record: ImuRecord, metadata: dict[str, object], sep: str = ";",
               decimal: str = ",") -> str:
    """Text export of ``record``: `# key: value` lines, header row, one line of mean rates a sample.

    Gyro deg/s, accel m/s^2 (specific force), temperature deg C, time_s end of interval;
    decimals as in :data:`CSV_DECIMALS`. Extra columns of the record follow the standard ones.
    """
    if sep not in (";", ",") or decimal not in (".", ","):
        raise PipelineError(f"text export: sep={sep!r} decimal={decimal!r}: expected sep ';' or "
                            "',' and decimal '.' or ','")
    if sep == decimal:
        raise PipelineError(f"text export: sep and decimal are both {sep!r}: expected "
                            "decimal '.' with sep ','")
    d = CSV_DECIMALS
    gyro_dps = np.degrees(record.gyro_rate_radps)
    acc = record.specific_force_mps2
    columns = [np.asarray(record.time_s, float), *gyro_dps.T, *acc.T,
               np.asarray(record.temperature_c, float), *record.extra.values()]
    fmts = ([f"%.{d['time_s']}f"] + [f"%.{d['gyro']}f"] * 3 + [f"%.{d['acc']}f"] * 3
            + [f"%.{d['temp_c']}f"] + ["%.17g"] * len(record.extra))
    fmt = sep.join(fmts)
    table = np.column_stack(columns) if len(record) else np.empty((0, len(fmts)))
    body = "\n".join(fmt % tuple(row) for row in table.tolist())
    if decimal != ".":
        body = body.replace(".", decimal)
    lines = [f"# {k}: {v}" for k, v in metadata.items()]
    lines.append(sep.join([*TEXT_COLUMNS, *record.extra.keys()]))
    return "\n".join(lines) + "\n" + body + ("\n" if body else "")


def write_csv(record: ImuRecord, path: Path, metadata: dict[str, object], sep: str = ";",
              decimal: str = ",") -> None:
    """Write the text export of ``record`` (see :func:`encode_csv`) atomically, UTF-8."""
    text = encode_csv(record, metadata, sep=sep, decimal=decimal)
    with atomic_output(Path(path)) as tmp:
        tmp.write_text(text, encoding="utf-8")


# --- files: dump + truth ----------------------------------------------------------------------

#: Off-diagonal order of a misalignment given as six numbers.
MISALIGN_ORDER = ("XY", "XZ", "YX", "YZ", "ZX", "ZY")


def parse_misalign(text: str, option: str) -> Mat3:
    """'XY,XZ,YX,YZ,ZX,ZY' [rad] (six off-diagonal terms, row = sensor axis) -> 3x3 tuple."""
    parts = [p.strip() for p in text.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 6:
        raise PipelineError(f"{option}: expected six comma-separated numbers XY,XZ,YX,YZ,ZX,ZY "
                            f"[rad], got {text!r}")
    xy, xz, yx, yz, zx, zy = values
    return ((0.0, xy, xz), (yx, 0.0, yz), (zx, zy, 0.0))


def config_from_options(preset: str, overrides: Mapping[str, Any]) -> SimConfig:
    """The preset's SimConfig with every non-None override (field name -> value) applied."""
    if preset not in PRESETS:
        raise PipelineError(f"--preset: {preset!r}: expected one of {', '.join(PRESETS)}")
    known = {f.name for f in dataclasses.fields(SimConfig)}
    values = {k: v for k, v in overrides.items() if v is not None}
    unknown = set(values) - known
    if unknown:
        raise PipelineError(f"simulate: unknown parameters {sorted(unknown)}")
    cfg = dataclasses.replace(PRESETS[preset], **values)
    cfg.validate()
    return cfg


def dump_format_for(path: Path, fmt: str | None) -> str:
    """'bin' or 'csv': ``fmt`` if given, else from the suffix (.csv/.txt -> csv), else bin."""
    if fmt is not None:
        if fmt not in ("bin", "csv"):
            raise PipelineError(f"--format: {fmt!r}: expected bin or csv")
        return fmt
    return "csv" if Path(path).suffix.lower() in (".csv", ".txt") else "bin"


def simulated_session(cfg: SimConfig) -> Session:
    """The operator's facts of the simulated record: unit, serial, the stand's position, the
    reference heading (= the simulated heading of body Y) and the start time."""
    return Session(unit=cfg.unit, serial=cfg.serial, latitude_deg=float(cfg.latitude_deg),
                   longitude_deg=float(cfg.longitude_deg), height_m=float(cfg.height_m),
                   heading_ref_deg=float(cfg.heading_deg), start_utc=cfg.start_utc)


def session_path_for(dump_path: Path) -> Path:
    """DUMP.session.toml beside the dump (x.bin -> x.bin.session.toml), which ingest reads."""
    return default_session_path(dump_path)


def simulate_to_file(cfg: SimConfig, out: Path, fmt: str | None = None,
                     faults: FaultSpec | None = None, *, sep: str = ";", decimal: str = ",",
                     overwrite: bool = False) -> dict:
    """Simulate ``cfg`` and write the dump ``out``, ``out``.truth.json and
    ``out``.session.toml (the session simulated, which ingest picks up); return the truth.

    The truth is :func:`simulate_record`'s dict plus "dump" (file name, format, sha256,
    size) and "injected_faults" (the list :func:`encode_bin` returned; empty for text).
    Faults exist only in the binary form; asking for them with csv is an error.
    """
    out = Path(out)
    kind = dump_format_for(out, fmt)
    truth_path = truth_path_for(out)
    session_path = session_path_for(out)
    for path in (out, truth_path, session_path):
        check_output_path(path, overwrite=overwrite)
    spec = faults or FaultSpec()
    if kind == "csv" and (spec.n_events or spec.garbage_bytes or spec.truncate_last):
        raise PipelineError(f"{out}: faults are injected only into binary dumps; expected "
                            "--format bin or no fault options")
    record, truth = simulate_record(cfg)
    if kind == "bin":
        report = write_bin(record, out, spec)
        truth["fault_spec"] = dataclasses.asdict(spec)
        truth["dump"] = {"format": "bin"}
    else:
        report = []
        write_csv(record, out, csv_metadata(cfg), sep=sep, decimal=decimal)
        truth["dump"] = {"format": "csv", "sep": sep, "decimal": decimal,
                         "decimals": dict(CSV_DECIMALS)}
    truth["dump"].update(name=out.name, size_bytes=out.stat().st_size, sha256=sha256_file(out))
    truth["injected_faults"] = report
    with atomic_output(truth_path) as tmp:
        tmp.write_text(json.dumps(truth, indent=2) + "\n", encoding="utf-8")
    with atomic_output(session_path) as tmp:
        tmp.write_text(dumps_session(simulated_session(cfg), comment=(
            f"The session of the simulated record {out.name} (pipeline simulate).\n"
            "pipeline ingest reads it from beside the dump; --session and the options win.")),
            encoding="utf-8")
    return truth
