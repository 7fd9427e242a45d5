"""The archive's metadata records, one module each: how a record is written and read.

- ``gyro_bias.<method>``: :mod:`~pipeline.archive.metadata.gyro_bias`
  (:class:`GyroBiasRecord`);
- ``noise``: :mod:`~pipeline.archive.metadata.noise` (:class:`NoiseRecord`);
- ``allan``: :mod:`~pipeline.archive.metadata.allan` (:class:`AllanCurves`);
- ``processing`` with its 1 sigma budgets (``sigma.<method>.*``), checks, verification,
  temperature and sufficiency keys: :mod:`~pipeline.archive.metadata.processing`
  (:class:`ProcessingRecord`, the whole record as a value; :class:`ProcessingView`, read key
  by key for the certificate);
- ``ingest``: :mod:`~pipeline.archive.metadata.ingest` (its counters are
  :class:`pipeline.core.vocabulary.IngestCounter`);
- ``truth`` (a simulated record's): :mod:`~pipeline.archive.metadata.truth`
  (:class:`TruthRecord`);
- ``error_model`` (a multi-position record's): :mod:`~pipeline.archive.metadata.error_model`;
- ``session``: :meth:`pipeline.core.session.Session.to_metadata` and ``from_metadata``
  (``readable`` for a reader that says "not available"; the session is a core value object).

:func:`~pipeline.archive.metadata.keys.record_keys` gathers every record's keys from these
tables (``tests/archive/test_record_keys.py`` checks that no other module reads a record by
them).

Every record's keys are spelled in its module only; values are strings, numbers ``repr`` of
floats, and one reader (:class:`~pipeline.archive.metadata.fields.RecordFields`) reads them with
an error naming the archive, the record and the key.
"""

from pipeline.archive.metadata.allan import (
    AllanCurves,
    allan_curves,
    allan_curves_from_record,
    allan_record,
)
from pipeline.archive.metadata.fields import RecordFields
from pipeline.archive.metadata.gyro_bias import GyroBiasRecord
from pipeline.archive.metadata.noise import (
    FIELDS,
    NoiseRecord,
    NoiseTerm,
    noise_key,
    noise_record,
    noise_values,
    noise_values_from_record,
)
from pipeline.archive.metadata.processing import ProcessingRecord, ProcessingView, thermal_keys
from pipeline.archive.metadata.truth import TruthRecord

__all__ = [
    "FIELDS",
    "AllanCurves",
    "GyroBiasRecord",
    "NoiseRecord",
    "NoiseTerm",
    "ProcessingRecord",
    "ProcessingView",
    "RecordFields",
    "TruthRecord",
    "allan_curves",
    "allan_curves_from_record",
    "allan_record",
    "noise_key",
    "noise_record",
    "noise_values",
    "noise_values_from_record",
    "thermal_keys",
]
