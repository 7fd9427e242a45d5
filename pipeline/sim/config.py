"""The simulator's configuration: :class:`SimConfig` (the unit and its record), the presets.

Each field carries its help text, unit, accepted range and option group in its ``metadata``
(:mod:`pipeline.core.fields`): ``pipeline simulate`` builds its options from them.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from pipeline.core.errors import PipelineError
from pipeline.core.fields import documented, field_doc
from pipeline.core.vocabulary import Procedure, SimPreset

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]
_ZERO3: Vec3 = (0.0, 0.0, 0.0)
_ZERO33: Mat3 = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

#: Option groups of the fields.
RECORD = "Unit and record"
SENSOR = "Sensor errors (body X right, Y forward, Z up)"
_XYZ = "X,Y,Z"
#: Off-diagonal order of a misalignment given as six numbers (row = sensor axis).
MISALIGN_ORDER = ("XY", "XZ", "YX", "YZ", "ZX", "ZY")
_OFF_DIAGONAL = ",".join(MISALIGN_ORDER)
_POSITIVE: dict[str, Any] = {"lo": 0.0, "lo_open": True}
#: The fields of a multiposition record only (left out of a static record's truth).
MULTIPOSITION_FIELDS = ("procedure", "turn_rate_dps", "turn_accel_dps2")
_NONNEG: dict[str, Any] = {"lo": 0.0}
#: Temperatures [deg C] the dump's i16 field of 0.01 deg C holds (+-327.67), rounded in.
_TEMPERATURE: dict[str, Any] = {"lo": -299.0, "hi": 299.0}


def _noise_term(default: float, help: str, unit: str) -> Any:
    """A field of an IEEE 952 noise term of the sensors: 0 or more, 0 = off (its option is
    listed with the sensor errors)."""
    return documented(default, help, unit, panel=SENSOR, **_NONNEG)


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
    ``procedure`` "multiposition": the unit starts at (heading, pitch, roll) and runs
    :data:`pipeline.nav.turntable.SEQUENCE_18` with the rate profile ``turn_rate_dps``,
    ``turn_accel_dps2``; the positions share what the rotations leave of ``duration_s``.
    """

    duration_s: float = documented(900.0, "Record length (s).", "s", panel=RECORD, **_POSITIVE)
    rate_hz: float = documented(100.0, "Output rate (Hz, default 100).", "Hz", panel=RECORD,
                                **_POSITIVE)
    latitude_deg: float = documented(55.75, "Geodetic latitude (deg, default 55.75).", "deg",
                                     panel=RECORD, lo=-90.0, hi=90.0)
    longitude_deg: float = documented(37.62, "Longitude (deg).", "deg", panel=RECORD,
                                      lo=-180.0, hi=360.0)
    height_m: float = documented(156.0, "Height above the ellipsoid (m).", "m", panel=RECORD,
                                 lo=-1000.0, hi=20000.0)
    heading_deg: float = documented(
        0.0, "Heading of body Y, clockwise from true north (deg, default 0).", "deg",
        panel=RECORD, lo=-360.0, hi=360.0)
    pitch_deg: float = documented(0.0, "Pitch, nose up (deg, default 0).", "deg", panel=RECORD,
                                  lo=-90.0, hi=90.0, lo_open=True, hi_open=True)
    roll_deg: float = documented(0.0, "Roll, right side down (deg, default 0).", "deg",
                                 panel=RECORD, lo=-180.0, hi=180.0)
    gyro_bias_dph: Vec3 = documented(
        (1.0, -0.8, 1.2), "Constant gyro biases X,Y,Z (deg/h, default 1.0,-0.8,1.2).", "deg/h",
        panel=SENSOR, names=_XYZ)
    accel_bias_ug: Vec3 = documented(
        (50.0, -30.0, 80.0), "Constant accelerometer biases X,Y,Z (micro-g, 1 ug = "
        "9.80665e-6 m/s^2) (default 50,-30,80).", "micro-g", panel=SENSOR, names=_XYZ)
    gyro_scale_ppm: Vec3 = documented(
        _ZERO3, "Gyro scale-factor errors X,Y,Z (ppm, default 0).", "ppm", panel=SENSOR,
        names=_XYZ)
    gyro_misalign_rad: Mat3 = documented(
        _ZERO33, "Gyro misalignment, six off-diagonal terms XY,XZ,YX,YZ,ZX,ZY (rad) (row = "
        "sensor axis, column = input axis; default 0).", "rad", panel=SENSOR,
        names=_OFF_DIAGONAL)
    accel_scale_ppm: Vec3 = documented(
        _ZERO3, "Accelerometer scale-factor errors X,Y,Z (ppm, default 0).", "ppm",
        panel=SENSOR, names=_XYZ)
    accel_misalign_rad: Mat3 = documented(
        _ZERO33, "Accelerometer misalignment XY,XZ,YX,YZ,ZX,ZY (rad, default 0).", "rad",
        panel=SENSOR, names=_OFF_DIAGONAL)
    arw_dpsh: float = _noise_term(0.01, "Gyro angle random walk (deg/sqrt(h), default 0.01).",
                                  "deg/sqrt(h)")
    vrw_mpsh: float = _noise_term(
        0.03, "Accelerometer velocity random walk (m/s/sqrt(h), default 0.03).", "m/s/sqrt(h)")
    gyro_bias_rw_dph_per_sqrt_h: float = _noise_term(
        0.0, "Gyro bias random walk: the IEEE 952 rate random walk K (deg/h/sqrt(h), "
        "default 0).", "deg/h/sqrt(h)")
    accel_bias_rw_ug_per_sqrt_h: float = _noise_term(
        0.0, "Accelerometer bias random walk (micro-g/sqrt(h), default 0).", "micro-g/sqrt(h)")
    gyro_quantization_urad: float = _noise_term(
        0.0, "Gyro quantization Q, IEEE 952 (urad; a dithered counter of step sqrt(6) Q; "
        "default 0).", "urad")
    accel_quantization_mps: float = _noise_term(
        0.0, "Accelerometer quantization Q (m/s; step sqrt(6) Q; default 0).", "m/s")
    gyro_bias_instability_dph: float = _noise_term(
        0.0, "Gyro bias instability B, flicker (deg/h; min ADEV 0.664 B; default 0).", "deg/h")
    accel_bias_instability_ug: float = _noise_term(
        0.0, "Accelerometer bias instability B (micro-g, default 0).", "micro-g")
    flicker_tau_min_s: float = documented(
        1.0, "Shortest correlation time of the flicker's Gauss-Markov sum (s, default 1).", "s",
        panel=SENSOR, **_POSITIVE)
    flicker_tau_max_s: float = documented(
        0.0, "Longest correlation time of the flicker (s, default 0: the record length).", "s",
        panel=SENSOR, **_NONNEG)
    gyro_rate_ramp_dphph: float = documented(
        0.0, "Gyro rate ramp R (deg/h per h, default 0).", "deg/h per h", panel=SENSOR)
    accel_rate_ramp_ugph: float = documented(
        0.0, "Accelerometer rate ramp R (micro-g per h, default 0).", "micro-g per h",
        panel=SENSOR)
    gyro_temp_coeff_dph_per_c: Vec3 = documented(
        _ZERO3, "Gyro bias temperature sensitivity X,Y,Z (deg/h per deg C of the warm-up "
        "curve's departure from --temp-end-c; default 0).", "deg/h per deg C", panel=SENSOR,
        names=_XYZ)
    temp_start_c: float = documented(30.0, "Temperature at power-on (deg C, default 30).",
                                     "deg C", panel=RECORD, **_TEMPERATURE)
    temp_end_c: float = documented(35.0, "Warmed-up temperature (deg C, default 35).", "deg C",
                                   panel=RECORD, **_TEMPERATURE)
    temp_tau_s: float = documented(600.0, "Warm-up time constant (s, default 600).", "s",
                                   panel=RECORD, **_POSITIVE)
    temp_noise_c: float = documented(0.01, "Temperature noise std (deg C, default 0.01).",
                                     "deg C", panel=RECORD, lo=0.0, hi=299.0)
    seed: int = documented(1, "Seed of the noise (numpy default_rng; default 1).", panel=RECORD,
                           lo=0)
    time_start_s: float = documented(
        12.345, "Unit time at the start of the first interval (s since power-on, default "
        "12.345).", "s", panel=RECORD, **_NONNEG)
    sequence_start: int = documented(
        0, "Sequence counter of the first sample, 0..2^32-1 (wraps at 2^32; default 0).",
        panel=RECORD, lo=0, hi=2**32 - 1)
    procedure: str = documented(
        Procedure.STATIC, "Record kind: static (one position) or multiposition (the positions "
        "of an 18-position turntable sequence joined by 90 deg rotations about the case axes, "
        "sharing --duration-s; default static).", panel=RECORD)
    turn_rate_dps: float = documented(
        10.0, "Multiposition: the turntable's cruise rate (deg/s, default 10).", "deg/s",
        panel=RECORD, **_POSITIVE)
    turn_accel_dps2: float = documented(
        20.0, "Multiposition: the turntable's angular acceleration (deg/s^2, default 20).",
        "deg/s^2", panel=RECORD, **_POSITIVE)
    serial: str = documented("SIM-0001", "Serial number written to the metadata.", panel=RECORD)
    unit: str = documented("SIM-FOG", "Unit model name written to the metadata.", panel=RECORD)
    start_utc: str = documented("2011-02-03T09:15:00Z", "UTC of the record start (ISO 8601).",
                                panel=RECORD)

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def n_samples(self) -> int:
        return int(round(self.duration_s * self.rate_hz))

    def validate(self) -> None:
        """Raise PipelineError naming the field for values the simulator cannot use: a number
        outside its field's documented range (the one the command line enforces, written once
        beside the field), a record of no sample, an unknown procedure, a vector or matrix of
        the wrong shape."""
        import numpy as np  # here: the CLI reads the fields without numpy

        def bad(name: str, expected: str) -> PipelineError:
            return PipelineError(f"simulate: {name}={getattr(self, name)!r}: expected {expected}")

        for f in dataclasses.fields(self):
            doc = field_doc(f)
            value = getattr(self, f.name)
            if (doc is not None and isinstance(value, int | float) and not isinstance(value, bool)
                    and not doc.admits(value)):
                raise bad(f.name, f"a finite number in {doc.range_text()}")
        if self.n_samples < 1:
            raise bad("duration_s", "a duration holding at least one sample")
        if self.procedure not in (Procedure.STATIC, Procedure.MULTIPOSITION):
            raise bad("procedure", "static or multiposition")
        for name in ("gyro_bias_dph", "accel_bias_ug", "gyro_scale_ppm", "accel_scale_ppm",
                     "gyro_temp_coeff_dph_per_c"):
            if np.shape(getattr(self, name)) != (3,):
                raise bad(name, "three numbers X, Y, Z")
        for name in ("gyro_misalign_rad", "accel_misalign_rad"):
            m = np.asarray(getattr(self, name), dtype=float)
            if m.shape != (3, 3) or np.any(np.diag(m) != 0.0):
                raise bad(name, "a 3x3 matrix with zero diagonal")

    def to_dict(self) -> dict:
        """JSON-able dict of every field (tuples as lists); a static record's leaves out the
        fields only a multiposition record uses (its truth file reads as before them)."""
        out = json.loads(json.dumps(dataclasses.asdict(self)))
        if self.procedure == Procedure.STATIC:
            for name in MULTIPOSITION_FIELDS:
                out.pop(name)
        return out


#: Named configurations: "default" is the unit class of the paper (900 s), "paper" is the
#: paper's 4250 s record.
PRESETS: dict[str, SimConfig] = {
    SimPreset.DEFAULT: SimConfig(),
    SimPreset.PAPER: SimConfig(duration_s=4250.0),
    # Grades of unit standing still, 900 s each (the 1-s block noise of the rate is ARW x 60
    # deg/h a axis): a near-navigation ring-laser unit, a tactical fibre-optic unit and a
    # MEMS unit, with the biases of their class.
    SimPreset.NAVIGATION: SimConfig(arw_dpsh=0.002, vrw_mpsh=0.005,
                                    gyro_bias_dph=(0.01, -0.008, 0.012),
                                    accel_bias_ug=(20.0, -10.0, 30.0),
                                    serial="SIM-NAV-0001", unit="SIM-RLG"),
    SimPreset.TACTICAL: SimConfig(arw_dpsh=0.1, vrw_mpsh=0.05, gyro_bias_dph=(3.0, -2.0, 4.0),
                                  accel_bias_ug=(500.0, -300.0, 800.0),
                                  serial="SIM-TAC-0001", unit="SIM-FOG-T"),
    SimPreset.MEMS: SimConfig(arw_dpsh=0.3, vrw_mpsh=0.2, gyro_bias_dph=(200.0, -150.0, 250.0),
                              accel_bias_ug=(5000.0, -3000.0, 4000.0),
                              serial="SIM-MEMS-0001", unit="SIM-MEMS"),
}



def parse_misalign(text: str, option: str) -> Mat3:
    """The six off-diagonal terms in :data:`MISALIGN_ORDER` [rad] -> 3x3 tuple."""
    parts = [p.strip() for p in text.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 6:
        raise PipelineError(f"{option}: expected six comma-separated numbers {_OFF_DIAGONAL} "
                            f"[rad], got {text!r}")
    xy, xz, yx, yz, zx, zy = values
    return ((0.0, xy, xz), (yx, 0.0, yz), (zx, zy, 0.0))


def config_from_options(preset: str, overrides: Mapping[str, Any]) -> SimConfig:
    """The preset's SimConfig with every non-None override (field name -> value) applied."""
    if preset not in PRESETS:
        raise PipelineError(f"preset: {preset!r}: expected one of {', '.join(PRESETS)}",
                            field="preset")
    known = {f.name for f in dataclasses.fields(SimConfig)}
    values = {k: v for k, v in overrides.items() if v is not None}
    unknown = set(values) - known
    if unknown:
        raise PipelineError(f"simulate: unknown parameters {sorted(unknown)}")
    cfg = dataclasses.replace(PRESETS[preset], **values)
    cfg.validate()
    return cfg

