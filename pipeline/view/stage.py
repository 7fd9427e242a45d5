"""The viewer stage: a processed archive -> a Rerun recording (file, native viewer, web viewer)."""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable
from pathlib import Path

from pipeline.core.errors import PipelineError
from pipeline.core.fileio import atomic_output, check_archive_input, check_output_path
from pipeline.core.vocabulary import ERROR_MODEL_RECORD
from pipeline.view.archive import open_archive
from pipeline.view.envelope import ImuEnvelope
from pipeline.view.load import imu_plan as imu_plan
from pipeline.view.load import load_archive_view
from pipeline.view.recording import write_rrd
from pipeline.view.sinks import serve_web, spawn_viewer
from pipeline.view.unit3d import auto_magnify

DEFAULT_RAW_RATE_HZ = 10.0
#: None: the 3D view magnifies attitude errors automatically (largest error -> ~20 deg).
DEFAULT_MAGNIFY = None
DEFAULT_WEB_PORT = 9090
DEFAULT_GRPC_PORT = 9876


def default_rrd_path(archive: Path) -> Path:
    """``<stem>.rrd`` next to the archive."""
    archive = Path(archive)
    return archive.with_name(f"{archive.stem}.rrd")


def _check_options(raw_rate_hz: float, magnify: float | None) -> None:
    if not (math.isfinite(raw_rate_hz) and raw_rate_hz > 0.0):
        raise PipelineError(f"raw_rate_hz: expected a positive rate in Hz, got {raw_rate_hz!r}",
                            field="raw_rate_hz")
    if magnify is not None and not (math.isfinite(magnify) and magnify > 0.0):
        raise PipelineError(f"magnify: expected a positive factor, got {magnify!r}",
                            field="magnify")


def view(archive: Path, save: Path | None = None, spawn: bool = False, serve: bool = False,
         raw_rate_hz: float = DEFAULT_RAW_RATE_HZ, magnify: float | None = DEFAULT_MAGNIFY, *,
         overwrite: bool = False, web_port: int = DEFAULT_WEB_PORT,
         grpc_port: int = DEFAULT_GRPC_PORT,
         announce: Callable[[str], None] = print,
         imu_envelope: ImuEnvelope | None = None) -> Path | None:
    """Show a processed archive in Rerun; return the ``.rrd`` written, or None if none was kept.

    The recording goes to ``save`` (default ``<stem>.rrd`` next to the archive, written
    atomically), also with ``spawn``, which then opens it in the native viewer of the installed
    rerun-sdk (a viewer that cannot start, e.g. without a display, is a PipelineError within
    seconds; the file stays); ``serve`` hosts the web viewer on localhost,
    prints its address through ``announce`` and blocks until Ctrl-C (the file is kept only if
    ``save`` is given). ``raw_rate_hz`` is how many points per second of ``/imu/data`` to show
    (block means); ``magnify`` the factor on the attitude error in the 3D view (None: the
    largest error of the record shown as about 20 deg, a 1-2-5 factor, stated in the view).
    ``imu_envelope``: ``/imu/data`` already reduced
    (:func:`pipeline.view.load.load_archive_view`).
    """
    archive = Path(archive)
    _check_options(raw_rate_hz, magnify)
    check_archive_input(archive)
    if save is not None:
        out: Path | None = Path(save)
    else:
        out = None if serve and not spawn else default_rrd_path(archive)
    if out is not None:
        if out.suffix != ".rrd":
            raise PipelineError(f"{out}: --save expects a file name ending in .rrd")
        check_output_path(out, inputs=(archive,), overwrite=overwrite, option="--save")
    write = _recording_writer(archive, raw_rate_hz, magnify, imu_envelope)
    if out is not None:
        with atomic_output(out) as tmp:
            write(tmp)
        announce(f"wrote {out}")
    if spawn and out is not None:
        spawn_viewer(out)
    if serve:
        if out is not None:
            serve_web(out, web_port=web_port, grpc_port=grpc_port, announce=announce)
        else:
            with tempfile.TemporaryDirectory(prefix="pipeline-view-") as tmp_dir:
                rrd = Path(tmp_dir) / default_rrd_path(archive).name
                write(rrd)
                serve_web(rrd, web_port=web_port, grpc_port=grpc_port, announce=announce)
    return out


def _recording_writer(archive: Path, raw_rate_hz: float, magnify: float | None,
                      imu_envelope: ImuEnvelope | None) -> Callable[[Path], None]:
    """What writes the recording of ``archive`` to a path: a multi-position record's view
    (:mod:`pipeline.view.error_model`) or the static calibration's, the archive opened once
    and its data loaded once."""
    with open_archive(archive) as src:
        if ERROR_MODEL_RECORD in src.metadata():
            from pipeline.view.error_model import load_sequence_view, write_sequence_rrd

            sequence = load_sequence_view(src, raw_rate_hz)
            return lambda path: write_sequence_rrd(sequence, path)
        data = load_archive_view(src, raw_rate_hz=raw_rate_hz, imu_envelope=imu_envelope)
    shown = auto_magnify(data) if magnify is None else magnify
    return lambda path: write_rrd(data, path, magnify=shown)
