"""A decoded dump as the ingest stage writes it: the samples in blocks, findings, stamps.

:func:`open_dump` detects the form of a dump file and decodes it:

* binary frames (:mod:`pipeline.ingest.binary`) in bounded memory, whatever the dump's
  length: pass 1 reads the file in blocks (hashing it as it goes) and keeps only the findings
  and the run index of the kept frames; :meth:`BinarySamples.blocks` (pass 2) reads the kept
  frames back from the file;
* the vendor text export (:class:`pipeline.ingest.text.TextExport`) block by block of lines
  (one pass when its header names the rate, else a first one for the median time step);
* the PSINS file is decoded whole (:mod:`pipeline.ingest.psins`) and handed on in blocks.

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

from pipeline.errors import DumpFormatError, PipelineError
from pipeline.ingest.binary import BLOCK_BYTES, BLOCK_FRAMES, FrameDecoder, FramePlan
from pipeline.ingest.channels import fault_sample_index
from pipeline.ingest.detect import detect_form_file
from pipeline.ingest.psins import decode_psins
from pipeline.ingest.text import TextExport
from pipeline.model import Diagnostics, ImuRecord, Session
from pipeline.vocabulary import DumpForm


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


class BinarySamples:
    """A binary frame dump decoded from its file in two passes (bounded memory)."""

    form = DumpForm.BIN

    def __init__(self, path: Path, *, block_bytes: int = BLOCK_BYTES,
                 block_frames: int = BLOCK_FRAMES) -> None:
        self.path = Path(path)
        self.header = Session()
        self._block_frames = block_frames
        self._fd = os.open(self.path, os.O_RDONLY)
        try:
            digest = hashlib.sha256()
            dec = FrameDecoder(name=self.path.name, read_at=self._read_at)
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
    def period_s(self) -> float:
        return self.plan.period_s

    @property
    def n_samples(self) -> int:
        return self.plan.n_samples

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


class RecordSamples:
    """A dump decoded whole into one record (the text forms), handed on in blocks."""

    def __init__(self, form: DumpForm, record: ImuRecord, diag: Diagnostics, header: Session,
                 sha256: str, *, block_frames: int = BLOCK_FRAMES) -> None:
        self.form = form
        self.record = record
        self.diag = diag
        self.header = header
        self.sha256 = sha256
        self._block_frames = block_frames

    @property
    def period_s(self) -> float:
        return self.record.period_s

    @property
    def n_samples(self) -> int:
        return len(self.record)

    def blocks(self) -> Iterator[ImuRecord]:
        for a in range(0, len(self.record), self._block_frames):
            yield self.record.slice(slice(a, a + self._block_frames))

    def diagnostics(self) -> Diagnostics:
        return self.diag

    def fault_times_s(self) -> np.ndarray:
        seq = self.record.sequence
        return np.array([self.record.time_s[fault_sample_index(f, seq, None)]
                         for f in self.diag.faults], dtype=np.float64)

    def close(self) -> None:
        pass


class TextSamples:
    """A vendor text export decoded from its file block by block of lines."""

    form = DumpForm.TEXT

    def __init__(self, path: Path, *, block_bytes: int = BLOCK_BYTES) -> None:
        self.path = Path(path)

        def chunks() -> Iterator[bytes]:
            with open(self.path, "rb") as fh:
                while block := fh.read(block_bytes):
                    yield block

        with open(self.path, "rb") as fh:
            self.sha256 = hashlib.file_digest(fh, "sha256").hexdigest()
        self.export = TextExport(chunks, name=self.path.name)
        self.header = self.export.session

    @property
    def period_s(self) -> float:
        return self.export.period_s

    @property
    def n_samples(self) -> int:
        return self.export.n_samples

    def blocks(self) -> Iterator[ImuRecord]:
        return self.export.blocks()

    def diagnostics(self) -> Diagnostics:
        return self.export.diag

    def fault_times_s(self) -> np.ndarray:
        return self.export.fault_times_s()

    def close(self) -> None:
        pass


def open_dump(path: Path, *, block_bytes: int = BLOCK_BYTES,
              block_frames: int = BLOCK_FRAMES) -> DumpSamples:
    """Detect the form of the dump file ``path`` and decode it (pass 1 for binary frames).

    Raises:
        PipelineError: unreadable file; DumpFormatError for a bad dump.
    """
    path = Path(path)
    name = path.name
    try:
        form = detect_form_file(path, name=name)
        if form == DumpForm.BIN:
            return BinarySamples(path, block_bytes=block_bytes, block_frames=block_frames)
        if form == DumpForm.TEXT:
            return TextSamples(path, block_bytes=block_bytes)
        raw = path.read_bytes()
    except OSError as exc:
        raise PipelineError(f"{path}: cannot read: {exc.strerror}") from None
    sha = hashlib.sha256(raw).hexdigest()
    record, diag, header = decode_psins(raw, name=name)
    return RecordSamples(form, record, diag, header, sha, block_frames=block_frames)
