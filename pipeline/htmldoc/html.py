"""Render a :class:`~pipeline.htmldoc.document.Document` as one self-contained HTML page.

jinja2 template ``templates/base.html.j2`` with the stylesheet ``templates/style.css`` inlined
and every figure as a base64 ``data:image/png`` URI: the file opens anywhere, offline. The
template autoescapes every string, so text from an archive (unit names, notes) cannot inject
markup. The output is the same for the same document (no date of rendering in it).
"""

from __future__ import annotations

import base64
from importlib import resources

import jinja2

from pipeline.htmldoc.document import Document, Figure, KeyValues, Paragraph, Table
from pipeline.htmldoc.style import FAIL_COLOR, PASS_COLOR

_TEMPLATES = resources.files("pipeline.htmldoc") / "templates"


def _environment() -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.FunctionLoader(lambda name: (_TEMPLATES / name).read_text("utf-8")),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.filters["b64"] = lambda data: base64.b64encode(data).decode("ascii")
    env.tests["keyvalues"] = lambda b: isinstance(b, KeyValues)
    env.tests["table"] = lambda b: isinstance(b, Table)
    env.tests["paragraph"] = lambda b: isinstance(b, Paragraph)
    env.tests["figure"] = lambda b: isinstance(b, Figure)
    return env


def stylesheet() -> str:
    """The shared CSS (also for pages that build their own template)."""
    css = (_TEMPLATES / "style.css").read_text("utf-8")
    return css.replace("@PASS@", PASS_COLOR).replace("@FAIL@", FAIL_COLOR)


def render_html(doc: Document, template: str = "base.html.j2") -> str:
    """The page as a string (UTF-8 when written)."""
    return _environment().get_template(template).render(doc=doc, css=stylesheet())
