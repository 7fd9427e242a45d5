"""Archives leave the page cache as they are written (pipeline.core.fileio.DropBehind).

The bytes of an archive do not depend on the drop-behind window; once written and synced, its
pages are no longer resident (read with mincore(2)); copying an archive drops the pages of its
attachment, read once, and keeps those of its chunks, which later passes read again.
"""

from __future__ import annotations

import ctypes
import mmap
import os
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from pipeline.archive import codec
from pipeline.archive import schemas as sch
from pipeline.archive.reader import ArchiveReader
from pipeline.archive.writer import ArchiveWriter
from pipeline.core.fileio import DropBehind

PAGE = mmap.PAGESIZE
#: File systems whose files live in memory: their pages cannot leave it.
IN_MEMORY_FS = {"tmpfs", "ramfs", "devtmpfs"}

linux_only = pytest.mark.skipif(
    not sys.platform.startswith("linux") or not hasattr(os, "posix_fadvise"),
    reason="posix_fadvise and mincore(2) as Linux has them")


def _fs_type(path: Path) -> str:
    """The type of the file system holding ``path`` (the longest mount point above it)."""
    best, kind = "", ""
    target = str(path.resolve())
    with open("/proc/self/mounts") as fh:
        for line in fh:
            fields = line.split()
            mount = fields[1].replace("\\040", " ")
            inside = target == mount or target.startswith(mount.rstrip("/") + "/")
            if inside and len(mount) >= len(best):
                best, kind = mount, fields[2]
    return kind


def _resident(path: Path) -> np.ndarray:
    """Per page of ``path``: True where the page is in the page cache (mincore(2) of a read-only
    shared mapping, which faults nothing in)."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.mmap.restype = ctypes.c_void_p
    libc.mmap.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int, ctypes.c_int,
                          ctypes.c_int, ctypes.c_long]
    libc.munmap.argtypes = [ctypes.c_void_p, ctypes.c_size_t]
    libc.mincore.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.POINTER(ctypes.c_ubyte)]
    size = path.stat().st_size
    pages = (size + PAGE - 1) // PAGE
    vec = (ctypes.c_ubyte * pages)()
    with open(path, "rb") as fh:
        addr = libc.mmap(None, size, mmap.PROT_READ, mmap.MAP_SHARED, fh.fileno(), 0)
        if addr in (None, ctypes.c_void_p(-1).value):
            raise OSError(ctypes.get_errno(), "mmap")
        try:
            if libc.mincore(ctypes.c_void_p(addr), size, vec) != 0:
                raise OSError(ctypes.get_errno(), "mincore")
        finally:
            libc.munmap(ctypes.c_void_p(addr), size)
    return (np.frombuffer(vec, dtype=np.uint8) & 1).astype(bool)


def _pages_within(start: int, stop: int) -> slice:
    """The pages lying wholly within bytes [start, stop)."""
    return slice(-(-start // PAGE), stop // PAGE)


@pytest.fixture
def disk_dir(tmp_path: Path) -> Path:
    if _fs_type(tmp_path) in IN_MEMORY_FS:
        pytest.skip(f"{tmp_path} is on {_fs_type(tmp_path)}, which keeps files in memory")
    return tmp_path


def _write(path: Path, dump: Path, **kw: int) -> None:
    """An archive of 20,000 velocity messages (chunks of 64 KiB) and ``dump`` attached."""
    t = np.arange(1, 20_001, dtype=np.int64) * 10_000_000
    vec = np.random.default_rng(1).normal(size=(len(t), 3))
    with ArchiveWriter(path, chunk_size=64 << 10, **kw) as w:
        w.write_messages("/nav/free/velocity", sch.VECTOR3_STAMPED, t,
                         codec.encode_vector3_stamped(t, vec))
        w.add_attachment_file("unit.bin", dump, block_bytes=1 << 20)


@pytest.fixture
def dump(tmp_path: Path) -> Path:
    path = tmp_path / "unit.bin"
    path.write_bytes(np.random.default_rng(2).integers(0, 256, 6 << 20, np.uint8).tobytes())
    return path


def test_drop_behind_drops_all_but_the_last_two_windows(tmp_path: Path) -> None:
    # 10.5 MiB in blocks of 256 KiB, windows of 1 MiB: the tenth full window was sent to disk
    # at 10 MiB, and everything before the ninth is asked to leave the cache.
    path = tmp_path / "f.bin"
    with open(path, "wb") as fh:
        behind = DropBehind(fh.fileno(), 1 << 20)
        for _ in range(42):
            fh.write(b"\x5a" * (256 << 10))
            behind.advance(fh.tell())
    assert behind.dropped_bytes == 9 << 20
    with open(path, "wb") as fh:
        small = DropBehind(fh.fileno(), 64 << 20)
        fh.write(b"\x5a" * (8 << 20))
        small.advance(fh.tell())
    assert small.dropped_bytes == 0  # under one window: nothing to drop
    with pytest.raises(ValueError, match="positive"):
        DropBehind(0, 0)


@linux_only
def test_archive_bytes_do_not_depend_on_the_window_and_leave_the_cache(
        disk_dir: Path, dump: Path) -> None:
    small, default = disk_dir / "small.mcap", disk_dir / "default.mcap"
    _write(small, dump, drop_behind_bytes=256 << 10)
    _write(default, dump)
    # Synced by the atomic rename, then dropped whole: no page of either archive is resident.
    for path in (small, default):
        assert path.stat().st_size > 6 << 20
        assert _resident(path).sum() == 0
    assert small.read_bytes() == default.read_bytes()
    with open(small, "rb") as fh:
        (att,) = list(make_reader(fh).iter_attachments())
    assert att.data == dump.read_bytes()


@linux_only
def test_copy_drops_the_source_attachment_and_keeps_its_chunks(
        disk_dir: Path, dump: Path) -> None:
    src, out = disk_dir / "raw.mcap", disk_dir / "processed.mcap"
    _write(src, dump)
    src.read_bytes()  # every page of the source in the cache, as after ingest
    assert _resident(src).all()
    with ArchiveWriter(out) as w:
        w.copy_from(src)
    summary = ArchiveReader(src).summary
    (ai,) = summary.attachment_indexes
    chunks = summary.chunk_indexes
    resident = _resident(src)
    attachment = resident[_pages_within(ai.offset + ai.length - ai.data_size - 4,
                                        ai.offset + ai.length - 4)]
    kept = resident[_pages_within(chunks[0].chunk_start_offset,
                                  chunks[-1].chunk_start_offset + chunks[-1].chunk_length)]
    assert attachment.size > 1000 and not attachment.any()
    assert kept.size > 100 and kept.all()
    assert ArchiveReader(out).read_topic("/nav/free/velocity")["vector"].shape == (20_000, 3)
