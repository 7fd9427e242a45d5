"""The ``gyro_bias.<method>`` records: one method's final gyro-bias estimate.

Exactly these keys (docs/design.md §3.2; users' scripts read them): ``x_dph``, ``y_dph``,
``z_dph`` (the bias, body X right, Y forward, Z up [deg/h]), ``sigma_x_dph`` ...
``sigma_z_dph`` (its 1 sigma [deg/h]) and ``window_start_s``, ``window_end_s`` (the window the
estimate used, record time [s]); values are ``repr`` of floats.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from pipeline.archive.metadata.fields import RecordFields, axis_keys, number_text
from pipeline.core.vocabulary import GYRO_BIAS_RECORD_PREFIX, gyro_bias_record

BIAS_KEYS = axis_keys("{axis}_dph")
SIGMA_KEYS = axis_keys("sigma_{axis}_dph")
WINDOW_START_KEY = "window_start_s"
WINDOW_END_KEY = "window_end_s"
#: Every key, in the record's order.
KEYS = (*BIAS_KEYS, *SIGMA_KEYS, WINDOW_START_KEY, WINDOW_END_KEY)


@dataclass(frozen=True)
class GyroBiasRecord:
    """One method's final estimate as the record holds it.

    Attributes:
        bias_dph: Gyro bias, body X, Y, Z [deg/h].
        sigma_dph: Its 1 sigma, body X, Y, Z [deg/h].
        window_start_s: Start of the estimate's window, record time [s].
        window_end_s: End of the window, record time [s].
    """

    bias_dph: tuple[float, float, float]
    sigma_dph: tuple[float, float, float]
    window_start_s: float
    window_end_s: float

    @classmethod
    def of_estimate(cls, est: Any) -> GyroBiasRecord:
        """The record of a :class:`pipeline.nav.estimators.BiasEstimate` (bias_dph,
        sigma_dph (3,) [deg/h], window_start_s, window_end_s [s])."""
        b, s = est.bias_dph, est.sigma_dph
        return cls((float(b[0]), float(b[1]), float(b[2])),
                   (float(s[0]), float(s[1]), float(s[2])),
                   float(est.window_start_s), float(est.window_end_s))

    def to_record(self) -> dict[str, str]:
        """The record's string map, keys in the documented order."""
        out = {k: number_text(v) for k, v in zip(BIAS_KEYS, self.bias_dph, strict=True)}
        out.update({k: number_text(v) for k, v in zip(SIGMA_KEYS, self.sigma_dph, strict=True)})
        out[WINDOW_START_KEY] = number_text(self.window_start_s)
        out[WINDOW_END_KEY] = number_text(self.window_end_s)
        return out

    @classmethod
    def from_record(cls, record: Mapping[str, str], method: str,
                    archive: str = "archive") -> GyroBiasRecord:
        """Read the ``gyro_bias.<method>`` record of ``archive``.

        Raises:
            ArchiveError: a key is missing or not a finite number (naming archive, record, key).
        """
        f = RecordFields(record, gyro_bias_record_name(method), archive)
        return cls(f.triple("{axis}_dph"), f.triple("sigma_{axis}_dph"),
                   f.number(WINDOW_START_KEY), f.number(WINDOW_END_KEY))


def gyro_bias_record_name(method: str) -> str:
    """``gyro_bias.<method>``; a method this version lacks (an archive of a later one) keeps
    its name."""
    try:
        return gyro_bias_record(method)
    except ValueError:
        return f"{GYRO_BIAS_RECORD_PREFIX}{method}"
