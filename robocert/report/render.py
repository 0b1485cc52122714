"""Report text from the Jinja2 templates in ``robocert/report/templates``.

Templates are Markdown or HTML with Jinja2 statements; the environments are
strict (an undefined name is an error, not an empty string); autoescaping is off
for Markdown and on for HTML. Number formatting lives in the filters registered here, so that
every report writes numbers the same way.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any

__all__ = ["render", "render_html", "fmt_number"]


def fmt_number(x: Any, digits: int = 4) -> str:
    """``x`` with ``digits`` significant digits; None as "-", non-finite as written."""
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if not math.isfinite(x):
            return str(x)
        return f"{x:.{digits}g}"
    return str(x)


@lru_cache(maxsize=2)
def _environment(html: bool = False) -> Any:
    """The Markdown environment, or with ``html`` the HTML one (autoescape on)."""
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.PackageLoader("robocert.report", "templates"),
        undefined=jinja2.StrictUndefined,
        autoescape=html,
        keep_trailing_newline=not html,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.filters["g"] = fmt_number
    return env


def render(template: str, **context: Any) -> str:
    """Render the Markdown template ``templates/<template>`` with ``context``."""
    return _environment().get_template(template).render(**context)


def render_html(template: str, **context: Any) -> str:
    """Render the HTML template ``templates/<template>``, every value escaped unless it
    is ``markupsafe.Markup``."""
    return _environment(True).get_template(template).render(**context)
