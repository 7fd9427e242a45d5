"""Every metadata record's keys, by record name, from each record's own key table or writer.

What a check of the rule "a record's keys are spelled in its module only" compares the
package's string literals with (``tests/archive/test_record_keys.py``). The ``session``
record's keys are the :class:`pipeline.core.session.Session` fields (the session is a core value
object; ``core/session.py`` is their home).
"""

from __future__ import annotations

import dataclasses

from pipeline.archive.metadata import allan, gyro_bias, ingest, noise, processing, truth
from pipeline.archive.metadata.error_model import (
    ErrorModelRecord,
    coefficient_keys,
    noise_keys,
    verification_keys,
)
from pipeline.core.session import Session
from pipeline.core.vocabulary import (
    ALLAN_RECORD,
    AXIS_KEYS,
    ERROR_MODEL_RECORD,
    GYRO_BIAS_RECORD_PREFIX,
    INGEST_RECORD,
    NOISE_RECORD,
    PROCESSING_RECORD,
    SESSION_RECORD,
    TRUTH_RECORD,
    IngestCounter,
)


def _noise_keys() -> tuple[str, ...]:
    """The ``noise`` record's keys: its writer's, of every term and every axis fit."""
    term = noise.NoiseTerm(0.0, 0.0, 0.0, True)
    fit = noise.AxisFit(0.0, 0, True, 0.0, 0.0, ())
    record = noise.NoiseRecord({key: term for _i, _row, key in noise.term_keys()}, 0.0,
                               {(s, a): fit for s in noise.FIT_SENSORS for a in AXIS_KEYS})
    return tuple(record.to_record())


def _error_model_keys() -> tuple[str, ...]:
    """The ``error_model`` record's keys: its writer's, with an independent verification."""
    coefficients = len(coefficient_keys())
    record = ErrorModelRecord((0.0,) * coefficients, (0.0,) * coefficients,
                              (True,) * coefficients, "", (), (), (), (), 0.0, 0,
                              nuisance_values=(0.0,) * 3, nuisance_sigmas=(0.0,) * 3,
                              nuisance_observable=(True,) * 3,
                              noise_levels=(0.0,) * len(noise_keys()),
                              commanded_rotations="X+90")
    return (*record.to_record(), *verification_keys("", (0.0, 0.0, 0.0, 0.0)))


def record_keys() -> dict[str, tuple[str, ...]]:
    """Each record's keys whose names are fixed, by record name (``gyro_bias.<method>`` under
    its prefix); the ``processing`` record's dotted keys are built from
    :data:`pipeline.archive.metadata.processing.DOTTED_PREFIXES`."""
    return {
        SESSION_RECORD: tuple(f.name for f in dataclasses.fields(Session)),
        TRUTH_RECORD: truth.KEYS,
        INGEST_RECORD: (*(str(c) for c in IngestCounter), ingest.SOFTWARE_VERSION_KEY),
        PROCESSING_RECORD: processing.KEYS,
        GYRO_BIAS_RECORD_PREFIX: gyro_bias.KEYS,
        NOISE_RECORD: _noise_keys(),
        ALLAN_RECORD: allan.allan_keys(),
        ERROR_MODEL_RECORD: _error_model_keys(),
    }
