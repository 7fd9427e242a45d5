"""``pipeline noise``'s page: the certificate's IEEE Std 952 section as a page of its own.

The section is the certificate's (:func:`pipeline.certificate.build.noise_section`, one home),
made from a :class:`pipeline.nav.noise.NoiseAnalysis` instead of an archive's records; the
sections the noise command adds (its input, the terms in Kalibr's units) come in as built.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pipeline import __version__
from pipeline.archive.metadata import allan_curves
from pipeline.archive.metadata.noise import NoiseRecord
from pipeline.certificate.build import noise_section
from pipeline.certificate.data import Noise, Series, allan_series, noise_terms
from pipeline.htmldoc.document import Document, Section

if TYPE_CHECKING:
    from pipeline.nav.noise import NoiseAnalysis


def noise_document(analysis: NoiseAnalysis, *, title: str, subtitle: str,
                   before: list[Section], after: list[Section]) -> Document:
    """The page: ``before``, the certificate's noise section of ``analysis``, ``after``."""
    record = NoiseRecord.of_analysis(analysis)
    series = Series()
    allan_series(series, allan_curves(analysis))
    noise = Noise(terms=noise_terms(record), max_tau_s=record.max_tau_s, arw_dpsh=None,
                  vrw_mpsh=None, fits=dict(record.fits), markov=dict(record.markov))
    return Document(title=title, subtitle=subtitle,
                    sections=[*before, noise_section(noise, series), *after],
                    footer=f"sins-calibration-pipeline {__version__}; body axes X right, "
                           "Y forward, Z up")
