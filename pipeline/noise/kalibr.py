"""Kalibr's ``imu.yaml`` from the IEEE Std 952 terms: the keys, the units, the bound chosen.

Kalibr's IMU noise model (its wiki, "IMU Noise Model" and "YAML formats") is continuous-time,
per axis: white noise of density sigma_g (``gyroscope_noise_density``, rad/s/sqrt(Hz)) and
sigma_a (``accelerometer_noise_density``, m/s^2/sqrt(Hz)), and a bias that is a random walk
driven by white noise of density sigma_bg (``gyroscope_random_walk``, rad/s^2/sqrt(Hz)) and
sigma_ba (``accelerometer_random_walk``, m/s^3/sqrt(Hz)); ``update_rate`` [Hz] is what Kalibr
discretises them with (sigma_d = sigma / sqrt(dt) for the white noise, sigma sqrt(dt) for the
walk). These are IEEE 952's N and K in SI: N in rad/sqrt(s) is rad/s/sqrt(Hz) (1/sqrt(s) =
sqrt(Hz)), K in rad/s/sqrt(s) is rad/s^2/sqrt(Hz), and alike for the accelerometer; so the
file holds the fit's SI values as they are (docs/method.md, "Kalibr's imu.yaml").

One number per key: the worst (largest) of the three axes, as allan_variance_ros writes it.
``bound`` chooses the estimate or the upper end of its 68 % or 95 % interval instead of an
inflation factor (:class:`pipeline.core.vocabulary.KalibrBound`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.core.fileio import atomic_output
from pipeline.core.vocabulary import AXIS_KEYS, KalibrBound
from pipeline.nav.noise import SENSORS, NoiseAnalysis
from pipeline.nav.noise_terms import TERMS, AxisNoise, chi2_ppf, design

#: Kalibr's noise keys: (key, sensor, IEEE 952 term, Kalibr's unit).
KALIBR_KEYS: tuple[tuple[str, str, str, str], ...] = (
    ("gyroscope_noise_density", "gyro", "white", "rad/s/sqrt(Hz)"),
    ("gyroscope_random_walk", "gyro", "rate_random_walk", "rad/s^2/sqrt(Hz)"),
    ("accelerometer_noise_density", "accel", "white", "m/s^2/sqrt(Hz)"),
    ("accelerometer_random_walk", "accel", "rate_random_walk", "m/s^3/sqrt(Hz)"),
)
#: Upper tail of the two-sided 95 % interval.
TAIL_95 = 0.025


@dataclass(frozen=True)
class KalibrValue:
    """One key: the value of each axis X, Y, Z in Kalibr's unit, which of them are upper
    bounds (the term not resolved), and the worst axis (the value written)."""

    key: str
    unit: str
    per_axis: tuple[float, float, float]
    bounded: tuple[bool, bool, bool]

    @property
    def worst_axis(self) -> int:
        """Index of the largest axis."""
        return int(np.argmax(self.per_axis))

    @property
    def value(self) -> float:
        """The worst axis's value: what the file holds."""
        return float(self.per_axis[self.worst_axis])


@dataclass(frozen=True)
class KalibrFile:
    """The content of ``imu.yaml``: ``rostopic``, ``update_rate`` [Hz], the four values."""

    rostopic: str
    update_rate_hz: float
    bound: KalibrBound
    values: tuple[KalibrValue, ...]


def _upper95(ax: AxisNoise, term: str, avar: np.ndarray, taus_s: np.ndarray) -> float:
    """The upper end of the 95 % interval of one term [SI]: resolved, from the Satterthwaite
    scaled chi-square of its squared coefficient (the 68 % interval's model); unresolved, the
    smallest over the taus of the 97.5 % chi-square bound of the measured AVAR over the term's
    slope (every term only adds to the Allan variance), and never below the term's own bound
    (which also holds the fit's coefficient plus two of its sd)."""
    t = ax.term(term)
    if t.resolved and t.nu > 0:
        return float(np.sqrt(t.nu * t.value**2 / float(chi2_ppf(TAIL_95, t.nu))))
    here = np.isfinite(avar)  # an axis analysed attitude by attitude ends sooner
    edf = np.maximum(np.asarray(ax.edf, float)[here], 1e-3)
    hi = edf * avar[here] / chi2_ppf(TAIL_95, edf)
    g = design(taus_s[here])[:, TERMS.index(term)]
    return max(float(t.value), float(np.sqrt(np.min(hi / g))) if len(g) else 0.0)


def term_value(analysis: NoiseAnalysis, sensor: str, axis: int, term: str,
               bound: KalibrBound) -> float:
    """One term of one axis [SI] at ``bound``: the estimate (the bound itself for a term the
    record does not resolve), or the upper end of its 68 % or 95 % interval."""
    ax = analysis.axes(sensor)[axis]
    t = ax.term(term)
    if bound == KalibrBound.ESTIMATE:
        return float(t.value)
    if bound == KalibrBound.UPPER68:
        return float(t.hi)
    col = SENSORS.index(sensor) * 3 + axis
    return _upper95(ax, term, np.asarray(analysis.allan.avar[:, col], float),
                    np.asarray(analysis.allan.taus_s, float))


def kalibr_file(analysis: NoiseAnalysis, *, rate_hz: float, topic: str,
                bound: KalibrBound = KalibrBound.ESTIMATE) -> KalibrFile:
    """Kalibr's values of an analysis (module docstring)."""
    values = []
    for key, sensor, term, unit in KALIBR_KEYS:
        per = [term_value(analysis, sensor, i, term, bound) for i in range(3)]
        flags = [not analysis.axes(sensor)[i].term(term).resolved for i in range(3)]
        values.append(KalibrValue(key, unit, (per[0], per[1], per[2]),
                                  (flags[0], flags[1], flags[2])))
    return KalibrFile(rostopic=topic, update_rate_hz=float(rate_hz), bound=bound,
                      values=tuple(values))


def kalibr_yaml(k: KalibrFile, source: str) -> str:
    """The file's text: a comment saying what was written and how, then each key (the values
    by the YAML library) with a comment line of its unit, worst axis and bound."""
    import yaml

    what = {KalibrBound.ESTIMATE: "the estimate",
            KalibrBound.UPPER68: "the upper end of the 68 % interval",
            KalibrBound.UPPER95: "the upper end of the 95 % interval"}[k.bound]
    lines = [f"# Kalibr IMU noise model of {source} (pipeline noise, IEEE Std 952 fit).",
             "# Continuous-time SI densities; each value is the worst (largest) of the body",
             "# axes X, Y, Z, as allan_variance_ros writes it;",
             f"# --kalibr-bound {k.bound.value}: {what}, not an inflation factor."]
    for v in k.values:
        note = ("an upper bound: the record does not resolve this term"
                if v.bounded[v.worst_axis] else "resolved")
        lines.append(f"# {v.unit}, axis {AXIS_KEYS[v.worst_axis].upper()}, {note}")
        lines.append(yaml.safe_dump({v.key: v.value}, sort_keys=False).rstrip("\n"))
    lines.append(yaml.safe_dump({"rostopic": k.rostopic, "update_rate": k.update_rate_hz},
                                sort_keys=False).rstrip("\n"))
    return "\n".join(lines) + "\n"


def write_kalibr(path: Path, k: KalibrFile, source: str) -> None:
    """Write ``imu.yaml`` atomically (a temporary file renamed)."""
    text = kalibr_yaml(k, source)
    with atomic_output(Path(path)) as tmp:
        tmp.write_text(text, encoding="utf-8")
