"""The repository stands on its own: its model document resolves every citation, nothing points outside it,
and every benchmark result names the machine it came from.  Pure text, no simulation.

The files checked are the checkout's (``git ls-files``: tracked, plus untracked ones git does not ignore,
so a new file is checked before it is committed); the tests skip where the tree is not a git checkout.
"""

import importlib.util
import json
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "docs" / "model.md"
THIS = Path(__file__).resolve().relative_to(ROOT).as_posix()

#: A citation of the model document, ``docs/model.md §N`` (also the old ``MODEL.md §N``); N may be ``4`` or ``4.1``.
CITATION = re.compile(r"model\.md\W{0,3}§\s?(\d+(?:\.\d+)*)", re.IGNORECASE)
#: A section heading of the model document: ``## §N title``.
HEADING = re.compile(r"^#{1,6}\s+§(\d+(?:\.\d+)*)\b", re.MULTILINE)
#: What points outside the repository: the workspace's shared folder.
OUTSIDE = re.compile(r"\.\./shared|shared/MODEL")
#: The model document under the name it had outside the repository (case-sensitive: docs/model.md is fine).
OLD_NAME = re.compile(r"MODEL\.md")


def _text_files() -> list[tuple[str, str]]:
    """(path, text) of every checked-out text file (binary and unreadable files skipped)."""
    try:
        listed = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"], cwd=ROOT,
                                capture_output=True, check=True, timeout=30).stdout.decode().split("\0")
    except (OSError, subprocess.SubprocessError):
        pytest.skip("not a git checkout")
    out = []
    for rel in sorted(set(filter(None, listed))):
        path = ROOT / rel
        if rel == THIS or not path.is_file() or path.stat().st_size > 5_000_000:
            continue
        data = path.read_bytes()
        if b"\0" in data[:8192]:
            continue
        try:
            out.append((rel, data.decode("utf-8")))
        except UnicodeDecodeError:
            continue
    return out


def _hits(pattern: re.Pattern[str], files: list[tuple[str, str]]) -> list[tuple[str, int, re.Match[str]]]:
    found = []
    for rel, text in files:
        for match in pattern.finditer(text):
            found.append((rel, text.count("\n", 0, match.start()) + 1, match))
    return found


@pytest.fixture(scope="module")
def files() -> list[tuple[str, str]]:
    return _text_files()


def test_the_model_document_has_numbered_sections():
    assert MODEL.is_file(), "docs/model.md, the project's model document, is missing"
    sections = HEADING.findall(MODEL.read_text())
    assert sections[:9] == [str(n) for n in range(1, 10)], sections
    assert len(sections) == len(set(sections)), f"a section number is used twice: {sections}"


def test_every_model_citation_resolves_to_a_section(files):
    sections = set(HEADING.findall(MODEL.read_text()))
    citations = _hits(CITATION, files)
    assert len(citations) > 20  # the code cites the model document throughout; a broken pattern finds none
    dangling = [f"{rel}:{line}: '{m.group(0)}' (no heading '§{m.group(1)}' in docs/model.md)"
                for rel, line, m in citations if m.group(1) not in sections]
    assert not dangling, "\n".join(dangling)


def test_the_model_documents_own_cross_references_resolve():
    text = MODEL.read_text()
    sections = set(HEADING.findall(text))
    refs = {m.group(1) for m in re.finditer(r"§(\d+(?:\.\d+)*)", text)}
    assert refs <= sections, f"docs/model.md refers to §{sorted(refs - sections)}, which it does not have"


def test_nothing_refers_outside_the_repository(files):
    outside = [f"{rel}:{line}: '{m.group(0)}'" for rel, line, m in _hits(OUTSIDE, files)]
    assert not outside, "these refer to a folder outside the repository:\n" + "\n".join(outside)
    old = [f"{rel}:{line}" for rel, line, _ in _hits(OLD_NAME, files)]
    assert not old, ("these cite MODEL.md, a file the repository does not have (cite docs/model.md §N):\n"
                     + "\n".join(old))


def _load_machine():
    spec = importlib.util.spec_from_file_location("bench_machine", ROOT / "benchmarks" / "machine.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_benchmark_machine_description_names_the_machine(tmp_path):
    machine = _load_machine()
    here = machine.describe_machine()
    assert tuple(here) == machine.MACHINE_KEYS
    assert isinstance(here["cpus"], int) and here["cpus"] >= 1 and here["python"].count(".") == 2
    assert machine.cpu_model("processor\t: 0\nmodel name\t: Example CPU @ 2.00GHz\n") == "Example CPU @ 2.00GHz"
    assert machine.memory_gib("MemTotal:       24576000 kB\nMemFree: 1 kB\n") == 23.4
    assert machine.memory_gib("") == "unknown"
    record = machine.write_results(tmp_path / "r.json", {"ratio": 1.5, "date": "old"})
    written = json.loads((tmp_path / "r.json").read_text())
    assert written == record and written["ratio"] == 1.5 and written["machine"] == here
    assert {"command", "commit", "date"} <= set(written) and written["date"] != "old"


@pytest.mark.parametrize("path", sorted((ROOT / "benchmarks" / "results").glob("*.json")), ids=lambda p: p.name)
def test_every_benchmark_result_says_where_its_numbers_came_from(path):
    machine = _load_machine()
    record = json.loads(path.read_text())
    assert isinstance(record.get("machine"), dict), f"{path.name}: no 'machine' description"
    assert tuple(record["machine"]) == machine.MACHINE_KEYS, f"{path.name}: machine keys {list(record['machine'])}"
    for key in ("command", "commit", "date"):
        assert record.get(key), f"{path.name}: no {key!r}"
    unknown = [k for k, v in record["machine"].items() if v == "not recorded at the time"]
    if unknown:  # a result from before machine.py says so instead of guessing
        assert record.get("machine_note", "").startswith("machine not recorded at the time"), path.name


def test_every_relative_link_in_docs_resolves_to_a_file_in_the_repository():
    """The pages read on a code host too: a link to a page that exists only in the built site is broken there."""
    import re

    link = re.compile(r"\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
    code = re.compile(r"^[ \t]*(```|~~~).*?^[ \t]*\1[ \t]*$|`[^`\n]*`", re.MULTILINE | re.DOTALL)
    broken = []
    for page in sorted((ROOT / "docs").rglob("*.md")):
        for url in link.findall(code.sub("", page.read_text(encoding="utf-8"))):
            if re.match(r"[A-Za-z][A-Za-z0-9+.-]*:", url) or url.startswith("#"):
                continue
            path = url.split("#")[0].split("?")[0]
            if path and not (page.parent / path).exists():
                broken.append(f"{page.relative_to(ROOT)} -> {url}")
    assert broken == []


def test_docstrings_cross_reference_in_the_sites_syntax_not_rest_roles():
    """One convention the API pages render: ``[`name`][]`` (scoped) or ``[`shown`][full.path]``, not ``:func:`...```."""
    import re

    role = re.compile(r":(?:py:)?(?:class|func|mod|meth|attr|data|exc|obj|const):`")
    folders = ("common", "envs", "controllers", "evaluation", "agents", "policies", "harness", "scripts",
               "experiments", "benchmarks", "examples")
    found = [f"{path.relative_to(ROOT)}:{n}" for folder in folders
             for path in sorted((ROOT / folder).rglob("*.py"))
             for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1) if role.search(line)]
    assert found == []
