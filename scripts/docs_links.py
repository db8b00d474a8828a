"""MkDocs hook: every relative link of a page reaches a page or file the site serves, or the build fails.

The pages link to the repository's files, so that they read on a code host (``results/<suite>/leaderboard.md``,
a suite's raw table). On the site those raw tables are not served (``exclude_docs``: their content is in the
suite's page, ``leaderboards/<suite>.md``), so a link to one is rewritten to the suite's page
(`rewrite`). MkDocs itself only logs a link to an excluded file (level INFO, which ``--strict``
ignores): this hook refuses one, and any relative link whose target is neither a served file nor a file of
the docs folder, with a ``PluginError`` that names the page and the link (`check`).

Named in ``mkdocs.yml`` (``hooks:``), after ``scripts/docs_hooks.py``.
"""

from __future__ import annotations

import posixpath
import re
from typing import Any

#: ``](target)`` of a Markdown link or image (an optional title after the target).
LINK = re.compile(r"\]\((?P<url>[^)\s]+)(?P<title>\s+\"[^\"]*\")?\)")
CODE = re.compile(r"^[ \t]*(```|~~~).*?^[ \t]*\1[ \t]*$|`[^`\n]*`", re.MULTILINE | re.DOTALL)
#: A suite's raw tables in its results folder, whose content its page shows.
RAW_TABLE = re.compile(r"^results/(?P<suite>[\w-]+)/(?:leaderboard\.md|paired_[\w-]+\.md|robustness_scores\.md)$")


def _relative(url: str) -> str | None:
    """The path part of ``url`` when it is a relative link to a file (no scheme, not an anchor alone)."""
    if re.match(r"[A-Za-z][A-Za-z0-9+.-]*:", url) or url.startswith(("#", "/")):
        return None
    return url.split("#")[0].split("?")[0] or None


def _target(page_uri: str, path: str) -> str:
    return posixpath.normpath(posixpath.join(posixpath.dirname(page_uri), path))


def rewrite(markdown: str, page_uri: str, suites: set[str]) -> str:
    """Links from ``page_uri`` to a suite's raw tables become links to its page, ``leaderboards/<suite>.md``."""
    def swap(m: re.Match[str]) -> str:
        path = _relative(m.group("url"))
        if path is None:
            return m.group(0)
        raw = RAW_TABLE.match(_target(page_uri, path))
        if raw is None or raw.group("suite") not in suites:
            return m.group(0)
        page = posixpath.relpath(f"leaderboards/{raw.group('suite')}.md", posixpath.dirname(page_uri) or ".")
        anchor = m.group("url")[len(path):]
        return f"]({page}{anchor}{m.group('title') or ''})"

    return _outside_code(markdown, lambda text: LINK.sub(swap, text))


def _outside_code(markdown: str, fn: Any) -> str:
    """``fn`` applied to the parts of ``markdown`` outside code fences and code spans."""
    out, last = [], 0
    for m in CODE.finditer(markdown):
        out += [fn(markdown[last:m.start()]), m.group(0)]
        last = m.end()
    return "".join(out + [fn(markdown[last:])])


def broken(markdown: str, page_uri: str, served: set[str], excluded: set[str]) -> list[str]:
    """The relative links of ``markdown`` (outside code) whose target is not among ``served`` files, with why."""
    found: list[str] = []

    def look(text: str) -> str:
        for m in LINK.finditer(text):
            path = _relative(m.group("url"))
            if path is None:
                continue
            target = _target(page_uri, path)
            if target in excluded:
                found.append(f"{m.group('url')} (not served by the site: excluded_docs)")
            elif target not in served:
                found.append(f"{m.group('url')} (no such file under docs/)")
        return text

    _outside_code(markdown, look)
    return found


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    """Rewrite links to raw suite tables (`rewrite`), then refuse any link the site breaks (`broken`)."""
    from mkdocs.exceptions import PluginError

    uri = page.file.src_uri
    suites = {f.src_uri.split("/")[1][:-3] for f in files if re.fullmatch(r"leaderboards/[\w-]+\.md", f.src_uri)}
    markdown = rewrite(markdown, uri, suites)
    served = {f.src_uri for f in files if not f.inclusion.is_excluded()}
    excluded = {f.src_uri for f in files if f.inclusion.is_excluded()}
    bad = broken(markdown, uri, served, excluded)
    if bad:
        raise PluginError(f"docs links: {uri} links to " + "; ".join(bad))
    return markdown
