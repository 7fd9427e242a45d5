"""The archive's metadata records, one module each: how a record is written and read.

- ``gyro_bias.<method>``: :mod:`~pipeline.archive.metadata.gyro_bias`
  (:class:`GyroBiasRecord`);
- ``noise``: :mod:`~pipeline.archive.metadata.noise` (:class:`NoiseRecord`);
- ``allan``: :mod:`~pipeline.archive.metadata.allan` (:class:`AllanCurves`);
- ``processing`` with its 1 sigma budgets (``sigma.<method>.*``), checks, verification,
  temperature and sufficiency keys: :mod:`~pipeline.archive.metadata.processing`;
- ``session``: :meth:`pipeline.core.session.Session.to_metadata` and ``from_metadata`` (the
  session is a core value object).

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
from pipeline.archive.metadata.processing import ProcessingView, thermal_keys

__all__ = [
    "FIELDS",
    "AllanCurves",
    "GyroBiasRecord",
    "NoiseRecord",
    "NoiseTerm",
    "ProcessingView",
    "RecordFields",
    "allan_curves",
    "allan_curves_from_record",
    "allan_record",
    "noise_key",
    "noise_record",
    "noise_values",
    "noise_values_from_record",
    "thermal_keys",
]
