"""The one HTML page of granbench's reports (a study's, an engine comparison's, the
benchmarks'): templates/report/page.html.j2 with the one stylesheet templates/report/style.css.
The title and heading are escaped here; the body is HTML its caller built from escaped pieces
(tables from pandas, figures inlined as data URLs), so a page is one self-contained file."""

from __future__ import annotations

import functools

from jinja2 import Environment, FileSystemLoader, select_autoescape
from markupsafe import Markup

from granbench.resources import templates_dir


@functools.cache
def _env() -> Environment:
    return Environment(loader=FileSystemLoader(str(templates_dir() / "report")),
                       autoescape=select_autoescape(["html", "j2"]), keep_trailing_newline=True)


def stylesheet() -> str:
    return (templates_dir() / "report" / "style.css").read_text()


def page(title: str, body: str, heading: str | None = None) -> str:
    """A whole page: `title` in the tab, `heading` (default: the title) on top, then body."""
    return _env().get_template("page.html.j2").render(
        title=title, heading=title if heading is None else heading,
        style=Markup(stylesheet()), body=Markup(body))
