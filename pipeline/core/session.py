"""Operator facts for ingest: the session TOML file, and the simulator truth file.

Session file (TOML, top level or a ``[session]`` table), keys as the Session fields::

    unit = "BINS-TEK"
    serial = "0173"
    site = "plant 2, stand 4"
    latitude_deg = 55.7558
    longitude_deg = 37.6173
    height_m = 156.0
    heading_ref_deg = 0.0      # or heading_deg; body Y clockwise from true north [deg]
    heading_ref_sigma_deg = 0.05  # 1 sigma of that reference [deg] (0 when not given)
    accel_bias_sigma_ug = 50.0  # 1 sigma of an accelerometer bias per axis [ug] (100 if not given)
    rate_hz = 100.0
    start_utc = "2011-02-03T09:15:00Z"
    procedure = "TP-17"         # test procedure id, its revision and the operator: free text,
    procedure_revision = "C"    # shown on the calibration certificate
    operator = "I. Petrova"
    commanded_rotations = ["X+90", "X+90", "Y-180"]  # a multi-position sequence, optional

``commanded_rotations`` (a list, or one comma-separated string) is the rotation a turntable was
commanded to make between consecutive static positions, in order: a body axis X, Y or Z and a
signed angle [deg]. It is never required; given, the multi-position fit checks the rotations it
found against it (:func:`parse_rotations`; the process stage says where they differ).

``procedure`` has a second use: the values ``static``, ``multiposition`` and ``auto`` name the
kind of record (as ``--procedure`` does, which wins) and are not a test procedure id; any other
value stays the test procedure id shown on the certificate, and the kind is then ``auto``
(recognised from the record; :func:`procedure_kind`). Files written before this use keep
working unchanged.

A session file beside a dump, ``DUMP.session.toml`` (``u.bin`` -> ``u.bin.session.toml``, the
rule of ``DUMP.truth.json``), is read by ingest without being asked; ``pipeline simulate``
writes one for the unit it simulated.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.core.errors import PipelineError
from pipeline.core.vocabulary import (
    SESSION_SOURCE_RECORD,  # noqa: F401 - the record name
    SESSION_SUFFIX,
    sidecar_path,
)


@dataclass
class Session:
    """Facts about a recording that the samples do not carry (docs/design.md §3.2 `session` record).

    Angles in degrees, height in metres; ``heading_ref_deg`` is the known heading of the body
    Y axis, clockwise from true north, that the case was pointed to; ``heading_ref_sigma_deg``
    its 1 sigma uncertainty (a floor of every gyro-bias sigma: an east-pointing gyro's bias
    moves by Earth rate x cos(latitude) per radian of heading error); ``site``
    names the plant or stand (free text, for the fleet table); ``procedure``,
    ``procedure_revision`` and ``operator`` identify the test procedure and who ran it (free
    text, shown on the calibration certificate); ``accel_bias_sigma_ug`` the 1 sigma of an
    accelerometer bias per axis the levelling carries (a floor of the gyro-bias sigmas; None:
    not given, the calibration assumes :data:`pipeline.nav.settings.ACCEL_BIAS_SIGMA_UG`);
    ``commanded_rotations`` a multi-position sequence's commanded rotations, "X+90, Y-180"
    (module docstring).
    """

    unit: str | None = None
    serial: str | None = None
    site: str | None = None
    latitude_deg: float | None = None
    longitude_deg: float | None = None
    height_m: float | None = None
    heading_ref_deg: float | None = None
    rate_hz: float | None = None
    start_utc: str | None = None
    source_name: str | None = None
    source_sha256: str | None = None
    source_format: str | None = None
    heading_ref_sigma_deg: float | None = None
    procedure: str | None = None
    procedure_revision: str | None = None
    operator: str | None = None
    accel_bias_sigma_ug: float | None = None
    commanded_rotations: str | None = None

    def to_metadata(self) -> dict[str, str]:
        """The MCAP `session` metadata record: every known field as a string (repr for floats)."""
        out: dict[str, str] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            out[f.name] = repr(float(value)) if isinstance(value, float) else str(value)
        return out

    @classmethod
    def from_metadata(cls, data: dict[str, str]) -> Session:
        """Inverse of :meth:`to_metadata`; unknown keys are ignored."""
        kwargs: dict[str, Any] = {}  # a float or a str per field, as its annotation says
        for f in dataclasses.fields(cls):
            if f.name not in data:
                continue
            raw = data[f.name]
            kwargs[f.name] = float(raw) if "float" in str(f.type) else raw
        return cls(**kwargs)

    @classmethod
    def text_facts(cls, data: Mapping[str, str]) -> Session:
        """The text fields of a ``session`` record (identification: unit, serial, source,
        procedure, operator, start time), its numbers left None, so that what a certificate or
        a recording names a record by is read even from an archive whose numbers are damaged.
        An archive of an earlier version wrote ``revision`` for ``procedure_revision``."""
        kwargs: dict[str, Any] = {f.name: data[f.name] for f in dataclasses.fields(cls)
                                  if "float" not in str(f.type) and f.name in data}
        if "procedure_revision" not in kwargs and "revision" in data:
            kwargs["procedure_revision"] = data["revision"]
        return cls(**kwargs)

    @classmethod
    def readable(cls, data: Mapping[str, str]) -> Session:
        """Every fact of a ``session`` record, read without refusing: the text fields as
        :meth:`text_facts` reads them, a number field as its float (NaN when its text is not a
        number), so that a reader that says "not available" (the viewer, the certificate) reads
        the record through its fields rather than by its keys."""
        kwargs: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            if "float" in str(f.type) and f.name in data:
                try:
                    kwargs[f.name] = float(data[f.name])
                except ValueError:
                    kwargs[f.name] = math.nan
        return dataclasses.replace(cls.text_facts(data), **kwargs)

    def merged(self, override: Session) -> Session:
        """A copy where every field set in ``override`` replaces this one's."""
        values = {
            f.name: getattr(override, f.name)
            if getattr(override, f.name) is not None
            else getattr(self, f.name)
            for f in dataclasses.fields(self)
        }
        return Session(**values)



#: The facts a summary names a record by, in the order it lists them (the viewer's table of
#: final estimates).
SUMMARY_FIELDS = ("unit", "serial", "latitude_deg", "heading_ref_deg", "rate_hz",
                  "source_name", "source_sha256")

_FLOAT_KEYS = ("latitude_deg", "longitude_deg", "height_m", "heading_ref_deg", "rate_hz",
               "heading_ref_sigma_deg", "accel_bias_sigma_ug")
_STR_KEYS = ("unit", "serial", "site", "start_utc", "procedure", "procedure_revision",
             "operator", "commanded_rotations")
_ALIASES = {"heading_deg": "heading_ref_deg"}


def check_session(session: Session, where: str) -> None:
    """PipelineError naming ``where`` and the field for values out of their range."""
    checks = (
        ("latitude_deg", lambda v: -90.0 <= v <= 90.0, "a latitude in [-90, 90] deg"),
        ("longitude_deg", lambda v: -180.0 <= v <= 360.0, "a longitude in [-180, 360] deg"),
        ("height_m", lambda v: -1000.0 <= v <= 20000.0, "a height in [-1000, 20000] m"),
        ("heading_ref_deg", lambda v: -360.0 <= v <= 360.0, "a heading in [-360, 360] deg"),
        ("rate_hz", lambda v: v > 0, "a positive rate in Hz"),
        ("heading_ref_sigma_deg", lambda v: 0.0 <= v <= 180.0,
         "a 1 sigma heading uncertainty in [0, 180] deg"),
        ("accel_bias_sigma_ug", lambda v: 0.0 <= v <= 1e6,
         "a 1 sigma accelerometer bias in [0, 1e6] micro-g"),
    )
    for name, ok, expected in checks:
        value = getattr(session, name)
        if value is not None and not (math.isfinite(value) and ok(value)):
            raise PipelineError(f"{where}: {name}: expected {expected}, got {value!r}")


#: The command-line option that sets each session field (for messages and provenance).
OPTION_OF_FIELD = {
    "serial": "--serial",
    "latitude_deg": "--latitude-deg",
    "longitude_deg": "--longitude-deg",
    "height_m": "--height-m",
    "heading_ref_deg": "--heading-deg",
    "heading_ref_sigma_deg": "--heading-sigma-deg",
    "accel_bias_sigma_ug": "--accel-bias-sigma-ug",
    "start_utc": "--start-utc",
}
#: The session fields written to a session file (what an operator knows about a record).
SESSION_FILE_FIELDS = ("unit", "serial", "site", "latitude_deg", "longitude_deg", "height_m",
                       "heading_ref_deg", "heading_ref_sigma_deg", "accel_bias_sigma_ug",
                       "start_utc", "procedure", "procedure_revision", "operator",
                       "commanded_rotations")
#: Body axis letter -> index, of a commanded rotation.
_AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}


def parse_rotations(text: str, where: str) -> tuple[tuple[int, float], ...]:
    """The commanded rotations of ``text`` ("X+90, Y-180"): (body axis 0-2, signed angle [deg])
    each, in order.

    Raises:
        PipelineError: naming ``where`` and the item: not an axis X, Y or Z followed by a
            finite signed angle in degrees.
    """
    out = []
    for i, item in enumerate((t.strip() for t in text.split(",")), start=1):
        axis, angle = item[:1].upper(), item[1:].strip()
        try:
            value = float(angle)
        except ValueError:
            value = math.nan
        if axis not in _AXIS_INDEX or not angle or not math.isfinite(value):
            raise PipelineError(f"{where}: commanded_rotations: item {i} {item!r}: expected a "
                                "body axis X, Y or Z and a signed angle in deg, e.g. 'X+90'")
        out.append((_AXIS_INDEX[axis], value))
    return tuple(out)


def default_session_path(dump: Path) -> Path:
    """DUMP.session.toml beside the dump (``u.bin`` -> ``u.bin.session.toml``)."""
    return sidecar_path(dump, SESSION_SUFFIX)


def dumps_session(session: Session, comment: str = "") -> str:
    """A session file's TOML text (a ``[session]`` table) holding the set fields of
    :data:`SESSION_FILE_FIELDS`; ``comment`` becomes a leading ``#`` line."""
    lines = [f"# {line}" for line in comment.splitlines()]
    lines.append("[session]")
    for name in SESSION_FILE_FIELDS:
        value = getattr(session, name)
        if value is None:
            continue
        # JSON string escapes are valid TOML basic-string escapes; floats as repr.
        text = repr(float(value)) if isinstance(value, float) else json.dumps(value)
        lines.append(f"{name} = {text}")
    return "\n".join(lines) + "\n"


def _load_document(path: Path, what: str, form: str) -> Any:
    """The parsed document of a ``what`` file (session, truth) in ``form`` ("TOML" or "JSON"),
    or a PipelineError naming the file and what is wrong with it (where the form says the
    line)."""
    if path.is_dir():
        raise PipelineError(f"{path}: is a directory; expected a {what} {form} file")
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PipelineError(f"{path}: {what} file not found") from None
    except UnicodeDecodeError as exc:
        raise PipelineError(f"{path}: byte {exc.start}: not UTF-8 text; expected a {what} "
                            f"{form} file") from None
    except OSError as exc:
        raise PipelineError(f"{path}: cannot read the {what} file: {exc.strerror}") from None
    try:
        return tomllib.loads(text) if form == "TOML" else json.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise PipelineError(f"{path}: not valid TOML: {exc}") from None
    except json.JSONDecodeError as exc:
        raise PipelineError(f"{path}: line {exc.lineno}: not valid JSON ({exc.msg}); expected "
                            f"a {what} object") from None


def load_session_file(path: Path) -> Session:
    """Read a session TOML file into a Session (unset fields None)."""
    path = Path(path)
    data = _load_document(path, "session", "TOML")
    if isinstance(data.get("session"), dict):
        data = data["session"]
    values: dict[str, Any] = {}  # a float or a str per Session field, as its annotation says
    for key, value in data.items():
        field = _ALIASES.get(key, key)
        if field in _FLOAT_KEYS:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise PipelineError(f"{path}: key {key}: expected a number, got {value!r}")
            values[field] = float(value)
        elif field == "commanded_rotations":
            items = value if isinstance(value, list) else [value]
            if not items or not all(isinstance(v, str) for v in items):
                raise PipelineError(f"{path}: key {key}: expected a list of rotations such as "
                                    f"[\"X+90\", \"Y-180\"], got {value!r}")
            values[field] = ", ".join(v.strip() for v in items)
            parse_rotations(values[field], str(path))
        elif field in _STR_KEYS:
            if isinstance(value, dict | list):
                raise PipelineError(f"{path}: key {key}: expected a string, got {value!r}")
            values[field] = str(value)
        else:
            known = ", ".join((*_STR_KEYS, *_FLOAT_KEYS, *_ALIASES))
            raise PipelineError(f"{path}: unknown key {key!r} (expected one of {known})")
    session = Session(**values)
    check_session(session, str(path))
    return session


def load_truth(path: Path) -> dict:
    """Read a simulator truth JSON file (an object)."""
    path = Path(path)
    data = _load_document(path, "truth", "JSON")
    if not isinstance(data, dict):
        raise PipelineError(f"{path}: expected a JSON object at the top level")
    return data


def procedure_kind(option: str | None, session: Session) -> str:
    """The record kind to process: ``option`` (``--procedure``) unless it is None or "auto",
    else the session's ``procedure`` when that is one of the three kinds, else "auto" (a
    session ``procedure`` such as "TP-17" is the test procedure id, not a kind)."""
    from pipeline.core.vocabulary import Procedure

    kinds = tuple(Procedure)
    if option is not None and option != Procedure.AUTO:
        return str(option)
    if session.procedure in kinds:
        return str(session.procedure)
    return Procedure.AUTO.value
