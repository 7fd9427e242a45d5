"""Render a :class:`~pipeline.htmldoc.document.Document` as a PDF with reportlab (platypus).

Why reportlab and not an HTML-to-PDF converter: it installs with pip alone (pure Python plus
pillow, which matplotlib brings anyway), it lays out tables that break across pages, and it
takes the same document model and the same PNG figures as the HTML page, so both carry the
same content. xhtml2pdf would render the HTML itself but brings a long dependency chain
(pyHanko, cryptography, html5lib, python-bidi) for a CSS subset; a headless browser's
print-to-PDF is not pip-installable. ``benchmarks/report.py`` prints the time it takes.
The output has a fixed creation date and document id, so the same document gives the same
bytes.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any
from xml.sax.saxutils import escape

from reportlab.lib import colors
from reportlab.lib.pagesizes import A4
from reportlab.lib.styles import ParagraphStyle, getSampleStyleSheet
from reportlab.lib.units import mm
from reportlab.platypus import (
    Image,
    KeepTogether,
    Paragraph,
    SimpleDocTemplate,
    Spacer,
    Table,
    TableStyle,
)

from pipeline.htmldoc import document as d
from pipeline.htmldoc.style import FAIL_COLOR, PASS_COLOR

_TONE_COLOR = {"pass": PASS_COLOR, "fail": FAIL_COLOR, "missing": "#888888",
               "bound": "#7d6608", "note": "#666666"}


def _styles() -> dict[str, ParagraphStyle]:
    base = getSampleStyleSheet()
    body = ParagraphStyle("body", parent=base["BodyText"], fontName="Helvetica", fontSize=8.5,
                          leading=10.5)
    return {
        "title": ParagraphStyle("title", parent=base["Title"], fontSize=17, leading=21,
                                alignment=0, spaceAfter=2),
        "subtitle": ParagraphStyle("subtitle", parent=body, textColor=colors.HexColor("#666666"),
                                   fontSize=9.5, spaceAfter=6),
        "h2": ParagraphStyle("h2", parent=base["Heading2"], fontSize=12.5, leading=15,
                             spaceBefore=10, spaceAfter=4),
        "body": body,
        "cell": ParagraphStyle("cell", parent=body, fontSize=7.5, leading=9),
        "head": ParagraphStyle("head", parent=body, fontSize=7.5, leading=9,
                               fontName="Helvetica-Bold"),
        "caption": ParagraphStyle("caption", parent=body, fontSize=7.5, leading=9,
                                  textColor=colors.HexColor("#666666"), spaceAfter=6),
        "verdict": ParagraphStyle("verdict", parent=body, fontSize=13, leading=17,
                                  fontName="Helvetica-Bold", textColor=colors.white),
    }


def _text(c: d.Cell, style: ParagraphStyle) -> Paragraph:
    text = escape(c.text)
    color = _TONE_COLOR.get(c.tone)
    if color:
        bold = c.tone in ("pass", "fail")
        text = f'<font color="{color}">{"<b>" if bold else ""}{text}{"</b>" if bold else ""}</font>'
        if c.tone == "missing":
            text = f"<i>{text}</i>"
    return Paragraph(text, style)


def _grid(rows: list[list[Paragraph]], widths: list[float] | None, header: bool) -> Table:
    t = Table(rows, colWidths=widths, repeatRows=1 if header else 0, hAlign="LEFT")
    style = [
        ("GRID", (0, 0), (-1, -1), 0.4, colors.HexColor("#d5d8dc")),
        ("VALIGN", (0, 0), (-1, -1), "TOP"),
        ("TOPPADDING", (0, 0), (-1, -1), 1.5),
        ("BOTTOMPADDING", (0, 0), (-1, -1), 1.5),
    ]
    if header:
        style.append(("BACKGROUND", (0, 0), (-1, 0), colors.HexColor("#f2f4f6")))
    t.setStyle(TableStyle(style))
    return t


def _flowables(doc: d.Document, width_pt: float) -> list[object]:
    st = _styles()
    out: list[object] = [Paragraph(escape(doc.title), st["title"]),
                         Paragraph(escape(doc.subtitle), st["subtitle"])]
    if doc.verdict is not None:
        color = _TONE_COLOR.get(doc.verdict.tone, "#888888")
        banner = Table([[Paragraph(escape(doc.verdict.text), st["verdict"])]], hAlign="LEFT")
        banner.setStyle(TableStyle([("BACKGROUND", (0, 0), (-1, -1), colors.HexColor(color))]))
        out += [banner, Spacer(1, 4)]
    for i, section in enumerate(doc.sections, 1):
        head = Paragraph(f"{i}. {escape(section.title)}", st["h2"])
        first = True
        for block in section.blocks:
            items: list[object] = []
            if isinstance(block, d.KeyValues):
                rows = [[Paragraph(escape(k), st["cell"]), _text(v, st["cell"])]
                        for k, v in block.items]
                items.append(_grid(rows, [0.32 * width_pt, 0.68 * width_pt], header=False))
            elif isinstance(block, d.Table):
                rows = [[Paragraph(escape(h), st["head"]) for h in block.header]]
                rows += [[_text(c, st["cell"]) for c in row] for row in block.rows]
                items.append(_grid(rows, None, header=True))
                if block.caption:
                    items.append(Paragraph(escape(block.caption), st["caption"]))
            elif isinstance(block, d.Paragraph):
                items.append(_text(d.Cell(block.text, block.tone), st["body"]))
            elif isinstance(block, d.Figure):
                img = Image(io.BytesIO(block.png))
                scale = width_pt / img.imageWidth
                img.drawWidth, img.drawHeight = width_pt, img.imageHeight * scale
                items += [img, Paragraph(escape(block.caption), st["caption"])]
            items.append(Spacer(1, 3))
            if first:
                items.insert(0, head)
                first = False
            out.append(KeepTogether(items) if isinstance(block, d.Figure) or len(items) < 4
                       else items)
        if first:
            out.append(head)
    flat: list[object] = []
    for item in out:
        flat.extend(item if isinstance(item, list) else [item])
    return flat


def render_pdf(doc: d.Document) -> bytes:
    """The document as PDF bytes (A4 portrait)."""
    buf = io.BytesIO()
    margin = 14 * mm
    pdf = SimpleDocTemplate(buf, pagesize=A4, leftMargin=margin, rightMargin=margin,
                            topMargin=margin, bottomMargin=margin, title=doc.title,
                            author="sins-calibration-pipeline", invariant=1)
    footer = doc.footer

    def on_page(canvas: Any, template: Any) -> None:  # reportlab is untyped
        canvas.saveState()
        canvas.setFont("Helvetica", 7)
        canvas.setFillColor(colors.HexColor("#666666"))
        canvas.drawString(margin, 8 * mm, f"{doc.title} - page {canvas.getPageNumber()}")
        if footer:
            canvas.drawRightString(A4[0] - margin, 8 * mm, footer[:120])
        canvas.restoreState()

    pdf.build(_flowables(doc, A4[0] - 2 * margin), onFirstPage=on_page, onLaterPages=on_page)
    return buf.getvalue()


def write_pdf(doc: d.Document, path: Path) -> None:
    """Write the PDF atomically."""
    from pipeline.core.fileio import atomic_output

    with atomic_output(Path(path)) as tmp:
        tmp.write_bytes(render_pdf(doc))
