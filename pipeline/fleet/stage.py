"""``pipeline fleet``: the fleet table -> its analytics (:mod:`pipeline.fleet.analytics`) and,
when asked, the fleet page (:mod:`pipeline.fleet.page`), written atomically."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.core.errors import PipelineError
from pipeline.core.fileio import atomic_output, check_output_path
from pipeline.fleet.analytics import FleetAnalysis, analyse
from pipeline.fleet.table import read_fleet


@dataclass(frozen=True)
class FleetResult:
    """What one fleet run made: the analysis and the page written (None: none asked for)."""

    analysis: FleetAnalysis
    page: Path | None

    def to_json(self) -> dict[str, Any]:
        """The analysis as JSON (every row of every table)."""
        return self.analysis.to_json()

    def summary(self) -> str:
        """A few lines: serials, sessions, flagged units and outliers, the spec's counts."""
        a = self.analysis
        flagged = a.flagged()
        lines = [f"{a.serials} serials, {a.sessions} sessions, {a.failed_rows} failed rows; "
                 f"{flagged['serial'].n_unique()} serials flagged (sessions scatter more than "
                 f"their 1 sigma), {a.outliers.height} outlier values"]
        if a.spec_name is not None:
            c = a.latest_counts
            lines.append(f"spec {a.spec_name}: latest session per serial PASS {c['PASS']}, "
                         f"FAIL {c['FAIL']}, INCOMPLETE {c['INCOMPLETE']}")
        if self.page is not None:
            lines.append(f"wrote {self.page}")
        return "\n".join(lines)


def fleet(table: Path, output: Path | None = None, *, spec: Path | None = None,
          overwrite: bool = False) -> FleetResult:
    """Analyse the fleet table ``table`` (written by ``pipeline batch``), checked against the
    unit specification ``spec`` (TOML) when given; write the page ``output`` (.html) if given.

    Raises:
        PipelineError: ``output`` is not an .html path, exists without ``overwrite``, or is the
            table; the table or the spec cannot be read.
    """
    if output is not None:
        if output.suffix.lower() not in (".html", ".htm"):
            raise PipelineError(f"output: {output}: expected an .html path", field="output")
        check_output_path(output, inputs=(table,), overwrite=overwrite)
    parsed = None
    if spec is not None:
        from pipeline.core.spec import load_spec

        parsed = load_spec(spec)
    rows = read_fleet(table)
    analysis = analyse(rows, parsed)
    if output is not None:
        from pipeline.fleet.page import render_page

        html = render_page(rows, analysis, table)
        with atomic_output(output) as tmp:
            tmp.write_text(html, encoding="utf-8")
    return FleetResult(analysis=analysis, page=output)
