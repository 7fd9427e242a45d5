"""A decoded dump as the ingest stage writes it: the samples in blocks, findings, stamps.

:func:`open_dump` detects the form of a dump file and decodes it:

* binary frames (:mod:`pipeline.ingest.binary`) in bounded memory, whatever the dump's
  length: pass 1 reads the file in blocks (hashing it as it goes) and keeps only the findings
  and the run index of the kept frames; :meth:`BinarySamples.blocks` (pass 2) reads the kept
  frames back from the file;
* the vendor text export (:class:`pipeline.ingest.text.TextExport`) block by block of lines
  (one pass when its header names the rate, else a first one for the median time step);
* a PSINS file (:class:`pipeline.ingest.psins.PsinsFile`) block by block of lines.

Either way the stage sees the same interface: ``header`` (the dump's own session facts),
``period_s``, ``sha256``, :meth:`blocks`, and after them ``n_samples``, :meth:`diagnostics`
and :meth:`fault_times_s` (unit time of the sample each finding is stamped at).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Protocol

import numpy as np

from pipeline.core.errors import DumpFormatError, PipelineError
from pipeline.core.model import Diagnostics, ImuRecord
from pipeline.core.session import Session
from pipeline.core.vocabulary import DumpForm
from pipeline.ingest.binary import BLOCK_BYTES, BLOCK_FRAMES, FrameDecoder, FramePlan
from pipeline.ingest.binaryspec import OWN_LAYOUT, FrameLayout
from pipeline.ingest.detect import detect_form_file
from pipeline.ingest.psins import PsinsFile
from pipeline.ingest.text import TextExport
from pipeline.ingest.timestamps import TimedSamples


class DumpSamples(Protocol):
    """A decoded dump, its samples read in blocks."""

    form: DumpForm
    header: Session
    sha256: str

    @property
    def period_s(self) -> float: ...

    @property
    def n_samples(self) -> int: ...

    def blocks(self) -> Iterator[ImuRecord]: ...

    def diagnostics(self) -> Diagnostics: ...

    def fault_times_s(self) -> np.ndarray: ...

    def close(self) -> None: ...


class BinarySamples(TimedSamples):
    """A binary frame dump decoded from its file in two passes (bounded memory): the
    project's frames, or (``layout``) the frames a format file describes."""

    def __init__(self, path: Path, *, block_bytes: int = BLOCK_BYTES,
                 block_frames: int = BLOCK_FRAMES, layout: FrameLayout = OWN_LAYOUT) -> None:
        self.path = Path(path)
        self.form = DumpForm.BIN if layout is OWN_LAYOUT else DumpForm.BINARY_SPEC
        self.header = Session()
        self._block_frames = block_frames
        self._fd = os.open(self.path, os.O_RDONLY)
        try:
            digest = hashlib.sha256()
            dec = FrameDecoder(name=self.path.name, read_at=self._read_at, layout=layout)
            with open(self.path, "rb") as fh:
                while block := fh.read(block_bytes):
                    digest.update(block)
                    dec.feed(block)
            self.plan: FramePlan = dec.finish()
            self.sha256 = digest.hexdigest()
        except BaseException:
            self.close()
            raise

    def _read_at(self, offset: int, n: int) -> bytes:
        return os.pread(self._fd, n, offset)

    @property
    def timing(self) -> FramePlan:
        return self.plan

    def blocks(self) -> Iterator[ImuRecord]:
        for record, _ in self.plan.blocks(self._read_at, self._block_frames):
            yield record

    def diagnostics(self) -> Diagnostics:
        return self.plan.diagnostics()

    def fault_times_s(self) -> np.ndarray:
        faults = self.plan.diagnostics().faults
        if not faults:
            return np.zeros(0)
        if self.n_samples == 0:
            raise DumpFormatError(f"{self.path.name}: no sample left after the dropped frames "
                                  "(expected at least one finite inertial frame)")
        return self.plan.time_s([self.plan.sample_index(f) for f in faults], self._read_at)

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


class TextSamples(TimedSamples):
    """A vendor text export (or, ``psins``, a PSINS file) decoded from its file block by block
    of lines."""

    def __init__(self, path: Path, *, block_bytes: int = BLOCK_BYTES, psins: bool = False
                 ) -> None:
        self.path = Path(path)
        self.form = DumpForm.PSINS if psins else DumpForm.TEXT

        def chunks() -> Iterator[bytes]:
            with open(self.path, "rb") as fh:
                while block := fh.read(block_bytes):
                    yield block

        with open(self.path, "rb") as fh:
            self.sha256 = hashlib.file_digest(fh, "sha256").hexdigest()
        self.export: TextExport | PsinsFile = (PsinsFile if psins else TextExport)(
            chunks, name=self.path.name)
        self.header = self.export.session

    @property
    def timing(self) -> TextExport | PsinsFile:
        return self.export

    def blocks(self) -> Iterator[ImuRecord]:
        return self.export.blocks()

    def diagnostics(self) -> Diagnostics:
        return self.export.diag

    def fault_times_s(self) -> np.ndarray:
        if isinstance(self.export, PsinsFile):
            return np.zeros(0)  # a PSINS file has no findings
        return self.export.fault_times_s()

    def close(self) -> None:
        pass


def open_dump(path: Path, *, block_bytes: int = BLOCK_BYTES, block_frames: int = BLOCK_FRAMES,
              form: DumpForm | None = None) -> DumpSamples:
    """Detect the form of the dump file ``path`` (unless ``form`` is given: ``--format``) and
    decode it (pass 1 for binary frames).

    Raises:
        PipelineError: unreadable file; DumpFormatError for a bad dump.
    """
    path = Path(path)
    name = path.name
    try:
        form = form or detect_form_file(path, name=name)
        if form == DumpForm.BIN:
            return BinarySamples(path, block_bytes=block_bytes, block_frames=block_frames)
        return TextSamples(path, block_bytes=block_bytes, psins=form == DumpForm.PSINS)
    except OSError as exc:
        raise PipelineError(f"{path}: cannot read: {exc.strerror}") from None
