"""MkDocs hooks: the site's result pages are made from the committed results when the site is built.

Named in ``mkdocs.yml`` (``hooks:``). Two things happen at build time, so that no page holds a pasted
copy of a result:

* ``on_files`` makes one page per suite, ``leaderboards/<suite>.md`` (in place of the stand-in of that name in
  ``docs/``, which points a reader of the repository to the folder), made from
  ``docs/results/<suite>/``: the leaderboard (``leaderboard.md``), the paired comparisons
  (``paired_<suite>.md``) and the per-axis robustness scores (``robustness_scores.md``) where they
  exist, and every figure (PNG, GIF) found under the folder. A suite without its ``leaderboard.md``
  fails the build (a ``PluginError`` naming the file).
* ``on_files`` also makes ``api/<package>.md`` (likewise in place of its stand-in) for each package of
  `API_PACKAGES`: the package's
  docstring, then one mkdocstrings block per module found in its folder now (a new module gets its
  section without anyone editing a page).
* ``on_page_markdown`` fills every ``<!-- table:NAME -->…<!-- /table:NAME -->`` block of a page with
  the table ``scripts/update_readme.py`` fills the README's with (the same code, the same files); the
  headline table's links to a suite's results folder become links to its page.
"""

from __future__ import annotations

import importlib.util
import re
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # mkdocs is imported where it is used: the page makers run (and are tested) without it
    from mkdocs.structure.files import Files

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"

# suite folder under docs/results -> (page title, the command that produced it)
SUITE_PAGES: dict[str, tuple[str, str]] = {
    "paper": ("The paper's scenario",
              "python evaluate.py --policy all --suite paper --out docs/results/paper --overwrite"),
    "robustness": ("Robustness suite (one perturbation at a time)",
                   "python evaluate.py --policy all --suite robustness --seeds 3 --out docs/results/robustness "
                   "--overwrite"),
    "heldout": ("Held-out suite (the training family, unseen seeds)",
                "python evaluate.py --policy all --suite heldout --seeds 2 --out docs/results/heldout --overwrite"),
    "formation-paper": ("Formation: the paper's scenario with a wedge",
                        "python evaluate.py --policy formation:neurorobust,formation:pid,formation:neurorobust-lp,"
                        "formation:nominal-fl,neurorobust --scenario formation "
                        "--out docs/results/formation-paper --overwrite --figures formation:neurorobust"),
    "formation": ("Formation suite",
                  "python evaluate.py --policy formation:all,neurorobust --suite formation "
                  "--out docs/results/formation --overwrite"),
    "formation-heldout": ("Formation held-out suite",
                          "python evaluate.py --policy formation:all,neurorobust --suite formation-heldout "
                          "--out docs/results/formation-heldout --overwrite"),
}
FIGURE_SUFFIXES = (".png", ".gif")
API_PACKAGES = ("common", "envs", "controllers", "evaluation", "agents", "policies", "harness")


@cache
def _update_readme() -> ModuleType:
    """``scripts/update_readme.py`` as a module (``scripts/`` is not a package)."""
    spec = importlib.util.spec_from_file_location("update_readme", ROOT / "scripts" / "update_readme.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _caption(path: Path, folder: Path) -> str:
    """A figure's caption from its path: ``figures/paper/neurorobust/fig3_wheel_speeds.png`` → policy and name."""
    rel = path.relative_to(folder)
    name = path.stem.replace("_", " ")
    return f"{rel.parts[-2]}: {name}" if rel.parts[0] == "figures" and len(rel.parts) >= 3 else name


def suite_page(suite: str, results: Path = RESULTS) -> str:
    """The markdown of ``leaderboards/<suite>.md``, read from ``results/<suite>/`` now.

    Raises:
        FileNotFoundError: the suite's ``leaderboard.md`` is missing.
    """
    title, command = SUITE_PAGES[suite]
    folder = results / suite
    board = folder / "leaderboard.md"
    if not board.is_file():
        shown = board.relative_to(ROOT) if board.is_relative_to(ROOT) else board
        raise FileNotFoundError(f"{shown} is missing (run: {command})")
    rel = f"../results/{suite}"
    parts = [f"# {title}", "",
             f"Produced by `{command}`; this page is made from `docs/results/{suite}/` each time the site is "
             f"built. All rows as CSV: [leaderboard.csv]({rel}/leaderboard.csv). How the tables rank and what "
             "each column means: [Leaderboards and metrics](index.md)." + (
                 f" Every episode's record: [records.jsonl.gz]({rel}/records.jsonl.gz), from which "
                 f"`python evaluate.py --recompute docs/results/{suite} --out NEW` remakes these tables without "
                 f"simulating ([Records and recomputing](index.md#records-and-recomputing))."
                 if (folder / "records.jsonl.gz").is_file() else ""), "",
             board.read_text().strip(), ""]
    for name, heading in ((f"paired_{suite}.md", "Paired comparisons"),
                          ("robustness_scores.md", "Per-axis robustness scores")):
        if (folder / name).is_file():
            parts += [f"## {heading}", "", (folder / name).read_text().strip(), ""]
    figures = sorted((p for p in folder.rglob("*") if p.suffix in FIGURE_SUFFIXES and "cells" not in p.parts),
                     key=lambda p: (len(p.relative_to(folder).parts), p))  # the suite's own figures first
    if figures:
        parts += ["## Figures", ""]
        for fig in figures:
            path = fig.relative_to(folder).as_posix()
            parts += [f"![{_caption(fig, folder)}]({rel}/{path})", "", f"*{_caption(fig, folder)}*", ""]
    return "\n".join(parts)


def api_page(package: str, root: Path = ROOT) -> str:
    """The markdown of ``api/<package>.md``: the package's docstring, then each of its modules' API.

    A subpackage (a folder with ``__init__.py``, e.g. ``envs/tasks``) follows its parent's modules: its
    docstring, then its modules.
    """
    folder = root / package
    modules = sorted(p.stem for p in folder.glob("*.py") if p.stem != "__init__")
    parts = [f"# `{package}`", "", f"::: {package}", "    options:", "      show_root_heading: false",
             "      members: false", ""]
    for module in modules:
        parts += [f"::: {package}.{module}", ""]
    for sub in sorted(p.parent.name for p in folder.glob("*/__init__.py")):
        parts += [f"::: {package}.{sub}", "    options:", "      members: false", ""]
        for module in sorted(p.stem for p in (folder / sub).glob("*.py") if p.stem != "__init__"):
            parts += [f"::: {package}.{sub}.{module}", ""]
    return "\n".join(parts)


def on_files(files: Files, config: Any) -> Files:
    """Add the generated pages: one per suite of `SUITE_PAGES`, one per package of `API_PACKAGES`."""
    from mkdocs.exceptions import PluginError
    from mkdocs.structure.files import File

    def replace(uri: str, content: str) -> None:
        # docs/ holds a stand-in of each generated page, so that a link to it resolves on a code host too
        stand_in = files.get_file_from_path(uri)
        if stand_in is not None:
            files.remove(stand_in)
        files.append(File.generated(config, uri, content=content))

    for suite in SUITE_PAGES:
        try:
            content = suite_page(suite)
        except FileNotFoundError as err:
            raise PluginError(f"docs hook: {err}") from None
        replace(f"leaderboards/{suite}.md", content)
    for package in API_PACKAGES:
        replace(f"api/{package}.md", api_page(package))
    return files


def on_page_markdown(markdown: str, page: Any, config: Any, files: Files) -> str:
    """Fill the page's ``<!-- table:NAME -->`` blocks from the committed results."""
    if "<!-- table:" not in markdown:
        return markdown
    filled = _update_readme().updated(markdown)
    # the headline table links each suite to its folder (from the README); on the site, to its page
    up = "../" * page.file.src_uri.count("/") if page is not None else ""
    return re.sub(r"\]\(docs/results/([\w-]+)/leaderboard\.md\)", rf"]({up}leaderboards/\1.md)", filled)
