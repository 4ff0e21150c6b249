"""report.html: report.md rendered to one self-contained HTML page.

The Markdown is rendered by markdown-it-py (CommonMark with GFM tables, raw HTML off, so a
solver message such as ``<class 'ValueError'>`` shows as text) and laid into the jinja2
template ``templates/report.html.j2``. Every image is inlined as a ``data:`` URI, so the
page can be mailed as one file and loads nothing from the network.
"""

from __future__ import annotations

import base64
import mimetypes
from pathlib import Path
from urllib.parse import unquote, urlsplit

import jinja2
from markdown_it import MarkdownIt
from markdown_it.common.utils import escapeHtml
from markdown_it.token import Token
from markupsafe import Markup

__all__ = ["render_html", "write_html"]

_TEMPLATE = "report.html.j2"
_DEFAULT_TITLE = "rmpbench report"

_env = jinja2.Environment(
    loader=jinja2.FileSystemLoader(Path(__file__).parent / "templates"),
    autoescape=True,
    trim_blocks=True,
    lstrip_blocks=True,
    keep_trailing_newline=True,
)


def _data_uri(path: Path) -> str:
    """The bytes of ``path`` as a base64 ``data:`` URI (PNG unless the suffix says else)."""
    mime = mimetypes.guess_type(path.name)[0] or "image/png"
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"


def _resolve(src: str, base_dir: Path) -> Path | None:
    """The file a relative image ``src`` names under ``base_dir``, or None if there is none
    (absolute URLs, paths leaving ``base_dir`` and missing files all give None)."""
    parts = urlsplit(src)
    if parts.scheme or parts.netloc or not parts.path or parts.path.startswith("/"):
        return None
    base = base_dir.resolve()
    path = (base / unquote(parts.path)).resolve()
    if not path.is_relative_to(base) or not path.is_file():
        return None
    return path


def _render_image(self, tokens: list[Token], idx: int, options, env: dict) -> str:
    """markdown-it render rule for images: inline the file, or a visible placeholder."""
    token = tokens[idx]
    src = str(token.attrGet("src") or "")
    if src.startswith("data:"):
        return self.image(tokens, idx, options, env)
    path = _resolve(src, env["base_dir"])
    try:
        uri = None if path is None else _data_uri(path)
    except OSError:  # unreadable: shown like a missing file
        uri = None
    if uri is None:
        name = unquote(src) or "(empty path)"
        return f'<span class="missing-figure">[missing figure: {escapeHtml(name)}]</span>'
    token.attrSet("src", uri)
    return self.image(tokens, idx, options, env)


def _render_table_open(self, tokens: list[Token], idx: int, options, env: dict) -> str:
    """Wrap each table in a scrolling box, so a wide table scrolls instead of the page."""
    return '<div class="table-wrap">\n' + self.renderToken(tokens, idx, options, env)


def _render_table_close(self, tokens: list[Token], idx: int, options, env: dict) -> str:
    return self.renderToken(tokens, idx, options, env) + "</div>\n"


def _markdown() -> MarkdownIt:
    md = MarkdownIt("commonmark", {"html": False}).enable(["table", "strikethrough"])
    md.add_render_rule("image", _render_image)
    md.add_render_rule("table_open", _render_table_open)
    md.add_render_rule("table_close", _render_table_close)
    return md


def render_html(markdown_text: str, base_dir: Path, title: str) -> str:
    """The whole HTML page for ``markdown_text``.

    Each image with a relative path is read from under ``base_dir`` and inlined as a base64
    ``data:`` URI; an image that is missing (or not under ``base_dir``, or an absolute URL,
    which would need the network) is replaced by a visible placeholder naming it.
    """
    body = _markdown().render(markdown_text, {"base_dir": Path(base_dir)})
    return _env.get_template(_TEMPLATE).render(title=title, body=Markup(body))


def _first_heading(markdown_text: str) -> str | None:
    """The text of the first heading of ``markdown_text``, if it has one."""
    tokens = MarkdownIt("commonmark").parse(markdown_text)
    for i, token in enumerate(tokens[:-1]):
        if token.type == "heading_open":
            inline = tokens[i + 1]
            return "".join(
                c.content for c in inline.children or [] if c.type in ("text", "code_inline")
            )
    return None


def write_html(report_md: Path) -> Path:
    """Write report.html beside ``report_md`` (title: its first heading); return its path."""
    report_md = Path(report_md)
    text = report_md.read_text(encoding="utf-8")
    title = _first_heading(text) or _DEFAULT_TITLE
    path = report_md.with_suffix(".html")
    path.write_text(render_html(text, report_md.parent, title), encoding="utf-8")
    return path
