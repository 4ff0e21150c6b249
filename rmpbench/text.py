"""Outside text (solver names, scenario names, solver messages) made safe for the report.

A solver's message may hold ANSI colour codes or other control characters, and a name may
hold Markdown or HTML (``<b>``, a backtick, ``*``). :func:`strip_control` removes the
control characters (tables and CSV files get the text without them); :func:`md_text` and
:func:`md_code` write a string as Markdown that shows it exactly as it is, escaped once:
report.html renders report.md with raw HTML off, so nothing is escaped a second time.

It imports nothing of rmpbench, so that the model (rmpbench.verdict writes the verdict's
sentences) and the renderers (rmpbench.report) use the one definition.
"""

from __future__ import annotations

import re
import unicodedata

#: ANSI escape sequences: CSI (colours, cursor moves), OSC (titles, links), other ESC X.
_ANSI = re.compile(r"\x1b\[[0-?]*[ -/]*[@-~]|\x1b\][^\x07\x1b]*(?:\x07|\x1b\\)|\x1b[@-_]")
#: Bidirectional overrides and isolates: they reorder the text shown around them.
_BIDI = frozenset("\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069")
#: Markdown's inline punctuation, backslash-escaped (CommonMark §2.4); & < > become entities.
_PUNCTUATION = re.compile(r"([\\`*\[\]~|])")
_UNDERSCORE = re.compile(r"(?<![A-Za-z0-9])_|_(?![A-Za-z0-9])")  # one that can open or close


def strip_control(text: str) -> str:
    """``text`` without ANSI escape sequences, control characters (but line breaks and
    tabs) and bidirectional overrides."""
    text = _ANSI.sub("", str(text))
    return "".join(
        ch for ch in text if ch in "\n\t" or (unicodedata.category(ch) != "Cc" and ch not in _BIDI)
    )


def md_text(text: str) -> str:
    """``text`` as Markdown text that shows it as it is, in a line or a table cell: control
    characters removed, line breaks as spaces, & < > as entities (never raw HTML), and the
    punctuation that would start emphasis, a code span, a link or a table cell escaped."""
    text = " ".join(strip_control(text).split("\n"))
    for raw, safe in (("&", "&amp;"), ("<", "&lt;"), (">", "&gt;")):
        text = text.replace(raw, safe)
    text = _PUNCTUATION.sub(r"\\\1", text)
    return _UNDERSCORE.sub(r"\\_", text)


def md_code(text: str) -> str:
    """``text`` as one inline code span, whatever backticks it holds (CommonMark §6.1): a
    fence longer than its longest run of backticks, padded when it starts or ends with one.
    Not for a table cell (a ``|`` there ends the cell): use :func:`md_text`."""
    text = " ".join(strip_control(text).split("\n"))
    longest = max((len(run) for run in re.findall(r"`+", text)), default=0)
    fence = "`" * (longest + 1)
    pad = " " if text.startswith("`") or text.endswith("`") or not text.strip() else ""
    return f"{fence}{pad}{text}{pad}{fence}"


__all__ = ["md_code", "md_text", "strip_control"]
