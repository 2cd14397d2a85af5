"""User text for the browser, shown literally: the one escape every markdown and plotly string passes.

viser renders `add_markdown` content as GitHub markdown with raw HTML enabled (its client's `rehypeRawDom`),
and plotly renders titles and trace names as its own HTML subset; a truth object's type, a reviewer's name, a
file name or an error message reaching either unescaped runs script in every browser that opens the project.
Notifications, labels, dropdown options and hints are React text nodes (viser's `MessageHandler.tsx`,
`components/common.tsx`): they show any string literally and must not be escaped (it would show `&lt;`).
"""

from __future__ import annotations

import html
import re

_MARKDOWN_PUNCTUATION = re.compile(r"([\\`*_{}\[\]()#+\-.!|~:])")
_LINE_BREAKS = re.compile(r"[\r\n\u2028\u2029]+")


def text(value: object) -> str:
    """`value` as markdown (or plotly) source that renders as exactly its characters, on one line: markdown
    punctuation backslash-escaped (a `|` cannot split a table cell, a `*` cannot start emphasis), then
    HTML-escaped (no tag, no entity of the user's survives)."""
    flat = _LINE_BREAKS.sub(" ", str(value))
    return html.escape(_MARKDOWN_PUNCTUATION.sub(r"\\\1", flat), quote=True)


def plain(value: object) -> str:
    """`value` for plotly titles and trace names, which take HTML but not markdown."""
    return html.escape(_LINE_BREAKS.sub(" ", str(value)), quote=True)
