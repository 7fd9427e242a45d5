"""The shared look of the project's static reports: the calibration certificate and the fleet page.

A report is built as a :class:`~pipeline.htmldoc.document.Document` (sections of key-value
lists, tables, paragraphs and figures, all plain strings and PNG bytes), then rendered by
:func:`~pipeline.htmldoc.html.render_html` (one self-contained HTML file: CSS inlined, plots
as base64 PNG, no network needed to open it) and :func:`~pipeline.htmldoc.pdf.render_pdf`
(the same document as a PDF through reportlab). Plots use one matplotlib style
(:mod:`pipeline.htmldoc.style`), so every page of the project looks alike.
"""
