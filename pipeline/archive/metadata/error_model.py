"""The ``error_model`` record: the unit's 24-coefficient error model from a multi-position record.

Exactly these keys (issue 31 §2; users' scripts read them), i, j in x, y, z (body X right,
Y forward, Z up; row i = sensor axis, column j = input axis):

- ``gyro_bias_<i>_dph``, ``gyro_matrix_<i><j>_ppm``, ``accel_bias_<i>_ug``,
  ``accel_matrix_<i><j>_ppm``: the value (the diagonal of a matrix is the scale-factor error,
  the off-diagonals the cross-couplings; ``dw_i = b_i + sum_j B_ij w_j``,
  ``df_i = a_i + sum_j A_ij f_j``), each with ``<key>_sigma`` (its 1 sigma, same unit) and
  ``<key>_observable`` ("true"/"false"). A coefficient that is not observable has an empty value
  and sigma: it is not a number;
- ``accel_quadratic_<i>_ugpg2``: the accelerometers' quadratic term beside the 24
  (``df_i += k_i f_i^2``, micro-g per g^2 of standard gravity), a nuisance the fit estimates
  with them, with ``_sigma`` and ``_observable`` as above. Records written before these keys
  read as no quadratic term;
- ``noise_<stem>_<i>_<unit>``: the noise the 1 sigma counts, per body axis, under the ``noise``
  record's stems and units (:data:`pipeline.archive.metadata.noise.FIELDS`): the white levels
  (``noise_gyro_arw``, ``noise_accel_vrw``) and the coloured terms of the fit's covariance
  (``noise_gyro_bias_instability``, ``noise_gyro_rrw``, ``noise_accel_bias_instability``,
  ``noise_accel_rrw``), the record's own or those given; empty where a level is not known.
  Records written before these keys read as not stating them;
- ``gauge``: how the common rotation of both triads against the case is fixed;
- ``static_intervals`` and ``rotations``: the sequence found, "start_s..end_s" record seconds
  separated by ";" (rotations also "@angle_deg about axis"), ``positions`` their count;
- ``commanded_rotations``: the session's commanded rotations ("X+90, Y-180"), which the
  rotations found matched (written only when the session gave them);
- ``chi2_per_dof`` and ``passes``: the fit's whitened residual and Gauss-Newton passes;
- ``residual_before`` and ``residual_after``: each static position's mean residual in body
  axes against its fitted attitude, raw and with the model's compensation: positions separated
  by ";", each "fx,fy,fz,wx,wy,wz" (force [micro-g], rate [deg/h]). Records written before
  these keys read as no residuals.
Numbers are ``repr`` of floats.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from pipeline.archive.metadata.fields import RecordFields, flag_text, number_text
from pipeline.archive.metadata.noise import FIELDS as NOISE_FIELDS
from pipeline.core.errors import ArchiveError
from pipeline.core.vocabulary import ERROR_MODEL_RECORD
from pipeline.nav.compensation import Compensation
from pipeline.nav.multiposition import ErrorModel

_AXES = "xyz"

#: The record's value keys, group by group in the record's order: the 24 coefficients of the
#: seed's model (a matrix row-major, row i sensor axis, column j input axis), then the nuisance
#: terms the fit estimates beside them. The one home of these names.
COEFFICIENT_TABLE = ("gyro_bias_{i}_dph", "gyro_matrix_{i}{j}_ppm", "accel_bias_{i}_ug",
                     "accel_matrix_{i}{j}_ppm")
NUISANCE_TABLE = ("accel_quadratic_{i}_ugpg2",)
#: The noise terms the 1 sigma counts, (sensor, term of the noise record's FIELDS), each with
#: the ErrorModel's array of it (SI).
NOISE_TERMS = (("gyro", "white"), ("gyro", "bias_instability"), ("gyro", "rate_random_walk"),
               ("accel", "white"), ("accel", "bias_instability"), ("accel", "rate_random_walk"))


def _noise_fields() -> tuple[tuple[str, float], ...]:
    """(key pattern, factor from SI) of each :data:`NOISE_TERMS` entry, from the noise record's
    table (its stems and units, one home) with ``noise_`` before them."""
    table = {(sensor, term): (stem, unit, factor)
             for sensor, term, stem, unit, factor in NOISE_FIELDS}
    return tuple((f"noise_{table[t][0]}_{{i}}_{table[t][1]}", table[t][2]) for t in NOISE_TERMS)


def _model_noise(m: ErrorModel) -> np.ndarray:
    """(18,) the model's noise levels in :func:`noise_keys` order, each in its key's unit."""
    c = m.coloured
    si = (m.arw_radps_sqrts, c.gyro_bi_radps, c.gyro_rrw_radps_sqrts, m.vrw_mps_sqrts,
          c.accel_bi_mps2, c.accel_rrw_mps2_sqrts)
    return np.concatenate([np.broadcast_to(np.asarray(v, float), (3,)) * factor
                           for v, (_, factor) in zip(si, _noise_fields(), strict=True)])


def _expand(table: tuple[str, ...]) -> tuple[str, ...]:
    keys: list[str] = []
    for pattern in table:
        if "{j}" in pattern:
            keys += [pattern.format(i=i, j=j) for i in _AXES for j in _AXES]
        else:
            keys += [pattern.format(i=i) for i in _AXES]
    return tuple(keys)


def coefficient_keys() -> tuple[str, ...]:
    """The 24 value keys in the record's order: gyro bias, gyro matrix, accel bias, accel
    matrix (row-major)."""
    return _expand(COEFFICIENT_TABLE)


def nuisance_keys() -> tuple[str, ...]:
    """The nuisance terms' value keys: ``accel_quadratic_x_ugpg2`` .. ``_z_``."""
    return _expand(NUISANCE_TABLE)


def noise_keys() -> tuple[str, ...]:
    """The keys of the noise the 1 sigma counts: ``noise_gyro_arw_x_dpsh`` ..
    ``noise_accel_rrw_z_ugpsh`` (:data:`NOISE_TERMS` order, axes x, y, z in each)."""
    return _expand(tuple(pattern for pattern, _ in _noise_fields()))


@dataclass(frozen=True)
class ErrorModelRecord:
    """The record as it holds the model.

    Attributes:
        values, sigmas: (24,) in :func:`coefficient_keys` order (NaN where not observable).
        observable: (24,) bool.
        gauge: the gauge sentence.
        static_s, rotations_s: (start, end) record seconds of each static interval and rotation.
        rotation_deg, rotation_axis: each rotation's net angle [deg] and dominant axis "X"/"Y"/"Z".
        chi2_per_dof, passes: the fit's.
        residual_before, residual_after: per static position, (fx, fy, fz) [micro-g] and
            (wx, wy, wz) [deg/h] in body axes against its fitted attitude, raw and compensated
            (empty for a record written before them).
        nuisance_values, nuisance_sigmas, nuisance_observable: (3,) each in
            :func:`nuisance_keys` order (empty for a record written before them).
        noise_levels: (18,) the noise the 1 sigma counts, in :func:`noise_keys` order and
            units (empty for a record written before them).
        commanded_rotations: the session's commanded rotations they matched ("" if none).
    """

    values: tuple[float, ...]
    sigmas: tuple[float, ...]
    observable: tuple[bool, ...]
    gauge: str
    static_s: tuple[tuple[float, float], ...]
    rotations_s: tuple[tuple[float, float], ...]
    rotation_deg: tuple[float, ...]
    rotation_axis: tuple[str, ...]
    chi2_per_dof: float
    passes: int
    residual_before: tuple[tuple[float, ...], ...] = ()
    residual_after: tuple[tuple[float, ...], ...] = ()
    nuisance_values: tuple[float, ...] = ()
    nuisance_sigmas: tuple[float, ...] = ()
    nuisance_observable: tuple[bool, ...] = ()
    noise_levels: tuple[float, ...] = ()
    commanded_rotations: str = ""

    @classmethod
    def of_model(cls, model: ErrorModel, time_offset_s: float = 0.0) -> ErrorModelRecord:
        """The record of an :class:`~pipeline.nav.multiposition.ErrorModel`; ``time_offset_s``
        is the record time of the first sample the fit saw (the span's start)."""
        m, off = model, time_offset_s
        values = np.concatenate([m.gyro_bias_dph, m.gyro_matrix_ppm.ravel(), m.accel_bias_ug,
                                 m.accel_matrix_ppm.ravel()])
        sigmas = np.concatenate([m.gyro_bias_sigma_dph, m.gyro_matrix_sigma_ppm.ravel(),
                                 m.accel_bias_sigma_ug, m.accel_matrix_sigma_ppm.ravel()])
        obs = np.concatenate([m.gyro_bias_observable, m.gyro_matrix_observable.ravel(),
                              m.accel_bias_observable, m.accel_matrix_observable.ravel()])
        seq = m.sequence
        return cls(tuple(map(float, values)), tuple(map(float, sigmas)),
                   tuple(bool(o) for o in obs), m.gauge,
                   tuple((iv.start_s + off, iv.end_s + off) for iv in seq.static),
                   tuple((iv.start_s + off, iv.end_s + off) for iv in seq.rotations),
                   tuple(map(float, seq.angle_deg)), tuple("XYZ"[a] for a in seq.axis),
                   float(m.chi2_per_dof), int(m.passes), _rows(m.residual_before),
                   _rows(m.residual_after), tuple(map(float, m.accel_quadratic_ugpg2)),
                   tuple(map(float, m.accel_quadratic_sigma_ugpg2)),
                   tuple(bool(o) for o in m.accel_quadratic_observable),
                   tuple(map(float, _model_noise(m))))

    def to_record(self) -> dict[str, str]:
        """The record's string map, keys in the documented order."""
        out: dict[str, str] = {}
        for key, v, s, o in zip(self.keys(), self.values + self.nuisance_values,
                                self.sigmas + self.nuisance_sigmas,
                                self.observable + self.nuisance_observable, strict=True):
            out[key] = number_text(v) if o else ""
            out[f"{key}_sigma"] = number_text(s) if o else ""
            out[f"{key}_observable"] = flag_text(o)
        out.update((k, number_text(v) if np.isfinite(v) else "") for k, v in
                   zip(noise_keys() if self.noise_levels else (), self.noise_levels,
                       strict=True))
        out["gauge"] = self.gauge
        out["positions"] = str(len(self.static_s))
        n = number_text
        out["static_intervals"] = ";".join(f"{n(a)}..{n(b)}" for a, b in self.static_s)
        out["rotations"] = ";".join(
            f"{n(a)}..{n(b)}@{n(d)} about {x}" for (a, b), d, x in
            zip(self.rotations_s, self.rotation_deg, self.rotation_axis, strict=True))
        if self.commanded_rotations:
            out["commanded_rotations"] = self.commanded_rotations
        out["chi2_per_dof"] = number_text(self.chi2_per_dof)
        out["passes"] = str(self.passes)
        for key, rows in (("residual_before", self.residual_before),
                          ("residual_after", self.residual_after)):
            out[key] = ";".join(",".join(n(v) for v in row) for row in rows)
        return out

    @classmethod
    def from_record(cls, record: Mapping[str, str], archive: str = "archive"
                    ) -> ErrorModelRecord:
        """Read the ``error_model`` record of ``archive``.

        Raises:
            ArchiveError: a key missing or malformed (naming archive, record, key).
        """
        f = RecordFields(record, ERROR_MODEL_RECORD, archive)
        values, sigmas, obs = _coefficients(f, coefficient_keys())
        nuisance = (_coefficients(f, nuisance_keys())
                    if f"{nuisance_keys()[0]}_observable" in record else ((), (), ()))
        static = _spans(f.text("static_intervals"))
        rot_items = [r for r in f.text("rotations").split(";") if r]
        rotations = _spans(";".join(r.split("@")[0] for r in rot_items))
        deg = tuple(float(r.split("@")[1].split(" about ")[0]) for r in rot_items)
        axis = tuple(r.split(" about ")[1] for r in rot_items)
        return cls(tuple(values), tuple(sigmas), tuple(obs), f.text("gauge"), static,
                   rotations, deg, axis, f.number("chi2_per_dof"), f.integer("passes"),
                   _residuals(f, "residual_before", len(static)),
                   _residuals(f, "residual_after", len(static)), *nuisance,
                   noise_levels=(tuple(f.number(k) if record.get(k) != "" else float("nan")
                                       for k in noise_keys())
                                 if noise_keys()[0] in record else ()),
                   commanded_rotations=record.get("commanded_rotations", ""))

    def keys(self) -> tuple[str, ...]:
        """The value keys this record holds: the 24, and the nuisance terms if it has them."""
        return coefficient_keys() + (nuisance_keys() if self.nuisance_values else ())

    def compensation(self) -> Compensation:
        """The record's model in SI, the quadratic term included where the record has it; a
        coefficient that is not observable is zero (the record -> SI conversion of the view's
        attitude and of the passport: :meth:`Compensation.of_record_units`, as the fit's own
        :meth:`~pipeline.nav.multiposition.ErrorModel.compensation`)."""
        def array(pattern: str) -> np.ndarray:
            keys = _expand((pattern,))
            return np.array([self._observed(k) for k in keys])

        gyro_bias, gyro_matrix, accel_bias, accel_matrix = map(array, COEFFICIENT_TABLE)
        quadratic = array(NUISANCE_TABLE[0]) if self.nuisance_values else None
        return Compensation.of_record_units(gyro_bias, gyro_matrix, accel_bias, accel_matrix,
                                            quadratic)

    def _observed(self, key: str) -> float:
        """The value of ``key``, NaN when it is not observable."""
        value, _sigma, observable = self.value(key)
        return value if observable else float("nan")

    def value(self, key: str) -> tuple[float, float, bool]:
        """(value, sigma, observable) of one coefficient or nuisance key.

        Raises:
            ValueError: ``key`` is not one the record holds.
        """
        i = self.keys().index(key)
        return ((self.values + self.nuisance_values)[i], (self.sigmas + self.nuisance_sigmas)[i],
                (self.observable + self.nuisance_observable)[i])


def _coefficients(f: RecordFields, keys: tuple[str, ...]
                  ) -> tuple[tuple[float, ...], tuple[float, ...], tuple[bool, ...]]:
    """(values, sigmas, observable) of ``keys`` (NaN where not observable).

    Raises:
        ArchiveError: a key missing or malformed.
    """
    values, sigmas, obs = [], [], []
    for key in keys:
        o = f.flag(f"{key}_observable")
        obs.append(o)
        values.append(f.number(key) if o else float("nan"))
        sigmas.append(f.number(f"{key}_sigma") if o else float("nan"))
    return tuple(values), tuple(sigmas), tuple(obs)


def _rows(values: np.ndarray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(v) for v in row) for row in np.asarray(values, float))


def _residuals(f: RecordFields, key: str, positions: int) -> tuple[tuple[float, ...], ...]:
    """Per position six numbers (module docstring); () when the record predates the key.

    Raises:
        ArchiveError: not one row of six finite numbers per static interval.
    """
    text = f.record.get(key)
    if not text:
        return ()
    try:
        rows = tuple(tuple(float(v) for v in item.split(",")) for item in text.split(";"))
    except ValueError:
        raise ArchiveError(f"{f.where(key)}: expected numbers, got {text[:40]!r}") from None
    if len(rows) != positions or any(len(r) != 6 or not np.isfinite(r).all() for r in rows):
        raise ArchiveError(f"{f.where(key)}: expected {positions} positions of six finite "
                           "numbers (fx,fy,fz,wx,wy,wz)")
    return rows


def _spans(text: str) -> tuple[tuple[float, float], ...]:
    out = []
    for item in text.split(";"):
        if item:
            a, b = item.split("..")
            out.append((float(a), float(b)))
    return tuple(out)


#: The independent record's file name (``--verify``).
VERIFY_RECORD_KEY = "verify_record"
#: The keys of a verification on an independent record (``--verify``), added to the record.
VERIFY_KEYS = ("verify_force_rms_before_ug", "verify_force_rms_after_ug",
               "verify_rate_rms_before_dph", "verify_rate_rms_after_dph")


def verification_keys(record_name: str, rms: tuple[float, float, float, float]
                      ) -> dict[str, str]:
    """``verify_record`` (the independent record's file name) and :data:`VERIFY_KEYS`: the RMS
    force [micro-g] and rate [deg/h] residual of its positions before and after the model's
    compensation (:class:`pipeline.nav.multiposition.Verification`)."""
    out = {VERIFY_RECORD_KEY: record_name}
    out.update({k: number_text(v) for k, v in zip(VERIFY_KEYS, rms, strict=True)})
    return out


def verification_from_record(record: Mapping[str, str]
                             ) -> tuple[str, tuple[float, float, float, float]] | None:
    """The independent record's name ("?" when not written) and :data:`VERIFY_KEYS`' RMS
    residuals (force before, after [micro-g], rate before, after [deg/h]); None when the
    record lacks one or one is not a number (a report says it is not available)."""
    try:
        f_b, f_a, r_b, r_a = (float(record[k]) for k in VERIFY_KEYS)
    except (KeyError, ValueError):
        return None
    return record.get(VERIFY_RECORD_KEY, "?"), (f_b, f_a, r_b, r_a)
