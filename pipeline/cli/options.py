"""The CLI's option types and parsers, and the builder that declares each option once.

A command's options are :class:`inspect.Parameter` objects of ``Annotated[type,
typer.Option(...)]`` (:func:`option`, :func:`argument`); :func:`command` gives a command
function that takes ``**options`` the signature typer reads. An option shared by several
commands is declared here once, with its default; the simulator's options are made from its
configuration fields (:func:`options_from_fields`). Every option's flag is recorded in
:data:`FLAGS`, so the one error mapping (:func:`pipeline.cli.app.main`) shows a stage's field
as the flag that sets it.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from pipeline.core.errors import PipelineError
from pipeline.core.fields import FieldDoc, field_doc
from pipeline.core.vocabulary import DumpForm, GapPolicy, KalibrBound, PassportMethod, Procedure

F = TypeVar("F", bound=Callable[..., Any])

#: The flag of each option, by its parameter name (``align_s`` -> ``--align-s``).
FLAGS: dict[str, str] = {}
#: The default of an option that must be given.
REQUIRED: Any = inspect.Parameter.empty


# --- numbers: finite, in range, and lists of them -----------------------------------------


def finite(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
           hi_open: bool = False, unit: str = "") -> Callable[[str], float]:
    """A typer parser: a finite number (not NaN or inf) within [lo, hi] (open ends with
    ``lo_open``/``hi_open``); the parser's error names the option as typed."""
    bounds = FieldDoc(help="", unit=unit, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open)
    where = bounds.range_text()

    def parse(text: str | float) -> float:
        try:
            value = float(text)
        except ValueError:
            raise typer.BadParameter(f"{text!r} is not a number") from None
        if not math.isfinite(value):
            raise typer.BadParameter(f"{text!r}: expected a finite number in {where}")
        if not bounds.admits(value):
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


def time_source(text: str) -> str:
    """``--time``: header or log."""
    value = str(text).strip().lower()
    if value not in ("header", "log"):
        raise typer.BadParameter(f"{text!r}: expected header (the IMU messages' header stamps) "
                                 "or log (the times the bag logged them)")
    return value


def body_frame(text: str) -> str:
    """``--frame``: rfu, flu, frd or an explicit map AXES such as y,-x,z (checked here, so a
    bad one is refused before any work)."""
    from pipeline.ingest.frames import parse_frame

    try:
        return parse_frame(str(text), option="").frame
    except PipelineError as exc:
        raise typer.BadParameter(str(exc).strip()) from None


def control_s(text: str) -> str:
    """``--control-s``: a positive duration in seconds, or 'all'."""
    if str(text).strip().lower() == "all":
        return "all"
    finite(0.0, lo_open=True, unit="s")(text)
    return str(text)


# --- the builder ------------------------------------------------------------------------------


def flag_of(name: str, decls: Iterable[str] = ()) -> str:
    """The flag of parameter ``name`` as a message spells it: its declarations joined by '/'
    ("-o/--output"), else the --name typer gives it."""
    return "/".join(decls) or "--" + name.replace("_", "-")


def option(name: str, annotation: Any, default: Any, *decls: str,
           **settings: Any) -> inspect.Parameter:
    """One option: parameter ``name`` of type ``annotation`` with ``default``, declared as
    ``typer.Option(*decls, **settings)``; its flag goes into :data:`FLAGS`."""
    FLAGS.setdefault(name, flag_of(name, decls))
    return inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=default,
                             annotation=Annotated[annotation, typer.Option(*decls, **settings)])


def argument(name: str, annotation: Any, help: str) -> inspect.Parameter:
    """One required argument ``name`` (help shown, no default)."""
    return inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, annotation=Annotated[
        annotation, typer.Argument(help=help, show_default=False)])


Params = inspect.Parameter | Iterable[inspect.Parameter]


def command(*params: Params) -> Callable[[F], F]:
    """Give a command function that takes ``**options`` the signature of ``params``
    (parameters or groups of them, in the order ``--help`` lists them)."""
    flat: list[inspect.Parameter] = []
    for p in params:
        flat.extend([p] if isinstance(p, inspect.Parameter) else p)

    def decorate(fn: F) -> F:
        fn.__signature__ = inspect.Signature(flat, return_annotation=None)  # type: ignore[attr-defined]
        return fn

    return decorate


class Values:
    """The values typer passed to a command's ``**options``, read as attributes."""

    def __init__(self, options: Mapping[str, Any]) -> None:
        self._options = dict(options)

    def __getattr__(self, name: str) -> Any:
        try:
            return self._options[name]
        except KeyError:
            raise AttributeError(name) from None

    def get(self, name: str, default: Any = None) -> Any:
        """The value of ``name``, or ``default`` where the command has no such option."""
        return self._options.get(name, default)

    def pick(self, names: Iterable[str]) -> dict[str, Any]:
        """The values of ``names`` (those the command has)."""
        return {n: self._options[n] for n in names if n in self._options}


def options_from_fields(cls: type, *, keep_defaults: bool) -> list[inspect.Parameter]:
    """The options of the documented fields of dataclass ``cls``, in field order.

    A number is checked by :func:`finite` (floats) or typer's min/max (ints) with the field's
    bounds; a field of several numbers (its ``names``) is typed as text and checked by
    :func:`numbers`. ``keep_defaults``: the option's default is the field's (shown in
    ``--help``); otherwise None, so an option not given leaves the base configuration's value.
    A field whose doc names another ``flag`` becomes that option, default None.
    """
    params = []
    for field in dataclasses.fields(cls):
        doc = field_doc(field)
        if doc is None:
            continue
        name = doc.flag or field.name
        default = field.default if keep_defaults and not doc.flag else None
        settings: dict[str, Any] = {"help": doc.help, "rich_help_panel": doc.panel}
        if default is None:
            settings["show_default"] = False
        kind = field.type if isinstance(field.type, str) else field.type.__name__
        annotation: Any
        if doc.names:
            annotation, settings["parser"] = str, numbers(doc.names, doc.unit)
        elif kind == "float":
            annotation = float
            settings["parser"] = finite(doc.lo, doc.hi, lo_open=doc.lo_open,
                                        hi_open=doc.hi_open, unit=doc.unit)
        elif kind == "int":
            annotation = int
            settings.update(min=doc.lo, max=doc.hi)
        else:
            annotation = {"bool": bool, "str": str}[kind]
        if default is None:
            annotation = annotation | None
        params.append(option(name, annotation, default, **settings))
    return params


# --- options several commands share, declared once ----------------------------------------

SESSION = "Session (override the dump's header)"
METHOD = "Method"
PASSPORT = "Passport"
REPORT = "Report"
GAINS_NAMES, GAINS_UNITS = "K1,K2,K3", "1/s, 1/m, 1/s"
LOOP_NAMES, LOOP_UNITS = "OMEGA0,ZETA,TAU", "rad/s, -, s"

JSON = option("json_out", bool, False, "--json", help="Print the result as JSON.")
QUIET = option("quiet", bool, False, "--quiet", "-q", help="Print nothing on success.")
OUTPUT_FORMS = (JSON, QUIET)


def overwrite(help: str) -> inspect.Parameter:
    """--overwrite with the command's own sentence of what it replaces."""
    return option("overwrite", bool, False, help=help)


SERIAL = option("serial", str | None, None, help="Unit serial number.", rich_help_panel=SESSION)
SITE = (
    option("latitude_deg", float | None, None, help="Geodetic latitude (deg, -90..90).",
           rich_help_panel=SESSION, parser=finite(-90.0, 90.0, unit="deg")),
    option("longitude_deg", float | None, None, help="Longitude (deg, -180..360).",
           rich_help_panel=SESSION, parser=finite(-180.0, 360.0, unit="deg")),
    option("height_m", float | None, None, help="Height above the ellipsoid (m, -1000..20000).",
           rich_help_panel=SESSION, parser=finite(-1000.0, 20000.0, unit="m")),
    option("heading_deg", float | None, None,
           help="Reference heading of body Y, clockwise from true north (deg, -360..360).",
           rich_help_panel=SESSION, parser=finite(-360.0, 360.0, unit="deg")),
)
HEADING_SIGMA = option(
    "heading_sigma_deg", float | None, None,
    help="1 sigma of the reference heading (deg; session key heading_ref_sigma_deg; default 0): "
         "a floor of the gyro-bias sigmas.", rich_help_panel=SESSION, show_default=False,
    parser=finite(0.0, 360.0, unit="deg"))
ACCEL_BIAS_SIGMA = option(
    "accel_bias_sigma_ug", float | None, None,
    help="1 sigma of an accelerometer bias per axis the levelling carries (micro-g; session key "
         "accel_bias_sigma_ug; default 100): a floor of the gyro-bias sigmas.",
    rich_help_panel=SESSION, show_default=False, parser=finite(0.0, 1e6, unit="micro-g"))
#: The session facts an operator gives on the command line (process, run).
OPERATOR = (SERIAL, *SITE, HEADING_SIGMA, ACCEL_BIAS_SIGMA)
SESSION_FILE = option(
    "session", Path | None, None, "--session", help="Session TOML file (keys as the session "
    "record; default: DUMP.session.toml beside the dump if there is one).",
    rich_help_panel=SESSION, show_default=False, exists=True, dir_okay=False)
TRUTH = option("truth", Path | None, None,
               help="Simulator truth JSON (default: DUMP.truth.json if it exists).",
               show_default=False, exists=True, dir_okay=False)
START_UTC = option("start_utc", str | None, None,
                   help="UTC of unit time 0 (ISO 8601); MCAP log times are offset by it.",
                   rich_help_panel=SESSION)

ALIGN = option("align_s", float, 60.0, "--align-s",
               help="Levelling span at the start of the record (s).", rich_help_panel=METHOD,
               parser=finite(0.0, lo_open=True, unit="s"))
CONTROL = option("control_s", str, "60", "--control-s",
                 help="Duration of control after alignment (s), or 'all'.",
                 rich_help_panel=METHOD, parser=control_s)
GAINS = option(
    "gains", str | None, None, "--gains", help=f"Control gains {GAINS_NAMES} ({GAINS_UNITS}), "
    "or 'auto' (chosen from the record's noise). Default 0.40,4.1e-3,0.20.",
    rich_help_panel=METHOD, show_default=False,
    parser=numbers(GAINS_NAMES, GAINS_UNITS, positive=True, keywords=("auto",)))
LOOP = option("loop", str | None, None, "--loop",
              help=f"Loop as {LOOP_NAMES} ({LOOP_UNITS}); the gains follow from it.",
              rich_help_panel=METHOD, show_default=False,
              parser=numbers(LOOP_NAMES, LOOP_UNITS, positive=True))
GAPS = option(
    "gaps", GapPolicy, GapPolicy.FILL, "--gaps", help="Lost samples: 'fill' short gaps (<= 1 s) "
    "with the local mean and use the longest span without longer ones, 'span' use the longest "
    "gap-free span, 'refuse'.", rich_help_panel=METHOD)
PROCEDURE = option(
    "procedure", Procedure, Procedure.AUTO, "--procedure",
    help="Record kind: 'static' (one position: the gyro biases), 'multiposition' (static "
    "positions joined by rotations: the 24-coefficient error model) or 'auto' (recognised "
    "from the record; a session 'procedure' of one of these kinds counts too).",
    rich_help_panel=METHOD)
MOTION = option("allow_motion", bool, False, "--allow-motion",
                help="Go on even when the unit moved during the record.", rich_help_panel=METHOD)
PASSPORT_IN = option(
    "passport", Path | None, None, "--passport",
    help="The unit's current passport (TOML); default: a blank one.", rich_help_panel=PASSPORT,
    show_default=False, exists=True, dir_okay=False)
PASSPORT_OUT = option("passport_out", Path | None, None, "--passport-out",
                      help="Write the new passport (TOML) here.", rich_help_panel=PASSPORT,
                      show_default=False)
PASSPORT_METHOD = option(
    "passport_method", PassportMethod, PassportMethod.AUTO, "--passport-method",
    help="Estimate folded into the passport: auto (smallest 1 sigma), controlled, traditional "
         "or direct.", rich_help_panel=PASSPORT)
VERIFY = option(
    "verify", Path | None, None, "--verify",
    help="An independent archive of the same unit to score the estimates on.",
    rich_help_panel=METHOD, show_default=False, exists=True, dir_okay=False)

SPEC = option(
    "spec", Path | None, None, "--spec", help="Unit specification (TOML, keys in docs/spec.md): "
    "each limit checked, exit code 3 when one fails or cannot be checked.",
    rich_help_panel=REPORT, show_default=False, exists=True, dir_okay=False)
PDF = option("pdf", Path | None, None, "--pdf", help="Also write the certificate as PDF here.",
             rich_help_panel=REPORT, show_default=False)
TARGET_SIGMA = option(
    "target_sigma_dph", float | None, None, "--target-sigma-dph",
    help="Target 1 sigma (deg/h): the record length each method needs to reach it.",
    rich_help_panel=REPORT, show_default=False, parser=finite(0.0, lo_open=True, unit="deg/h"))

RAW_RATE = option(
    "raw_rate_hz", float, 10.0, "--raw-rate", help="Points per second of /imu/data to show, as "
    "block means with min/max envelopes (Hz); at most 400,000 points a series, so a record over "
    "11.1 h at 10 Hz is shown at fewer a second.", parser=finite(0.0, lo_open=True, unit="Hz"))
MAGNIFY = option(
    "magnify", float | None, None, help="Factor on the attitude error in the 3D view of the "
    "unit (default: automatic, the largest error shown as ~20 deg).", show_default=False,
    parser=finite(0.0, lo_open=True))
WEB_PORT = option("web_port", int, 9090, help="--serve: HTTP port of the web viewer.", min=1,
                  max=65535)
GRPC_PORT = option("grpc_port", int, 9876, help="--serve: gRPC port of the data server.", min=1,
                   max=65535)

SPAWN = option("spawn", bool, False, help="Open the recording in a native Rerun viewer.")
SERVE = option("serve", bool, False,
               help="Host the web viewer on localhost, print its address, stop on Ctrl-C.")
#: How a command shows the recording it makes (run, view): its sampling, a native or a web
#: viewer and the web viewer's ports.
VIEWER_OPTIONS = (RAW_RATE, MAGNIFY, SPAWN, SERVE, WEB_PORT, GRPC_PORT)

SOURCE = "Input"
INPUT_FORMAT = option(
    "input_format", DumpForm | None, None, "--format", help="The input's form (default: "
    "detected from the content): bin, text, psins (unit dumps), ros2-mcap, ros2-bag (a rosbag2 "
    "folder), ros1-bag, ulog (PX4 log), mat (MATLAB file); binary-spec (with --format-spec).",
    rich_help_panel=SOURCE, show_default=False)
FORMAT_SPEC = option(
    "format_spec", Path | None, None, "--format-spec", help="Format file (TOML) describing a "
    "unit's own dump: its 'binary' table gives the frames' layout, its 'text' table the "
    "columns (keys in docs/formats.md). --frame wins over the file's frame.",
    rich_help_panel=SOURCE, show_default=False, exists=True, dir_okay=False)
TOPIC = option("topic", str | None, None, "--topic", help="ROS bag: the sensor_msgs/msg/Imu "
               "topic (default: the only one).", rich_help_panel=SOURCE, show_default=False)
TEMPERATURE_TOPIC = option(
    "temperature_topic", str | None, None, "--temperature-topic",
    help="ROS bag: a sensor_msgs/msg/Temperature topic giving the samples' temperature.",
    rich_help_panel=SOURCE, show_default=False)
TIME = option("time", str, "header", "--time", help="ROS bag: sample times from the IMU "
              "messages' header stamps (header) or the bag's log times (log).",
              rich_help_panel=SOURCE, parser=time_source)
FRAME = option(
    "frame", str | None, None, "--frame", help="Body axes of the input: rfu, flu, frd or a map "
    "AXES such as y,-x,z (the project's X,Y,Z in the input's axes). Default: flu for ROS bags "
    "(REP 103), rfu for unit dumps.", rich_help_panel=SOURCE, show_default=False,
    parser=body_frame)
NO_ATTACH = option("no_attach", bool, False, "--no-attach", help="Do not attach the original "
                   "file to the archive (its sha256 is still recorded).",
                   rich_help_panel=SOURCE)
#: How a ROS bag is read (ingest, run); batch takes them but --format (its inputs are mixed).
SOURCE_OPTIONS = (INPUT_FORMAT, TOPIC, TEMPERATURE_TOPIC, TIME, FRAME, NO_ATTACH, FORMAT_SPEC)
BATCH_SOURCE_OPTIONS = SOURCE_OPTIONS[1:]

KALIBR = "Kalibr"
KALIBR_FILE = option(
    "kalibr", Path | None, None, "--kalibr", help="Also write Kalibr's imu.yaml here (.yaml): "
    "the noise densities and bias random walks in its continuous-time SI units, the worst axis.",
    rich_help_panel=KALIBR, show_default=False)
KALIBR_BOUND = option(
    "kalibr_bound", KalibrBound, KalibrBound.ESTIMATE, "--kalibr-bound",
    help="Which value --kalibr writes: the estimate, or the upper end of its 68 % (upper68) or "
         "95 % (upper95) interval, instead of an inflation factor.", rich_help_panel=KALIBR)
#: How ``pipeline noise`` reads its input: those of ingest but --no-attach (nothing is written);
#: --format-spec kept, so that a unit's own dump described by a format file is read as ingest
#: reads it.
NOISE_SOURCE_OPTIONS = tuple(o for o in SOURCE_OPTIONS if o is not NO_ATTACH)
