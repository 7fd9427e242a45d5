"""The calibration certificate of the paper's 4250 s record: time beyond processing.

    .venv/bin/python benchmarks/report.py [--repeat 3] [--archive RAW.mcap]

Setup, once, in a temporary directory: ``pipeline simulate --preset paper`` and ``pipeline
ingest --session sample_logs/test-stand.session.toml`` (or --archive), then one warm-up
``process`` (numba cache, matplotlib font cache). Then, best of --repeat each, in this process:

- baseline: :func:`pipeline.process.stage.process` without the certificate;
- the same with ``ProcessOptions(attach=certificate_attachment())`` (the certificate built
  from a snapshot of the processed archive being written and attached to the same file), and
  the difference: the target is <= 2 s beyond processing (issue 13);
- the certificate's parts on the processed archive: gathering the data (metadata records with
  the stored ``allan`` record, the 1 Hz and 10 Hz channels), the five figures, the HTML, the PDF
  (reportlab);
- gathering the data of the same archive without its ``allan`` record (as processed before it
  existed): the Allan deviation then streamed from /imu/data, the form every report had before;
- the figures with every point drawn (no min/max thinning), the straightforward form.

No asserts on time; the numbers are printed with the machine's load.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._baselines import best_of, machine_note, make_paper_archive  # noqa: E402

TARGET_S = 2.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--archive", type=Path, default=None)
    args = ap.parse_args()

    from pipeline.archive.reader import ArchiveReader
    from pipeline.archive.writer import ArchiveWriter
    from pipeline.certificate import plots
    from pipeline.certificate.build import build_document
    from pipeline.certificate.data import load_certificate_data
    from pipeline.core.vocabulary import ALLAN_RECORD
    from pipeline.htmldoc.html import render_html
    from pipeline.htmldoc.pdf import render_pdf
    from pipeline.process.stage import ProcessOptions, process
    from pipeline.run import certificate_attachment

    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        archive = args.archive or make_paper_archive(tmp)[1]
        out = tmp / "paper.processed.mcap"
        attach = certificate_attachment()
        process(archive, out, ProcessOptions(attach=attach, overwrite=True))  # warm-up
        plain_s, _, _ = best_of(args.repeat, lambda: process(
            archive, out, ProcessOptions(overwrite=True)))
        with_s, _, _ = best_of(args.repeat, lambda: process(
            archive, out, ProcessOptions(attach=attach, overwrite=True)))
        extra_s = with_s - plain_s
        print(machine_note())
        print(f"process, no certificate (baseline)  {plain_s:7.3f} s")
        print(f"process + certificate attached      {with_s:7.3f} s   "
              f"({with_s / plain_s:.2f}x the baseline)")
        print(f"  beyond processing                 {extra_s:7.3f} s   (target <= {TARGET_S:g} s: "
              f"{'met' if extra_s <= TARGET_S else 'NOT met'})")

        process(archive, out, ProcessOptions(overwrite=True))
        load_s, _, data = best_of(args.repeat, lambda: load_certificate_data(out))
        figs = (plots.allan_figure, plots.navigation_figure, plots.control_figure,
                plots.running_figure, plots.temperature_figure)
        fig_s, _, _ = best_of(args.repeat, lambda: [f(data) for f in figs])
        doc = build_document(data)
        html_s, _, html = best_of(args.repeat, lambda: render_html(doc))
        pdf_s, _, pdf = best_of(args.repeat, lambda: render_pdf(doc))
        older = tmp / "older.processed.mcap"
        with ArchiveWriter(older, overwrite=True) as w:
            w.copy_from(out, metadata=[n for n, _ in ArchiveReader(out).metadata_records()
                                       if n != ALLAN_RECORD])
        older_s, _, _ = best_of(args.repeat, lambda: load_certificate_data(older))
        print("parts, on the processed archive:")
        print(f"  gather data (records, allan record, channels)     {load_s:7.3f} s   "
              f"(without the allan record, Allan streamed: {older_s:.3f} s)")
        print(f"  five figures (matplotlib Agg, PNG)                {fig_s:7.3f} s")
        print(f"  HTML (jinja2)                                     {html_s:7.3f} s "
              f"({len(html) / 1e3:.0f} kB)")
        print(f"  PDF (reportlab; not part of process)              {pdf_s:7.3f} s "
              f"({len(pdf) / 1e3:.0f} kB)")

        saved = plots.MAX_POINTS
        plots.MAX_POINTS = 10**9  # every point drawn
        full_s, _, _ = best_of(args.repeat, lambda: [f(data) for f in figs])
        plots.MAX_POINTS = saved
        print(f"figures with every point (baseline) {full_s:7.3f} s, thinned {fig_s:.3f} s "
              f"({full_s / fig_s:.1f}x)")


if __name__ == "__main__":
    t0 = time.perf_counter()
    main()
    print(f"(benchmark wall time {time.perf_counter() - t0:.0f} s)")
