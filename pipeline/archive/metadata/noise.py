"""The ``noise`` metadata record: IEEE Std 952 terms of every axis in the units users read.

Exactly these keys (issue 13; users' scripts read them), for each body axis x, y, z
(X right, Y forward, Z up):

    gyro_quantization_{axis}_urad       Q  [urad]
    gyro_arw_{axis}_dpsh                N  [deg/sqrt(h)]
    gyro_bias_instability_{axis}_dph    B  [deg/h]
    gyro_rrw_{axis}_dphpsh              K  [deg/h/sqrt(h)]
    gyro_rate_ramp_{axis}_dphph         R  [deg/h/h]
    accel_quantization_{axis}_mps       Q  [m/s]
    accel_vrw_{axis}_mpsph              N  [m/s/sqrt(h)]
    accel_bias_instability_{axis}_ug    B  [micro-g]
    accel_rrw_{axis}_ugpsh              K  [micro-g/sqrt(h)]
    accel_rate_ramp_{axis}_ugph         R  [micro-g/h]

each with ``<key>_lo`` and ``<key>_hi`` (the 68 % interval) and ``<key>_resolved`` ("true", or
"false" when the value is an upper bound and lo is 0), and ``max_tau_s``: the longest tau the
record supports. Values are ``repr`` of floats (metadata records hold strings).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pipeline.archive.metadata.fields import RecordFields, flag_text, number_text
from pipeline.core.units import DEG_PER_RAD, DPH_PER_RADPS, MPS2_PER_UG, S_PER_H, SQRTS_PER_SQRTH
from pipeline.core.vocabulary import AXIS_KEYS, NOISE_RECORD

if TYPE_CHECKING:  # types only: the certificate reads these records without loading the
    # analysis (scipy, numba: about 2 s of imports on this machine)
    from pipeline.nav.noise import NoiseAnalysis

#: (sensor, term, key stem, unit suffix, factor from SI to the key's unit).
FIELDS: tuple[tuple[str, str, str, str, float], ...] = (
    ("gyro", "quantization", "gyro_quantization", "urad", 1e6),
    ("gyro", "white", "gyro_arw", "dpsh", DEG_PER_RAD * SQRTS_PER_SQRTH),
    ("gyro", "bias_instability", "gyro_bias_instability", "dph", DPH_PER_RADPS),
    ("gyro", "rate_random_walk", "gyro_rrw", "dphpsh", DPH_PER_RADPS * SQRTS_PER_SQRTH),
    ("gyro", "rate_ramp", "gyro_rate_ramp", "dphph", DPH_PER_RADPS * S_PER_H),
    ("accel", "quantization", "accel_quantization", "mps", 1.0),
    ("accel", "white", "accel_vrw", "mpsph", SQRTS_PER_SQRTH),
    ("accel", "bias_instability", "accel_bias_instability", "ug", 1.0 / MPS2_PER_UG),
    ("accel", "rate_random_walk", "accel_rrw", "ugpsh", SQRTS_PER_SQRTH / MPS2_PER_UG),
    ("accel", "rate_ramp", "accel_rate_ramp", "ugph", S_PER_H / MPS2_PER_UG),
)
MAX_TAU_KEY = "max_tau_s"
#: Suffixes of the interval and flag keys beside each term's value.
LO, HI, RESOLVED = "_lo", "_hi", "_resolved"


def noise_key(stem: str, axis: str, unit: str) -> str:
    """``<stem>_<axis>_<unit>``, e.g. gyro_arw_x_dpsh."""
    return f"{stem}_{axis}_{unit}"


def term_keys() -> Iterator[tuple[int, tuple[str, str, str, str, float], str]]:
    """(axis index, the :data:`FIELDS` row, key) of every term value, in the record's order."""
    for row in FIELDS:
        for i, axis in enumerate(AXIS_KEYS):
            yield i, row, noise_key(row[2], axis, row[3])


@dataclass(frozen=True)
class NoiseTerm:
    """One term of one axis in the key's unit: value with its 68 % interval [lo, hi];
    ``resolved`` False when the value is an upper bound (then lo is 0)."""

    value: float
    lo: float
    hi: float
    resolved: bool


@dataclass(frozen=True)
class NoiseRecord:
    """The ``noise`` record: ``terms`` by key (:func:`noise_key`, in the key's unit) and the
    longest tau the record supports [s]."""

    terms: dict[str, NoiseTerm]
    max_tau_s: float

    @classmethod
    def of_analysis(cls, analysis: NoiseAnalysis) -> NoiseRecord:
        """The record of an analysis (:func:`pipeline.nav.noise.analyse_noise`, SI units)."""
        terms: dict[str, NoiseTerm] = {}
        for i, (sensor, term, _stem, _unit, factor), key in term_keys():
            t = analysis.axes(sensor)[i].term(term)
            terms[key] = NoiseTerm(float(t.value) * factor, float(t.lo) * factor,
                                   float(t.hi) * factor, bool(t.resolved))
        return cls(terms, float(analysis.max_tau_s))

    def values(self) -> dict[str, float | bool]:
        """The record's keys with numbers (and bools for ``_resolved``): what ``--json``
        prints."""
        out: dict[str, float | bool] = {}
        for key, t in self.terms.items():
            out[key] = t.value
            out[key + LO] = t.lo
            out[key + HI] = t.hi
            out[key + RESOLVED] = t.resolved
        out[MAX_TAU_KEY] = self.max_tau_s
        return out

    def to_record(self) -> dict[str, str]:
        """The record's string map (module docstring)."""
        return {k: flag_text(v) if isinstance(v, bool) else number_text(v)
                for k, v in self.values().items()}

    @classmethod
    def from_record(cls, record: Mapping[str, str], archive: str = "archive") -> NoiseRecord:
        """Read a ``noise`` record: every term of :data:`FIELDS` with its interval and flag.

        Raises:
            ArchiveError: a key is missing or malformed (naming archive, record and key).
        """
        f = RecordFields(record, NOISE_RECORD, archive)
        terms = {key: NoiseTerm(f.number(key), f.number(key + LO), f.number(key + HI),
                                f.flag(key + RESOLVED))
                 for _i, _row, key in term_keys()}
        return cls(terms, f.number(MAX_TAU_KEY))


def noise_values(analysis: NoiseAnalysis) -> dict[str, float | bool]:
    """:meth:`NoiseRecord.values` of an analysis."""
    return NoiseRecord.of_analysis(analysis).values()


def noise_record(analysis: NoiseAnalysis) -> dict[str, str]:
    """The ``noise`` metadata record of an analysis (module docstring)."""
    return NoiseRecord.of_analysis(analysis).to_record()


def noise_values_from_record(record: Mapping[str, str]) -> dict[str, float | bool]:
    """Parse a ``noise`` metadata record back into :func:`noise_values` form (the keys it
    holds; "true"/"false" to bool, numbers to float)."""
    out: dict[str, float | bool] = {}
    for k, v in record.items():
        out[k] = (v == "true") if k.endswith(RESOLVED) else float(v)
    return out
