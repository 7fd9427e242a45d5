"""The calibration certificate of one unit: ``pipeline report PROCESSED.mcap -o UNIT.html``.

``data`` gathers what a processed archive holds into plain dataclasses (one per section),
``spec`` checks them against a unit specification (TOML), ``plots`` draws the figures,
``build`` turns it all into a :class:`pipeline.htmldoc.document.Document`, and ``stage``
writes the HTML, the PDF and the JSON. The look is the shared one of :mod:`pipeline.htmldoc`.
"""
