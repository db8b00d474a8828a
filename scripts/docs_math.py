"""MkDocs hook: display math (``$$ … $$`` blocks) typeset as MathML when the site is built, with no network.

The pages keep plain TeX between ``$$`` lines, which a code host renders as it is. On the site, each block
becomes MathML (``latex2mathml``, pure Python), which the browser typesets itself: no MathJax or KaTeX
script, nothing fetched at view time. The TeX is taken out of the page *before* Markdown runs (Markdown would
eat the double-backslash row breaks of a matrix and read ``_`` as emphasis), replaced by a token of letters and digits
that Markdown leaves alone, and the token is replaced by the MathML after the page is HTML. A block that
does not convert fails the build (``PluginError`` naming the page and the block's first line).

Named in ``mkdocs.yml`` (``hooks:``).
"""

from __future__ import annotations

import re
from typing import Any

#: A display block: a line ``$$`` (indented as its list item may be), the TeX, a line ``$$``.
BLOCK = re.compile(r"^(?P<indent>[ \t]*)\$\$[ \t]*\n(?P<tex>.*?)\n[ \t]*\$\$[ \t]*$", re.MULTILINE | re.DOTALL)
FENCE = re.compile(r"^[ \t]*(```|~~~).*?^[ \t]*\1[ \t]*$", re.MULTILINE | re.DOTALL)
_TOKEN = "LFMATHBLOCK{page}X{n}X"

_blocks: dict[str, list[str]] = {}


def to_mathml(tex: str) -> str:
    """The MathML of display-math ``tex`` (a ``<math display="block">`` element).

    Raises:
        ValueError: ``tex`` does not convert.
    """
    from latex2mathml.converter import convert

    try:
        return str(convert(tex.strip(), display="block"))
    except Exception as err:  # noqa: BLE001 - latex2mathml raises its own types and plain ones alike
        first = tex.strip().splitlines()[0] if tex.strip() else "(empty)"
        raise ValueError(f"cannot typeset the block starting {first!r}: {err}") from None


def take_math(markdown: str, page_id: str) -> tuple[str, list[str]]:
    """``markdown`` with each display block (outside code fences) replaced by a token, and the blocks' MathML.

    Raises:
        ValueError: a block does not convert (`to_mathml`).
    """
    fences = [(m.start(), m.end()) for m in FENCE.finditer(markdown)]
    out: list[str] = []

    def swap(m: re.Match[str]) -> str:
        if any(a <= m.start() < b for a, b in fences):
            return m.group(0)
        out.append(to_mathml(m.group("tex")))
        return f"{m.group('indent')}{_TOKEN.format(page=page_id, n=len(out) - 1)}"

    return BLOCK.sub(swap, markdown), out


def put_math(html: str, page_id: str, blocks: list[str]) -> str:
    """``html`` with each token of `take_math` replaced by its MathML (a paragraph of it becomes the block)."""
    for n, mathml in enumerate(blocks):
        token = _TOKEN.format(page=page_id, n=n)
        html = html.replace(f"<p>{token}</p>", mathml).replace(token, mathml)
    return html


def _page_id(page: Any) -> str:
    return re.sub(r"[^A-Za-z0-9]", "", page.file.src_uri) or "page"


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    """Take the display math out of the page before Markdown (`take_math`)."""
    from mkdocs.exceptions import PluginError

    if "$$" not in markdown:
        return markdown
    try:
        markdown, blocks = take_math(markdown, _page_id(page))
    except ValueError as err:
        raise PluginError(f"docs math: {page.file.src_uri}: {err}") from None
    _blocks[page.file.src_uri] = blocks
    return markdown


def on_page_content(html: str, page: Any, config: Any, files: Any) -> str:
    """Put the page's display math back, as MathML (`put_math`)."""
    blocks = _blocks.pop(page.file.src_uri, None)
    return put_math(html, _page_id(page), blocks) if blocks else html
