"""The ``pipeline`` command: thin typer front end that parses options and calls the stages.

Every mistake is one line on stderr and an exit code, never a traceback (:func:`main` is the
one place that does it, so every command gets it): a bad option value is refused by the parser
(choices, ranges, finite numbers), naming the option as typed; a PipelineError (a bad or wrong
kind of file, a missing fact) and any OSError (naming the path and the OS's reason) exit 2; a
calibration that cannot be made from the record, and a failed row of ``batch``, exit 1.
Directories created for the outputs of a failed command are removed again.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from pipeline.cli.collector import freeze_imports, skip_exit_collections
from pipeline.cli.memory import prompt_purge, small_pages
from pipeline.cli.notices import show_notes_on_stderr
from pipeline.cli.stopping import stopped_exit_code
from pipeline.cli.usage import bad_value_message
from pipeline.core.errors import (
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    PipelineError,
    os_error_message,
)
from pipeline.core.fileio import (
    RUN_DIRECTORY_HINT,
    RUN_KINDS,
    check_archive_input,
    check_dump_input,
    check_input_file,
    check_output_path,
    remove_created_dirs,
)
from pipeline.core.signals import handle_stop_signals
from pipeline.core.vocabulary import GapPolicy

if TYPE_CHECKING:  # for annotations only: the commands import the stages when they run
    from pipeline.core.session import Session
    from pipeline.process.stage import ProcessOptions
    from pipeline.run import RunResult
    from pipeline.sim.simulate import Mat3

app = typer.Typer(
    name="pipeline",
    help="Factory calibration of a stationary strapdown INS: ingest, process, view. "
         "Exit codes: 0 done; 1 the calibration could not be made from the record, or a row "
         "of batch failed; 2 a bad input, option or file (one line on stderr says which); "
         "3 report --spec: a limit failed or could not be checked.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)


# --- option values that are one of a set (typer choices: --help lists them, the parser refuses
# a typo): the vocabulary's enums where it has one (--gaps: GapPolicy), else these.


class PassportMethod(StrEnum):
    """--passport-method: the estimate folded into the passport: PASSPORT_AUTO (smallest 1
    sigma) or one of the vocabulary's METHODS (tests/cli/test_cli_mistakes.py checks they agree)."""

    auto = "auto"
    controlled = "controlled"
    traditional = "traditional"
    direct = "direct"


class SimulatedForm(StrEnum):
    """--format of simulate: binary frames or the vendor text export."""

    bin = "bin"
    csv = "csv"


class Preset(StrEnum):
    """--preset of simulate (pipeline.sim.simulate.PRESETS)."""

    default = "default"
    paper = "paper"


class Separator(StrEnum):
    """--sep of simulate's text form."""

    semicolon = ";"
    comma = ","


class DecimalMark(StrEnum):
    """--decimal of simulate's text form."""

    comma = ","
    point = "."


# --- numbers: finite, in range, and lists of them -----------------------------------------


def _fmt(value: float) -> str:
    return f"{value:g}"


def finite(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
           hi_open: bool = False, unit: str = "") -> Callable[[str], float]:
    """A typer parser: a finite number (not NaN or inf) within [lo, hi] (open ends with
    ``lo_open``/``hi_open``); the parser's error names the option as typed."""
    left = "(" if lo_open or lo is None else "["
    right = ")" if hi_open or hi is None else "]"
    where = f"{left}{_fmt(lo) if lo is not None else '-inf'}, " \
            f"{_fmt(hi) if hi is not None else 'inf'}{right}{' ' + unit if unit else ''}"

    def parse(text: str | float) -> float:
        try:
            value = float(text)
        except ValueError:
            raise typer.BadParameter(f"{text!r} is not a number") from None
        if not math.isfinite(value):
            raise typer.BadParameter(f"{text!r}: expected a finite number in {where}")
        below = lo is not None and (value <= lo if lo_open else value < lo)
        above = hi is not None and (value >= hi if hi_open else value > hi)
        if below or above:
            raise typer.BadParameter(f"{text} is outside {where}")
        return value

    return parse


def parse_numbers(text: str, names: str, unit: str, *, positive: bool = False,
                  alternatives: str = "") -> tuple[float, ...]:
    """Comma-separated finite numbers, as many as ``names`` ("K1,K2,K3") holds; the message
    names them, their ``unit`` and the ``alternatives`` (" or 'auto'") (PipelineError without
    an option name; see :func:`numbers`)."""
    count = len(names.split(","))
    what = (f"{count} comma-separated {'positive ' if positive else 'finite '}numbers {names} "
            f"({unit}){alternatives}")
    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise PipelineError(f"expected {what}, got {text!r}") from None
    if len(values) != count:
        raise PipelineError(f"expected {what}, got {len(values)} number(s): {text!r}")
    if not all(math.isfinite(v) for v in values) or (positive and min(values) <= 0):
        raise PipelineError(f"expected {what}, got {text!r}")
    return values


def numbers(names: str, unit: str, *, positive: bool = False,
            keywords: tuple[str, ...] = ()) -> Callable[[str], str]:
    """A typer parser checking comma-separated numbers (or one of ``keywords``); returns the
    text, which the command parses again with :func:`parse_numbers`."""

    def parse(text: str) -> str:
        if str(text).strip().lower() in keywords:
            return str(text).strip().lower()
        alt = "".join(f" or {k!r}" for k in keywords)
        try:
            parse_numbers(text, names, unit, positive=positive, alternatives=alt)
        except PipelineError as exc:
            raise typer.BadParameter(str(exc)) from None
        return str(text)

    return parse


def parse_triplet(text: str, option: str, names: str = "X,Y,Z",
                  unit: str = "") -> tuple[float, float, float]:
    """Parse 'x,y,z' (three finite numbers) given to ``option``."""
    try:
        x, y, z = parse_numbers(text, names, unit or "body axes")
    except PipelineError as exc:
        raise PipelineError(f"{option}: {exc}") from None
    return (x, y, z)


# --- simulate -------------------------------------------------------------------------------
# (owned by the simulator; see pipeline/sim/simulate.py)


def _sim_opt(help_text: str, panel: str = "Unit and record",
             parser: Callable[[str], Any] | None = None) -> Any:  # typer.Option's type
    return typer.Option(help=help_text, rich_help_panel=panel, show_default=False,
                        parser=parser)


_FAULT = "Faults (binary form only; positions drawn from --fault-seed, never overlapping)"
_SENSOR = "Sensor errors (body X right, Y forward, Z up)"
_ANY = finite()
_NONNEG = finite(0.0)
_POS = finite(0.0, lo_open=True)


def _count(help_text: str, lo: int = 0) -> object:
    return typer.Option(help=help_text, rich_help_panel=_FAULT, min=lo)


@app.command("simulate")
def simulate_command(
    out: Annotated[Path, typer.Argument(help="Dump to write (.bin, or .csv/.txt for the text "
                                             "export); its truth goes to OUT.truth.json and the "
                                             "session simulated to OUT.session.toml.",
                                        show_default=False)],
    format: Annotated[SimulatedForm | None, typer.Option(
        "--format", help="Dump form: bin (52-byte frames) or csv (vendor text export). "
                         "(default: from OUT's suffix, .csv/.txt -> csv, else bin)",
        show_default=False)] = None,
    preset: Annotated[Preset, typer.Option(
        help="Base configuration: default (900 s, the paper's unit class) or paper (4250 s). "
             "Options below override it.")] = Preset.default,
    duration_s: Annotated[float | None, _sim_opt("Record length (s).", parser=_POS)] = None,
    rate_hz: Annotated[float | None, _sim_opt("Output rate (Hz, default 100).",
                                              parser=_POS)] = None,
    latitude_deg: Annotated[float | None, _sim_opt(
        "Geodetic latitude (deg, default 55.75).", parser=finite(-90.0, 90.0, unit="deg"))] = None,
    longitude_deg: Annotated[float | None, _sim_opt(
        "Longitude (deg).", parser=finite(-180.0, 360.0, unit="deg"))] = None,
    height_m: Annotated[float | None, _sim_opt(
        "Height above the ellipsoid (m).", parser=finite(-1000.0, 20000.0, unit="m"))] = None,
    heading_deg: Annotated[float | None, _sim_opt(
        "Heading of body Y, clockwise from true north (deg, default 0).",
        parser=finite(-360.0, 360.0, unit="deg"))] = None,
    pitch_deg: Annotated[float | None, _sim_opt(
        "Pitch, nose up (deg, default 0).",
        parser=finite(-90.0, 90.0, lo_open=True, hi_open=True, unit="deg"))] = None,
    roll_deg: Annotated[float | None, _sim_opt(
        "Roll, right side down (deg, default 0).", parser=finite(-180.0, 180.0, unit="deg"))
    ] = None,
    gyro_bias_dph: Annotated[str | None, _sim_opt(
        "Constant gyro biases X,Y,Z (deg/h, default 1.0,-0.8,1.2).", _SENSOR,
        numbers("X,Y,Z", "deg/h"))] = None,
    accel_bias_ug: Annotated[str | None, _sim_opt(
        "Constant accelerometer biases X,Y,Z (micro-g, 1 ug = 9.80665e-6 m/s^2) "
        "(default 50,-30,80).", _SENSOR, numbers("X,Y,Z", "micro-g"))] = None,
    gyro_scale_ppm: Annotated[str | None, _sim_opt(
        "Gyro scale-factor errors X,Y,Z (ppm, default 0).", _SENSOR,
        numbers("X,Y,Z", "ppm"))] = None,
    gyro_misalign_rad: Annotated[str | None, _sim_opt(
        "Gyro misalignment, six off-diagonal terms XY,XZ,YX,YZ,ZX,ZY (rad) (row = sensor "
        "axis, column = input axis; default 0).", _SENSOR,
        numbers("XY,XZ,YX,YZ,ZX,ZY", "rad"))] = None,
    accel_scale_ppm: Annotated[str | None, _sim_opt(
        "Accelerometer scale-factor errors X,Y,Z (ppm, default 0).", _SENSOR,
        numbers("X,Y,Z", "ppm"))] = None,
    accel_misalign_rad: Annotated[str | None, _sim_opt(
        "Accelerometer misalignment XY,XZ,YX,YZ,ZX,ZY (rad, default 0).", _SENSOR,
        numbers("XY,XZ,YX,YZ,ZX,ZY", "rad"))] = None,
    arw_dpsh: Annotated[float | None, _sim_opt(
        "Gyro angle random walk (deg/sqrt(h), default 0.01).", _SENSOR, _NONNEG)] = None,
    vrw_mpsh: Annotated[float | None, _sim_opt(
        "Accelerometer velocity random walk (m/s/sqrt(h), default 0.03).", _SENSOR,
        _NONNEG)] = None,
    gyro_bias_rw_dph_per_sqrt_h: Annotated[float | None, _sim_opt(
        "Gyro bias random walk: the IEEE 952 rate random walk K (deg/h/sqrt(h), default 0).",
        _SENSOR, _NONNEG)] = None,
    accel_bias_rw_ug_per_sqrt_h: Annotated[float | None, _sim_opt(
        "Accelerometer bias random walk (micro-g/sqrt(h), default 0).", _SENSOR,
        _NONNEG)] = None,
    gyro_quantization_urad: Annotated[float | None, _sim_opt(
        "Gyro quantization Q, IEEE 952 (urad; a dithered counter of step sqrt(6) Q; default 0).",
        _SENSOR, _NONNEG)] = None,
    accel_quantization_mps: Annotated[float | None, _sim_opt(
        "Accelerometer quantization Q (m/s; step sqrt(6) Q; default 0).", _SENSOR,
        _NONNEG)] = None,
    gyro_bias_instability_dph: Annotated[float | None, _sim_opt(
        "Gyro bias instability B, flicker (deg/h; min ADEV 0.664 B; default 0).",
        _SENSOR, _NONNEG)] = None,
    accel_bias_instability_ug: Annotated[float | None, _sim_opt(
        "Accelerometer bias instability B (micro-g, default 0).", _SENSOR, _NONNEG)] = None,
    flicker_tau_min_s: Annotated[float | None, _sim_opt(
        "Shortest correlation time of the flicker's Gauss-Markov sum (s, default 1).",
        _SENSOR, _POS)] = None,
    flicker_tau_max_s: Annotated[float | None, _sim_opt(
        "Longest correlation time of the flicker (s, default 0: the record length).",
        _SENSOR, _NONNEG)] = None,
    gyro_rate_ramp_dphph: Annotated[float | None, _sim_opt(
        "Gyro rate ramp R (deg/h per h, default 0).", _SENSOR, _ANY)] = None,
    accel_rate_ramp_ugph: Annotated[float | None, _sim_opt(
        "Accelerometer rate ramp R (micro-g per h, default 0).", _SENSOR, _ANY)] = None,
    gyro_temp_coeff_dph_per_c: Annotated[str | None, _sim_opt(
        "Gyro bias temperature sensitivity X,Y,Z (deg/h per deg C of the warm-up curve's "
        "departure from --temp-end-c; default 0).", _SENSOR,
        numbers("X,Y,Z", "deg/h per deg C"))] = None,
    temp_start_c: Annotated[float | None, _sim_opt(
        "Temperature at power-on (deg C, default 30).",
        parser=finite(-299.0, 299.0, unit="deg C"))] = None,
    temp_end_c: Annotated[float | None, _sim_opt(
        "Warmed-up temperature (deg C, default 35).",
        parser=finite(-299.0, 299.0, unit="deg C"))] = None,
    temp_tau_s: Annotated[float | None, _sim_opt("Warm-up time constant (s, default 600).",
                                                 parser=_POS)] = None,
    temp_noise_c: Annotated[float | None, _sim_opt(
        "Temperature noise std (deg C, default 0.01).", parser=finite(0.0, 299.0))] = None,
    seed: Annotated[int | None, typer.Option(
        help="Seed of the noise (numpy default_rng; default 1).", min=0,
        rich_help_panel="Unit and record", show_default=False)] = None,
    time_start_s: Annotated[float | None, _sim_opt(
        "Unit time at the start of the first interval (s since power-on, default 12.345).",
        parser=_NONNEG)] = None,
    sequence_start: Annotated[int | None, typer.Option(
        help="Sequence counter of the first sample, 0..2^32-1 (wraps at 2^32; default 0).",
        min=0, max=2**32 - 1, rich_help_panel="Unit and record", show_default=False)] = None,
    serial: Annotated[str | None, _sim_opt("Serial number written to the metadata.")] = None,
    unit: Annotated[str | None, _sim_opt("Unit model name written to the metadata.")] = None,
    start_utc: Annotated[str | None, _sim_opt("UTC of the record start (ISO 8601).")] = None,
    corrupt: Annotated[int, _count("Frames with a flipped byte (CRC fails) (count).")] = 0,
    drop: Annotated[int, _count("Gaps of dropped frames (sequence and unit time jump) "
                                "(count).")] = 0,
    drop_max_frames: Annotated[int, _count("Longest gap (frames).", 1)] = 5,
    duplicate: Annotated[int, _count("Exact repeats of a frame (count).")] = 0,
    garbage_bytes: Annotated[int, _count("Junk before the first frame (bytes).")] = 0,
    truncate_last: Annotated[bool, typer.Option(help="Cut the last frame short.",
                                                rich_help_panel=_FAULT)] = False,
    other_type: Annotated[int, _count("CRC-valid frames of type 0x02 to be skipped "
                                      "(count).")] = 0,
    invalid_status: Annotated[int, _count("Spans with one sensor-valid status bit cleared "
                                          "(count).")] = 0,
    invalid_status_max_samples: Annotated[int, _count("Longest invalid span (samples).", 1)] = 50,
    nan: Annotated[int, _count("Frames with a NaN increment and a valid CRC (count).")] = 0,
    bit_failed: Annotated[int, _count("Spans with status bit 8 (built-in test failed) set "
                                      "(count).")] = 0,
    resync: Annotated[int, _count("Junk inserted between two frames (count).")] = 0,
    resync_max_bytes: Annotated[int, _count("Longest inserted junk (bytes).", 1)] = 30,
    fault_seed: Annotated[int | None, typer.Option(help="Seed of the fault positions "
                                                        "(default: --seed).", min=0,
                                                   rich_help_panel=_FAULT,
                                                   show_default=False)] = None,
    sep: Annotated[Separator, typer.Option(
        help="Text form: column separator.")] = Separator.semicolon,
    decimal: Annotated[DecimalMark | None, typer.Option(
        help="Text form: decimal mark (default: ',' with sep ';', '.' with sep ',')",
        show_default=False)] = None,
    overwrite: Annotated[bool, typer.Option(
        help="Replace OUT, its truth and its session file if they exist.")] = False,
    json_out: Annotated[bool, typer.Option("--json", help="Print the truth written as JSON.")]
    = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing on success.")]
    = False,
) -> None:
    """Simulate a stationary unit and write a dump (bin or csv) plus OUT.truth.json."""
    from pipeline.sim import simulate as sim

    def triplet(text: str | None, option: str) -> tuple[float, float, float] | None:
        return None if text is None else parse_triplet(text, option)

    def misalign(text: str | None, option: str) -> Mat3 | None:
        return None if text is None else sim.parse_misalign(text, option)

    if out.suffix.lower() not in (".bin", ".csv", ".txt"):
        raise PipelineError(f"{out}: expected a dump file name ending in .bin, .csv or .txt")
    cfg = sim.config_from_options(preset.value, {
        "duration_s": duration_s, "rate_hz": rate_hz, "latitude_deg": latitude_deg,
        "longitude_deg": longitude_deg, "height_m": height_m, "heading_deg": heading_deg,
        "pitch_deg": pitch_deg, "roll_deg": roll_deg,
        "gyro_bias_dph": triplet(gyro_bias_dph, "--gyro-bias-dph"),
        "accel_bias_ug": triplet(accel_bias_ug, "--accel-bias-ug"),
        "gyro_scale_ppm": triplet(gyro_scale_ppm, "--gyro-scale-ppm"),
        "gyro_misalign_rad": misalign(gyro_misalign_rad, "--gyro-misalign-rad"),
        "accel_scale_ppm": triplet(accel_scale_ppm, "--accel-scale-ppm"),
        "accel_misalign_rad": misalign(accel_misalign_rad, "--accel-misalign-rad"),
        "arw_dpsh": arw_dpsh, "vrw_mpsh": vrw_mpsh,
        "gyro_bias_rw_dph_per_sqrt_h": gyro_bias_rw_dph_per_sqrt_h,
        "accel_bias_rw_ug_per_sqrt_h": accel_bias_rw_ug_per_sqrt_h,
        "gyro_quantization_urad": gyro_quantization_urad,
        "accel_quantization_mps": accel_quantization_mps,
        "gyro_bias_instability_dph": gyro_bias_instability_dph,
        "accel_bias_instability_ug": accel_bias_instability_ug,
        "flicker_tau_min_s": flicker_tau_min_s, "flicker_tau_max_s": flicker_tau_max_s,
        "gyro_rate_ramp_dphph": gyro_rate_ramp_dphph,
        "accel_rate_ramp_ugph": accel_rate_ramp_ugph,
        "gyro_temp_coeff_dph_per_c": triplet(gyro_temp_coeff_dph_per_c,
                                             "--gyro-temp-coeff-dph-per-c"),
        "temp_start_c": temp_start_c, "temp_end_c": temp_end_c, "temp_tau_s": temp_tau_s,
        "temp_noise_c": temp_noise_c, "seed": seed, "time_start_s": time_start_s,
        "sequence_start": sequence_start, "serial": serial, "unit": unit, "start_utc": start_utc,
    })
    faults = sim.FaultSpec(
        corrupt=corrupt, drop=drop, drop_max_frames=drop_max_frames, duplicate=duplicate,
        garbage_bytes=garbage_bytes, truncate_last=truncate_last, other_type=other_type,
        invalid_status=invalid_status, invalid_status_max_samples=invalid_status_max_samples,
        nan=nan, bit_failed=bit_failed, resync=resync, resync_max_bytes=resync_max_bytes,
        seed=cfg.seed if fault_seed is None else fault_seed,
    )
    mark = decimal.value if decimal is not None else ("," if sep is Separator.semicolon else ".")
    truth = sim.simulate_to_file(cfg, out, format.value if format else None, faults,
                                 sep=sep.value, decimal=mark, overwrite=overwrite)
    if json_out:
        import json

        typer.echo(json.dumps({"dump": str(out), "truth": str(sim.truth_path_for(out)),
                               "session": str(sim.session_path_for(out)), **truth}, indent=2))
    elif not quiet:
        eff = ", ".join(f"{b:+.4f}" for b in truth["effective_gyro_bias_dph"])
        typer.echo(f"wrote {out} ({truth['dump']['format']}, {truth['n_samples']} samples, "
                   f"{len(truth['injected_faults'])} faults), {sim.truth_path_for(out)} and "
                   f"{sim.session_path_for(out)}; "
                   f"effective gyro bias X,Y,Z = {eff} deg/h")


# --- ingest / inspect -----------------------------------------------------------------------
# (owned by the ingest stage; see pipeline/ingest/ and pipeline/archive/)

_SESSION = "Session (override the dump's header)"

def operator_session(serial: str | None, latitude_deg: float | None,
                     longitude_deg: float | None, height_m: float | None,
                     heading_deg: float | None, heading_sigma_deg: float | None = None
                     ) -> Session:
    """The session facts given on the command line (unset ones None)."""
    from pipeline.core.session import Session

    return Session(serial=serial, latitude_deg=latitude_deg, longitude_deg=longitude_deg,
                   height_m=height_m, heading_ref_deg=heading_deg,
                   heading_ref_sigma_deg=heading_sigma_deg)


# Options shared by several commands, written once.
SerialOpt = Annotated[str | None, typer.Option(help="Unit serial number.",
                                               rich_help_panel=_SESSION)]
LatOpt = Annotated[float | None, typer.Option(
    help="Geodetic latitude (deg, -90..90).", rich_help_panel=_SESSION,
    parser=finite(-90.0, 90.0, unit="deg"))]
LonOpt = Annotated[float | None, typer.Option(
    help="Longitude (deg, -180..360).", rich_help_panel=_SESSION,
    parser=finite(-180.0, 360.0, unit="deg"))]
HeightOpt = Annotated[float | None, typer.Option(
    help="Height above the ellipsoid (m, -1000..20000).", rich_help_panel=_SESSION,
    parser=finite(-1000.0, 20000.0, unit="m"))]
HeadingOpt = Annotated[float | None, typer.Option(
    help="Reference heading of body Y, clockwise from true north (deg, -360..360).",
    rich_help_panel=_SESSION, parser=finite(-360.0, 360.0, unit="deg"))]
HeadingSigmaOpt = Annotated[float | None, typer.Option(
    help="1 sigma of the reference heading (deg; session key heading_ref_sigma_deg; default 0): "
         "a floor of the gyro-bias sigmas.", rich_help_panel=_SESSION, show_default=False,
    parser=finite(0.0, 360.0, unit="deg"))]
SessionFileOpt = Annotated[Path | None, typer.Option(
    "--session", help="Session TOML file (keys as the session record; default: "
    "DUMP.session.toml beside the dump if there is one).",
    rich_help_panel=_SESSION, show_default=False, exists=True, dir_okay=False)]
TruthOpt = Annotated[Path | None, typer.Option(
    help="Simulator truth JSON (default: DUMP.truth.json if it exists).", show_default=False,
    exists=True, dir_okay=False)]
StartUtcOpt = Annotated[str | None, typer.Option(
    help="UTC of unit time 0 (ISO 8601); MCAP log times are offset by it.",
    rich_help_panel=_SESSION)]
RawRateOpt = Annotated[float, typer.Option(
    "--raw-rate", help="Points per second of /imu/data to show, as block means with "
    "min/max envelopes (Hz); at most 400,000 points a series, so a record over 11.1 h at "
    "10 Hz is shown at fewer a second.",
    parser=finite(0.0, lo_open=True, unit="Hz"))]
MagnifyOpt = Annotated[float | None, typer.Option(
    help="Factor on the attitude error in the 3D view of the unit (default: automatic, "
         "the largest error shown as ~20 deg).", show_default=False,
    parser=finite(0.0, lo_open=True))]
WebPortOpt = Annotated[int, typer.Option(help="--serve: HTTP port of the web viewer.",
                                         min=1, max=65535)]
GrpcPortOpt = Annotated[int, typer.Option(help="--serve: gRPC port of the data server.",
                                          min=1, max=65535)]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print the result as JSON.")]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing on success.")]


@app.command("ingest")
def ingest_command(
    dump: Annotated[Path, typer.Argument(help="Unit dump: binary frames (.bin), vendor text "
                                              "export (.csv/.txt) or PSINS .imu; the form is "
                                              "detected from the content.", show_default=False)],
    output: Annotated[Path, typer.Option("-o", "--output", help="Archive to write (.mcap).",
                                         show_default=False)],
    serial: SerialOpt = None,
    latitude_deg: LatOpt = None,
    longitude_deg: LonOpt = None,
    height_m: HeightOpt = None,
    heading_deg: HeadingOpt = None,
    session: SessionFileOpt = None,
    truth: TruthOpt = None,
    start_utc: StartUtcOpt = None,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing archive.")] = False,
    json_out: JsonOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """Decode a unit dump into an MCAP archive, reporting every fault found."""
    import json

    check_dump_input(dump)
    check_output_path(output, inputs=(dump,), overwrite=overwrite, suffix=".mcap", option="-o")
    from pipeline.ingest.stage import ingest

    freeze_imports()

    result = ingest(
        dump,
        output,
        session=operator_session(serial, latitude_deg, longitude_deg, height_m, heading_deg),
        session_file=session,
        truth=truth,
        start_utc=start_utc,
        overwrite=overwrite,
    )
    if json_out:
        typer.echo(json.dumps(result.to_json(), indent=2))
    elif not quiet:
        typer.echo(result.summary())


@app.command("inspect")
def inspect_command(
    archive: Annotated[Path, typer.Argument(help="Archive to describe (.mcap).",
                                            show_default=False)],
    json_out: JsonOpt = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing; the exit code "
                                        "says whether the archive is readable.")] = False,
) -> None:
    """Channels with schema and counts, time span, session (and where each fact came from),
    the latitude/heading a processed archive used, faults, records, attachments."""
    import json

    from pipeline.archive.inspect import format_inspection, inspect_archive

    check_archive_input(archive)
    info = inspect_archive(archive)
    if json_out:
        typer.echo(json.dumps(info, indent=2))
    elif not quiet:
        typer.echo(format_inspection(info))


# --- view -----------------------------------------------------------------------------------
# (owned by the viewer stage; see pipeline/view/)


@app.command("view")
def view_command(
    archive: Annotated[Path, typer.Argument(help="Processed archive (.mcap).", show_default=False)],
    save: Annotated[Path | None, typer.Option(
        help="Write the recording to this .rrd (default: <stem>.rrd next to the archive, unless "
             "--spawn or --serve is given).", show_default=False)] = None,
    spawn: Annotated[bool, typer.Option(help="Open a native Rerun viewer.")] = False,
    serve: Annotated[bool, typer.Option(
        help="Host the web viewer on localhost, print its address, stop on Ctrl-C.")] = False,
    raw_rate: RawRateOpt = 10.0,
    magnify: MagnifyOpt = None,
    web_port: WebPortOpt = 9090,
    grpc_port: GrpcPortOpt = 9876,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing .rrd.")] = False,
    json_out: Annotated[bool, typer.Option("--json", help="Print the .rrd written as JSON.")]
    = False,
    quiet: QuietOpt = False,
) -> None:
    """Show a processed archive on a Rerun timeline (.rrd file, native or web viewer)."""
    import json

    from pipeline.view import view

    check_archive_input(archive)
    freeze_imports()

    def announce(line: str) -> None:
        # The serve address prints even with --quiet or --json (on stderr with --json).
        if line.startswith("wrote "):
            if not (quiet or json_out):
                typer.echo(line)
        else:
            typer.echo(line, err=json_out)

    rrd = view(archive, save=save, spawn=spawn, serve=serve, raw_rate_hz=raw_rate,
               magnify=magnify, overwrite=overwrite, web_port=web_port, grpc_port=grpc_port,
               announce=announce)
    if json_out:
        typer.echo(json.dumps({"archive": str(archive), "rrd": str(rrd) if rrd else None}))


# --- report ---------------------------------------------------------------------------------
# (the calibration certificate; see pipeline/certificate/)

_REPORT = "Report"
SpecOpt = Annotated[Path | None, typer.Option(
    "--spec", help="Unit specification (TOML, keys in docs/spec.md): each limit checked, "
    "exit code 3 when one fails or cannot be checked.", rich_help_panel=_REPORT,
    show_default=False, exists=True, dir_okay=False)]
PdfOpt = Annotated[Path | None, typer.Option(
    "--pdf", help="Also write the certificate as PDF here.", rich_help_panel=_REPORT,
    show_default=False)]
TargetSigmaOpt = Annotated[float | None, typer.Option(
    "--target-sigma-dph", help="Target 1 sigma (deg/h): the record length each method needs "
    "to reach it.", rich_help_panel=_REPORT, show_default=False,
    parser=finite(0.0, lo_open=True, unit="deg/h"))]


def spec_failed(result: object) -> None:
    """Exit with the spec's exit code when a spec was checked and did not pass."""
    from pipeline.core.spec import SPEC_FAILED_EXIT_CODE

    spec = getattr(result, "spec", None)
    if spec is not None and not spec.passed:
        bad = sum(1 for r in spec.rows if r.verdict != "pass")
        raise PipelineError(
            f"{spec.spec_name or 'spec'}: {spec.verdict} ({bad} of {len(spec.rows)} limits "
            "fail or cannot be checked; see the report)", exit_code=SPEC_FAILED_EXIT_CODE)


# --- process --------------------------------------------------------------------------------
# (the process stage; see pipeline/process/stage.py)

_METHOD = "Method"
_PASSPORT = "Passport"


def parse_process_options(
    *,
    align_s: float,
    control_s: str,
    gains: str | None,
    loop: str | None,
    passport: Path | None,
    passport_out: Path | None,
    passport_method: PassportMethod | str,
    verify: Path | None,
    allow_motion: bool,
    gaps: GapPolicy | str,
    overwrite: bool,
    session: Session,
) -> ProcessOptions:
    """ProcessOptions from the CLI's values (``--control-s all``, ``--gains auto|K1,K2,K3``,
    ``--loop OMEGA0,ZETA,TAU``); shared by ``process``, ``run`` and ``batch``. Everything is
    checked here, before any file is written: the passport is read, the verification archive
    opened."""
    from pipeline.nav.gains import DEFAULT_GAINS, LoopGains
    from pipeline.process.passport import load_passport
    from pipeline.process.stage import ProcessOptions

    control = None if control_s.strip().lower() == "all" else float(control_s)
    if gains is not None and loop is not None:
        raise PipelineError("--gains and --loop both given; use one")
    chosen: LoopGains | None = DEFAULT_GAINS
    if gains == "auto":
        chosen = None
    elif gains is not None:
        chosen = LoopGains(*parse_numbers(gains, GAINS_NAMES, GAINS_UNITS, positive=True))
    loop_triplet = None
    if loop is not None:
        omega0, zeta, tau = parse_numbers(loop, LOOP_NAMES, LOOP_UNITS, positive=True)
        loop_triplet = (omega0, zeta, tau)
    if passport is not None:
        load_passport(passport)
    if passport_out is not None and passport_out.suffix.lower() != ".toml":
        raise PipelineError(f"--passport-out {passport_out}: expected a file name ending in "
                            ".toml")
    if verify is not None:
        check_archive_input(verify, option="--verify")
    return ProcessOptions(
        loop=loop_triplet,
        align_s=align_s,
        control_s=control,
        gains=chosen,
        passport_in=passport,
        passport_out=passport_out,
        passport_method=PassportMethod(passport_method).value,
        verify=verify,
        session=session,
        allow_motion=allow_motion,
        gaps=GapPolicy(gaps).value,
        overwrite=overwrite,
    )


def _control_s(text: str) -> str:
    if str(text).strip().lower() == "all":
        return "all"
    finite(0.0, lo_open=True, unit="s")(text)
    return str(text)


GAINS_NAMES, GAINS_UNITS = "K1,K2,K3", "1/s, 1/m, 1/s"
LOOP_NAMES, LOOP_UNITS = "OMEGA0,ZETA,TAU", "rad/s, -, s"

AlignOpt = Annotated[float, typer.Option(
    "--align-s", help="Levelling span at the start of the record (s).", rich_help_panel=_METHOD,
    parser=finite(0.0, lo_open=True, unit="s"))]
ControlOpt = Annotated[str, typer.Option(
    "--control-s", help="Duration of control after alignment (s), or 'all'.",
    rich_help_panel=_METHOD, parser=_control_s)]
GainsOpt = Annotated[str | None, typer.Option(
    "--gains", help=f"Control gains {GAINS_NAMES} ({GAINS_UNITS}), or 'auto' (chosen from the "
    "record's noise). Default 0.40,4.1e-3,0.20.", rich_help_panel=_METHOD, show_default=False,
    parser=numbers(GAINS_NAMES, GAINS_UNITS, positive=True, keywords=("auto",)))]
LoopOpt = Annotated[str | None, typer.Option(
    "--loop", help=f"Loop as {LOOP_NAMES} ({LOOP_UNITS}); the gains follow from it.",
    rich_help_panel=_METHOD, show_default=False,
    parser=numbers(LOOP_NAMES, LOOP_UNITS, positive=True))]
GapsOpt = Annotated[GapPolicy, typer.Option(
    "--gaps", help="Lost samples: 'fill' short gaps (<= 1 s) with the local mean and use the "
    "longest span without longer ones, 'span' use the longest gap-free span, 'refuse'.",
    rich_help_panel=_METHOD)]
MotionOpt = Annotated[bool, typer.Option(
    "--allow-motion", help="Go on even when the unit moved during the record.",
    rich_help_panel=_METHOD)]
PassportOpt = Annotated[Path | None, typer.Option(
    "--passport", help="The unit's current passport (TOML); default: a blank one.",
    rich_help_panel=_PASSPORT, show_default=False, exists=True, dir_okay=False)]
PassportMethodOpt = Annotated[PassportMethod, typer.Option(
    "--passport-method", help="Estimate folded into the passport: auto (smallest 1 sigma), "
    "controlled, traditional or direct.", rich_help_panel=_PASSPORT)]
VerifyOpt = Annotated[Path | None, typer.Option(
    "--verify", help="An independent archive of the same unit to score the estimates on.",
    rich_help_panel=_METHOD, show_default=False, exists=True, dir_okay=False)]


@app.command("process")
def process_command(
    archive: Annotated[Path, typer.Argument(help="Archive written by ingest (.mcap).",
                                            show_default=False)],
    output: Annotated[Path | None, typer.Option(
        "-o", "--output", help="Processed archive (default: ARCHIVE stem + .processed.mcap).",
        show_default=False)] = None,
    align_s: AlignOpt = 60.0,
    control_s: ControlOpt = "60",
    gains: GainsOpt = None,
    loop: LoopOpt = None,
    passport: PassportOpt = None,
    passport_out: Annotated[Path | None, typer.Option(
        "--passport-out", help="Write the new passport (TOML) here.",
        rich_help_panel=_PASSPORT, show_default=False)] = None,
    passport_method: PassportMethodOpt = PassportMethod.auto,
    verify: VerifyOpt = None,
    spec: SpecOpt = None,
    target_sigma_dph: TargetSigmaOpt = None,
    allow_motion: MotionOpt = False,
    gaps: GapsOpt = GapPolicy.FILL,
    serial: SerialOpt = None,
    latitude_deg: LatOpt = None,
    longitude_deg: LonOpt = None,
    height_m: HeightOpt = None,
    heading_deg: HeadingOpt = None,
    heading_sigma_deg: HeadingSigmaOpt = None,
    overwrite: Annotated[bool, typer.Option(help="Replace existing outputs.")] = False,
    json_out: JsonOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """Run both modes and the three estimators; write the processed archive (with the
    calibration certificate attached as report.html) and passport.

    Exit code 0, 2 for a user error, 3 when --spec is given and a limit fails or cannot be
    checked (the archive is written first).
    """
    import dataclasses
    import json

    check_archive_input(archive)  # before the navigator's (slow) import
    from pipeline.process.stage import default_processed_path, process

    freeze_imports()

    opts = parse_process_options(
        align_s=align_s, control_s=control_s, gains=gains, loop=loop, passport=passport,
        passport_out=passport_out, passport_method=passport_method, verify=verify,
        allow_motion=allow_motion, gaps=gaps, overwrite=overwrite,
        session=operator_session(serial, latitude_deg, longitude_deg, height_m, heading_deg,
                                 heading_sigma_deg),
    )
    opts = dataclasses.replace(opts, report=True, spec=spec, target_sigma_dph=target_sigma_dph)
    result = process(archive, output or default_processed_path(archive), opts)
    if json_out:
        typer.echo(json.dumps(result.to_json(), indent=2))
    elif not quiet:
        typer.echo(result.summary())
    spec_failed(result.report)


@app.command("report")
def report_command(
    archive: Annotated[Path, typer.Argument(help="Processed archive (.mcap).",
                                            show_default=False)],
    output: Annotated[Path, typer.Option("-o", "--output", help="Certificate to write (.html).",
                                         show_default=False)],
    pdf: PdfOpt = None,
    spec: SpecOpt = None,
    target_sigma_dph: TargetSigmaOpt = None,
    overwrite: Annotated[bool, typer.Option(help="Replace existing outputs.")] = False,
    json_out: JsonOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """The unit's calibration certificate (HTML, optional PDF) from a processed archive.

    Exit code 0, 2 for a user error, 3 when --spec is given and a limit fails or cannot be
    checked.
    """
    import json

    check_archive_input(archive)
    check_output_path(output, inputs=(archive,), overwrite=overwrite, suffix=".html",
                      option="-o")
    if pdf is not None:
        check_output_path(pdf, inputs=(archive,), overwrite=overwrite, suffix=".pdf",
                          option="--pdf")
    from pipeline.certificate.stage import report

    freeze_imports()
    result = report(archive, output, pdf=pdf, spec=spec, target_sigma_dph=target_sigma_dph,
                    overwrite=overwrite)
    if json_out:
        typer.echo(json.dumps(result.to_json(), indent=2))
    elif not quiet:
        typer.echo(result.summary())
    spec_failed(result)


# --- run / batch ----------------------------------------------------------------------------
# (the whole pipeline; see pipeline/run.py and pipeline/batch/stage.py)


def _progress_enabled(quiet: bool, json_out: bool) -> bool:
    """Progress bars on a terminal only, and never with --quiet or --json."""
    return not quiet and not json_out and sys.stderr.isatty()


@app.command("run")
def run_command(
    dump: Annotated[Path, typer.Argument(help="Unit dump (.bin, .csv/.txt, .imu) or a raw "
                                              "archive (.mcap).", show_default=False)],
    outdir: Annotated[Path, typer.Option("-o", "--outdir", help="Directory for the outputs.")]
    = Path("."),
    session: SessionFileOpt = None,
    truth: TruthOpt = None,
    start_utc: StartUtcOpt = None,
    align_s: AlignOpt = 60.0,
    control_s: ControlOpt = "60",
    gains: GainsOpt = None,
    loop: LoopOpt = None,
    passport: PassportOpt = None,
    passport_method: PassportMethodOpt = PassportMethod.auto,
    verify: VerifyOpt = None,
    spec: SpecOpt = None,
    pdf: PdfOpt = None,
    target_sigma_dph: TargetSigmaOpt = None,
    allow_motion: MotionOpt = False,
    gaps: GapsOpt = GapPolicy.FILL,
    raw_rate: RawRateOpt = 10.0,
    magnify: MagnifyOpt = None,
    spawn: Annotated[bool, typer.Option(help="Then open the recording in a native viewer.")]
    = False,
    serve: Annotated[bool, typer.Option(
        help="Then host the web viewer on localhost, print its address, stop on Ctrl-C.")]
    = False,
    web_port: WebPortOpt = 9090,
    grpc_port: GrpcPortOpt = 9876,
    serial: SerialOpt = None,
    latitude_deg: LatOpt = None,
    longitude_deg: LonOpt = None,
    height_m: HeightOpt = None,
    heading_deg: HeadingOpt = None,
    heading_sigma_deg: HeadingSigmaOpt = None,
    overwrite: Annotated[bool, typer.Option(help="Replace existing outputs.")] = False,
    json_out: JsonOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """Ingest, process and view one dump: archive, processed archive, .rrd, passport and the
    calibration certificate (<stem>.report.html, also attached to the processed archive).

    Exit code 0, 2 for a user error, 3 when --spec is given and a limit fails or cannot be
    checked (every output is written first).
    """
    import dataclasses
    import json

    check_input_file(dump, RUN_KINDS, directory_hint=RUN_DIRECTORY_HINT)  # before slow imports
    from pipeline.run import run

    freeze_imports()
    operator = operator_session(serial, latitude_deg, longitude_deg, height_m, heading_deg,
                                heading_sigma_deg)
    opts = parse_process_options(
        align_s=align_s, control_s=control_s, gains=gains, loop=loop, passport=passport,
        passport_out=None, passport_method=passport_method, verify=verify,
        allow_motion=allow_motion, gaps=gaps, overwrite=overwrite, session=operator,
    )
    opts = dataclasses.replace(opts, spec=spec, target_sigma_dph=target_sigma_dph)

    def run_with(progress: Callable[[str], None] | None = None) -> RunResult:
        return run(dump, outdir, session=operator, session_file=session, truth=truth,
                   start_utc=start_utc, process_options=opts, raw_rate_hz=raw_rate,
                   magnify=magnify, overwrite=overwrite, pdf=pdf, progress=progress)

    if _progress_enabled(quiet, json_out):
        from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

        with Progress(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(),
                      transient=True) as bar:
            task = bar.add_task("starting", total=None)
            result = run_with(lambda stage: bar.update(task, description=stage))
    else:
        result = run_with()
    if json_out:
        typer.echo(json.dumps(result.to_json(), indent=2))
    elif not quiet:
        typer.echo(result.summary())
    if spawn or serve:
        from pipeline.view.sinks import serve_web, spawn_viewer
        # The outputs are complete and stay, whatever the viewer does.

        if spawn:
            spawn_viewer(result.paths.rrd)
        if serve:
            serve_web(result.paths.rrd, web_port=web_port, grpc_port=grpc_port,
                      announce=typer.echo)
    spec_failed(result.processed.report)


@app.command("batch")
def batch_command(
    inputs: Annotated[str, typer.Argument(help="A directory of dumps/archives, or a glob "
                                               "(quote it).", show_default=False)],
    outdir: Annotated[Path, typer.Option("-o", "--outdir", help="Directory for the outputs "
                                         "and the fleet table.", show_default=False)],
    fleet: Annotated[Path | None, typer.Option(
        "--fleet", help="Fleet table to add the rows to (.parquet; a CSV copy is written "
        "beside it). Inputs already in it (same sha256) are not processed again unless "
        "--overwrite. (default: OUTDIR/fleet.parquet)", show_default=False)] = None,
    engine: Annotated[str, typer.Option(
        "--engine", help="Where the units run: local (a process pool on this machine) or dask "
        "(one task per unit on a Dask cluster).")] = "local",
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", help="--engine dask: address of the Dask scheduler, e.g. "
        "tcp://host:8786 (default: a local cluster of --jobs worker processes).",
        show_default=False)] = None,
    jobs: Annotated[int | None, typer.Option(
        "--jobs", "-j", help="Parallel processes (default: one per core).", min=1,
        show_default=False)] = None,
    session: SessionFileOpt = None,
    align_s: AlignOpt = 60.0,
    control_s: ControlOpt = "60",
    gains: GainsOpt = None,
    loop: LoopOpt = None,
    allow_motion: MotionOpt = False,
    gaps: GapsOpt = GapPolicy.FILL,
    overwrite: Annotated[bool, typer.Option(
        help="Replace existing outputs, and process again inputs already in the fleet "
             "table.")] = False,
    json_out: JsonOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """Run many dumps in parallel; add their rows to the fleet table (fleet.parquet + .csv).

    Each unit's own DUMP.session.toml beside its dump (serial, start time) wins over
    --session (what all units share). Exit code 1 when any row of this batch failed.
    """
    import json

    from pipeline.batch.engines import ENGINES
    from pipeline.batch.stage import batch
    from pipeline.core.session import Session

    freeze_imports()
    if engine not in ENGINES:
        raise PipelineError(f"--engine: expected one of {', '.join(ENGINES)}, got {engine!r}")
    if scheduler is not None and engine != "dask":
        raise PipelineError("--scheduler: only with --engine dask")
    opts = parse_process_options(
        align_s=align_s, control_s=control_s, gains=gains, loop=loop, passport=None,
        passport_out=None, passport_method=PassportMethod.auto, verify=None,
        allow_motion=allow_motion,
        gaps=gaps, overwrite=overwrite, session=Session(),
    )
    chatty = not quiet and not json_out

    def report(done: int, total: int, row: dict) -> None:
        if chatty:
            state = "ok" if row["status"] == "ok" else f"error: {row['error']}"
            typer.echo(f"[{done}/{total}] {row['input']}: {state}", err=True)

    result = batch(inputs, outdir, fleet=fleet, jobs=jobs, engine=engine, scheduler=scheduler,
                   process_options=opts, session_file=session,
                   overwrite=overwrite, progress=report)
    if json_out:
        typer.echo(json.dumps({
            "rows": result.rows.to_dicts(), "skipped": [
                {"input": str(p), "reason": why} for p, why in result.skipped],
            "replaced": result.replaced, "fleet": str(result.fleet_path),
            "fleet_rows": result.fleet.height,
        }, indent=2, default=str))
    elif not quiet:
        from pipeline.batch.stage import fleet_text

        if result.rows.height:
            typer.echo(fleet_text(result.rows))
        for line in result.notes():
            typer.echo(line)
        typer.echo(f"fleet table: {result.fleet_path} ({result.fleet.height} rows; "
                   f"{result.rows.height} from this batch), {result.csv_path}")
    if result.failed:
        raise PipelineError(f"{result.failed} of {result.rows.height} input(s) of this batch "
                            f"failed; see the error rows of {result.fleet_path}", exit_code=1)


@app.command("fleet")
def fleet_command(
    table: Annotated[Path, typer.Argument(help="Fleet table written by pipeline batch "
                                              "(.parquet).", show_default=False)],
    output: Annotated[Path | None, typer.Option(
        "-o", "--output", help="The page to write (.html).", show_default=False)] = None,
    spec: Annotated[Path | None, typer.Option(
        "--spec", help="Specification TOML (as for pipeline report): pass/fail counts.",
        show_default=False)] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing page.")] = False,
    json_out: JsonOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """Fleet analytics: repeatability and drift per serial, distributions, outliers, spec."""
    import json

    from pipeline.core.fileio import atomic_output, check_output_path
    from pipeline.fleet.analytics import analyse
    from pipeline.fleet.table import read_fleet

    if output is None and not json_out:
        raise PipelineError("-o/--output: give the page to write (.html), or --json")
    if output is not None:
        if output.suffix.lower() not in (".html", ".htm"):
            raise PipelineError(f"-o/--output: {output}: expected an .html path")
        check_output_path(output, inputs=(table,), overwrite=overwrite)
    parsed = None
    if spec is not None:
        from pipeline.core.spec import load_spec

        parsed = load_spec(spec)
    fleet = read_fleet(table)
    analysis = analyse(fleet, parsed)
    if output is not None:
        from pipeline.fleet.page import render_page

        html = render_page(fleet, analysis, table)
        with atomic_output(output) as tmp:
            tmp.write_text(html, encoding="utf-8")
    if json_out:
        typer.echo(json.dumps(analysis.to_json(), indent=2))
    elif not quiet:
        flagged = analysis.flagged()
        typer.echo(f"{analysis.serials} serials, {analysis.sessions} sessions, "
                   f"{analysis.failed_rows} failed rows; {flagged['serial'].n_unique()} serials "
                   f"flagged (sessions scatter more than their 1 sigma), "
                   f"{analysis.outliers.height} outlier values")
        if analysis.spec_name is not None:
            c = analysis.latest_counts
            typer.echo(f"spec {analysis.spec_name}: latest session per serial PASS {c['PASS']}, "
                       f"FAIL {c['FAIL']}, INCOMPLETE {c['INCOMPLETE']}")
        if output is not None:
            typer.echo(f"wrote {output}")


def _error(message: object) -> None:
    """One line on stderr, whatever the message holds."""
    text = " ".join(str(message).split())
    text = text.replace(": Value error, ", ": ")  # typer's wording for a refused choice
    print(f"pipeline: error: {text}", file=sys.stderr)


def main(argv: list[str] | None = None) -> None:
    """Entry point of the console script and of ``python -m pipeline``: the one place where
    mistakes become one line on stderr and an exit code, for every command.

    A usage error (unknown option, a value the parser refuses: choices, ranges, NaN) names the
    option as typed, exit 2; a PipelineError its own code (2, or 1 for a calibration that
    failed or a failed batch row); any OSError the path and the OS's reason, exit 2; Ctrl-C
    exits 130, SIGTERM 143, SIGHUP 129 (:mod:`pipeline.cli.stopping`). Directories made for
    the outputs of a failed command are removed if empty.
    Start-up sets the allocators' page policy (:mod:`pipeline.cli.memory`); at exit every object is
    frozen, so the shutdown collects nothing (:mod:`pipeline.cli.collector`).
    A traceback is left only for a bug (any other exception).
    """
    code = EXIT_OK
    small_pages()
    handle_stop_signals()
    show_notes_on_stderr()
    prompt_purge()
    skip_exit_collections()
    try:
        result = app(args=argv, prog_name="pipeline", standalone_mode=False)
        code = result if isinstance(result, int) else EXIT_OK
    except typer.TyperException as exc:
        ctx = getattr(exc, "ctx", None)
        if type(exc).__name__ == "NoArgsIsHelpError" and ctx is not None:
            typer.echo(ctx.get_help())
            code = EXIT_USAGE
        else:
            hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
            show = getattr(exc, "format_message", None)
            typed = bad_value_message(exc, sys.argv[1:] if argv is None else argv)
            _error((typed or (show() if show else str(exc))) + hint)
            code = getattr(exc, "exit_code", EXIT_USAGE) or EXIT_USAGE
    except PipelineError as exc:
        _error(exc)
        code = exc.exit_code
    except BrokenPipeError:
        # stdout closed early (`pipeline inspect A.mcap | head`): stop quietly.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        code = EXIT_USAGE
    except OSError as exc:
        _error(os_error_message(exc))
        code = EXIT_USAGE
    except (KeyboardInterrupt, typer.Abort):
        code = EXIT_INTERRUPTED
    code = stopped_exit_code(code)
    if code != EXIT_OK:
        remove_created_dirs()
    sys.exit(code)

