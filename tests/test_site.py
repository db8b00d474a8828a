"""The documentation site: its hook makes the result pages from docs/results, and the built site renders.

The fast tests check the hook (scripts/docs_hooks.py) on small folders they make. The slow test builds
the site strictly (``mkdocs build --strict``), serves it on 127.0.0.1 and opens it in headless Chromium
through the DevTools protocol over a pipe (``--remote-debugging-pipe``: no client library): the front
page, a leaderboard page and a figure must render with no console message, no uncaught exception, no
failed request and no request leaving the local server, and the figure must decode.
"""

from __future__ import annotations

import functools
import importlib.util
import json
import os
import re
import selectors
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
IN_CI = bool(os.environ.get("CI"))
# the flags the machine's notes give for a headless Chromium that reaches nothing outside
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def _need(module: str) -> None:
    """Skip without ``module`` (the docs extra), except in CI, which installs it."""
    if importlib.util.find_spec(module) is None:
        if IN_CI:
            pytest.fail(f"{module} is not installed: CI installs the docs extra (.ci/run)")
        pytest.skip(f"{module} is not installed (pip install -c constraints.txt -e '.[docs]')")


@functools.cache
def _script(name: str) -> ModuleType:
    """``scripts/<name>.py`` as a module (``scripts/`` is not a package)."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _hooks() -> ModuleType:
    return _script("docs_hooks")


# --- the hook ---------------------------------------------------------------------------------------

def test_suite_page_reads_the_results_folder_at_build_time(tmp_path: Path) -> None:
    hooks = _hooks()
    folder = tmp_path / "robustness"
    (folder / "figures" / "robustness" / "pid").mkdir(parents=True)
    (folder / "leaderboard.md").write_text("| # | policy |\n|---|---|\n| 1 | made-up-policy |\n")
    (folder / "paired_robustness.md").write_text("P(made-up-policy better than pid) = 0.7\n")
    (folder / "robustness_scores.md").write_text("mass axis 0.9\n")
    (folder / "robustness_mass_scale.png").write_bytes(b"png")
    (folder / "figures" / "robustness" / "pid" / "fig3_wheel_speeds.png").write_bytes(b"png")
    (folder / "cells").mkdir()
    (folder / "cells" / "x.png").write_bytes(b"not a figure")
    page = hooks.suite_page("robustness", results=tmp_path)
    assert page.startswith("# Robustness")
    assert "| 1 | made-up-policy |" in page
    assert "## Paired comparisons\n\nP(made-up-policy better than pid) = 0.7" in page
    assert "## Per-axis robustness scores\n\nmass axis 0.9" in page
    assert "](../results/robustness/robustness_mass_scale.png)" in page
    assert "![pid: fig3 wheel speeds](../results/robustness/figures/robustness/pid/fig3_wheel_speeds.png)" in page
    assert "cells/" not in page
    assert "--suite robustness --seeds 3" in page  # the command that produced it
    assert "records.jsonl.gz" not in page  # no records file, no link to one
    (folder / "records.jsonl.gz").write_bytes(b"")
    page = hooks.suite_page("robustness", results=tmp_path)
    assert "[records.jsonl.gz](../results/robustness/records.jsonl.gz)" in page and "--recompute" in page
    # what is there now, not a copy: a changed file changes the page
    (folder / "leaderboard.md").write_text("| 1 | another-policy |\n")
    assert "another-policy" in hooks.suite_page("robustness", results=tmp_path)


def test_suite_page_without_its_leaderboard_fails_the_build(tmp_path: Path) -> None:
    (tmp_path / "heldout").mkdir()
    with pytest.raises(FileNotFoundError, match=r"heldout/leaderboard\.md is missing"):
        _hooks().suite_page("heldout", results=tmp_path)


def test_page_tables_are_filled_from_the_committed_results() -> None:
    page = "before\n<!-- table:interface_ablation -->\n<!-- /table:interface_ablation -->\nafter\n"
    filled = _hooks().on_page_markdown(page, page=None, config=None, files=None)
    table = (ROOT / "docs" / "results" / "interface_ablation.md").read_text().strip()
    assert filled == f"before\n<!-- table:interface_ablation -->\n{table}\n<!-- /table:interface_ablation -->\nafter\n"
    assert _hooks().on_page_markdown("no table here", page=None, config=None, files=None) == "no table here"


def _update_readme() -> ModuleType:
    return _script("update_readme")


def test_headline_table_takes_the_best_ranked_policy_of_each_kind(tmp_path: Path) -> None:
    folder = tmp_path / "docs" / "results" / "paper"
    folder.mkdir(parents=True)
    rows = [("paper (episode set 2)", 1, "ppo", "RL + nominal model", "1.0", "0.0001"),  # another table's
            ("paper", 3, "pid", "classical", "1.0", "0.0103"),
            ("paper", 1, "oracle", "oracle (ground truth)", "1.0", "0.000251"),
            ("paper", 2, "dob", "classical", "1.0", "0.0040"),
            ("paper", 4, "neurorobust-nolearn", "neuro-robust (ablation: γ = 0)", "1.0", "0.0073"),
            ("paper", 5, "neurorobust", "neuro-robust", "0.995", "0.0050"),
            ("paper", 6, "pid+ppo", "RL (residual) + nominal model", "1.0", "0.0105")]
    lines = ["suite,task,rank,policy,kind,success_rate,iqm"]
    lines += [f'{s},wheel_speed,{r},{p},"{k}",{sr},{iqm}' for s, r, p, k, sr, iqm in rows]
    (folder / "leaderboard.csv").write_text("\n".join(lines) + "\n")
    table = _update_readme().headline_table(tmp_path)
    row = next(line for line in table.splitlines() if line.startswith("| [paper]"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells == ["[paper](docs/results/paper/leaderboard.md) (tracking RMSE [rad/s])", "`oracle*` 100 % · 2.51e-04",
                     "`dob` 100 % · 0.0040", "`neurorobust` 99.5 % · 0.0050", "`pid+ppo` 100 % · 0.0105"]
    assert "| [robustness]" not in table  # a suite without results has no row
    # the README's block is this table
    block = "<!-- table:headline -->\nold\n<!-- /table:headline -->"
    expected = f"<!-- table:headline -->\n{table}\n<!-- /table:headline -->"
    assert _update_readme().updated(block, root=tmp_path) == expected


def test_headline_links_become_page_links_on_the_site() -> None:
    class _Page:
        class file:  # mkdocs' Page.file, with the one attribute the hook reads
            src_uri = "index.md"

    page = "<!-- table:headline -->\n<!-- /table:headline -->\n"
    filled = _hooks().on_page_markdown(page, page=_Page(), config=None, files=None)
    assert "](leaderboards/paper.md)" in filled and "docs/results/paper/leaderboard.md" not in filled


def test_api_pages_list_every_module_found_now(tmp_path: Path) -> None:
    (tmp_path / "pkg").mkdir()
    for name in ("__init__", "b_module", "a_module"):
        (tmp_path / "pkg" / f"{name}.py").write_text('"""Doc."""\n')
    page = _hooks().api_page("pkg", root=tmp_path)
    assert page.splitlines()[0] == "# `pkg`"
    assert [line for line in page.splitlines() if line.startswith(":::")] == [
        "::: pkg", "::: pkg.a_module", "::: pkg.b_module"]


def test_every_suite_page_is_in_the_navigation() -> None:
    nav = (ROOT / "mkdocs.yml").read_text()
    for suite in _hooks().SUITE_PAGES:
        assert f"leaderboards/{suite}.md" in nav
    for package in _hooks().API_PACKAGES:
        assert f"api/{package}.md" in nav


def test_display_math_becomes_mathml_outside_code_and_keeps_its_row_breaks() -> None:
    math = _script("docs_math")
    page = ("Text.\n\n$$\n\\begin{pmatrix} a & b \\\\ c & d \\end{pmatrix}\n$$\n\n"
            "* item\n\n  $$\n  x_1 = \\frac{1}{2}\n  $$\n\n```\n$$\nnot math\n$$\n```\n")
    markdown, blocks = math.take_math(page, "p")
    assert len(blocks) == 2 and "$$\nnot math\n$$" in markdown and markdown.count("$$") == 2
    assert all(b.startswith("<math") and 'display="block"' in b for b in blocks)
    assert blocks[0].count("<mtr>") == 2  # the \\ row break survived: two rows
    html = math.put_math(markdown, "p", blocks)
    assert "LFMATH" not in html and html.count("<math") == 2


def test_math_that_does_not_convert_names_its_block() -> None:
    math = _script("docs_math")
    with pytest.raises(ValueError, match="frac"):
        math.take_math("$$\n\\frac{1}{\n$$\n", "p")


def test_links_to_a_suites_raw_tables_become_its_page_and_broken_ones_are_named() -> None:
    links = _script("docs_links")
    md = ("[board](results/paper/leaderboard.md#top) [csv](results/paper/leaderboard.csv) "
          "[pairs](results/heldout/paired_heldout.md) `[code](results/paper/leaderboard.md)`")
    out = links.rewrite(md, "reinforcement-learning.md", {"paper", "heldout"})
    assert "[board](leaderboards/paper.md#top)" in out and "[pairs](leaderboards/heldout.md)" in out
    assert "[csv](results/paper/leaderboard.csv)" in out and "`[code](results/paper/leaderboard.md)`" in out
    assert links.rewrite("[x](../results/paper/leaderboard.md)", "leaderboards/index.md", {"paper"}) == \
        "[x](paper.md)"
    served = {"index.md", "results/paper/leaderboard.csv"}
    bad = links.broken("[a](index.md) [b](nope.md) [c](results/paper/leaderboard.md) [d](https://x.org/y.md)",
                       "page.md", served, {"results/paper/leaderboard.md"})
    assert bad == ["nope.md (no such file under docs/)", "results/paper/leaderboard.md (not served by the site: "
                   "excluded_docs)"]


# --- the built site in headless Chromium ------------------------------------------------------------

class _Handler(SimpleHTTPRequestHandler):
    """Serves the built site and records (path, status) of every request."""

    log: list[tuple[str, int]] = []

    def log_request(self, code: int | str = "-", size: int | str = "-") -> None:
        self.log.append((self.path, int(code)))

    def log_message(self, format: str, *args: Any) -> None:  # the test reads the log, not stderr
        pass


class _DevTools:
    """The Chrome DevTools protocol over ``--remote-debugging-pipe`` (fd 3 in, fd 4 out, NUL-separated JSON)."""

    def __init__(self, exe: str, user_data_dir: str) -> None:
        cmd_r, self._cmd_w = os.pipe()
        self._out_r, out_w = os.pipe()
        self.proc = subprocess.Popen(
            ["bash", "-c", f'exec "$0" "$@" 3<&{cmd_r} 4>&{out_w}', exe, *CHROMIUM_FLAGS,
             f"--user-data-dir={user_data_dir}", "--remote-debugging-pipe", "--window-size=1280,900"],
            pass_fds=(cmd_r, out_w), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL)
        os.close(cmd_r)
        os.close(out_w)
        self._buf = b""
        self._next_id = 0
        self.events: list[dict] = []
        self._sel = selectors.DefaultSelector()
        self._sel.register(self._out_r, selectors.EVENT_READ)

    def _read(self, deadline: float) -> dict:
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0 or not self._sel.select(left):
                raise TimeoutError("Chromium did not answer in time")
            chunk = os.read(self._out_r, 1 << 16)
            if not chunk:
                raise RuntimeError(f"Chromium closed its pipe (exit {self.proc.poll()})")
            self._buf += chunk
        msg, self._buf = self._buf.split(b"\0", 1)
        return json.loads(msg)

    def send(self, method: str, params: dict | None = None, session: str | None = None,
             timeout: float = 30.0) -> dict:
        self._next_id += 1
        msg: dict[str, Any] = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._cmd_w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            reply = self._read(deadline)
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply["result"]
            self.events.append(reply)

    def wait_for(self, method: str, session: str, timeout: float = 30.0) -> dict:
        deadline = time.monotonic() + timeout
        for i, ev in enumerate(self.events):
            if ev.get("method") == method and ev.get("sessionId") == session:
                return self.events.pop(i)
        while True:
            ev = self._read(deadline)
            if ev.get("method") == method and ev.get("sessionId") == session:
                return ev
            self.events.append(ev)

    def close(self) -> None:
        try:
            self.send("Browser.close", timeout=5)
        except (RuntimeError, TimeoutError, OSError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self._cmd_w)
        os.close(self._out_r)


def _open(tools: _DevTools, url: str) -> tuple[str, list[dict]]:
    """Load ``url`` in a new tab until its load event and a quiet moment; returns the session and its events."""
    target = tools.send("Target.createTarget", {"url": "about:blank"})["targetId"]
    session = tools.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
    for domain in ("Page", "Runtime", "Log", "Network"):
        tools.send(f"{domain}.enable", session=session)
    tools.send("Page.navigate", {"url": url}, session=session)
    tools.wait_for("Page.loadEventFired", session)
    tools.send("Runtime.evaluate", {"expression": "new Promise(r => setTimeout(r, 500))", "awaitPromise": True},
               session=session)  # the theme's scripts run after load
    events = [e for e in tools.events if e.get("sessionId") == session]
    tools.events = [e for e in tools.events if e.get("sessionId") != session]
    return session, events


def _problems(events: list[dict], base: str) -> list[str]:
    """Console messages, uncaught exceptions, log entries, failed requests and requests leaving ``base``."""
    out = []
    for e in events:
        m, p = e.get("method"), e.get("params", {})
        if m == "Runtime.consoleAPICalled":
            out.append(f"console.{p['type']}: {[a.get('value', a.get('description')) for a in p['args']]}")
        elif m == "Runtime.exceptionThrown":
            out.append(f"exception: {p['exceptionDetails'].get('exception', {}).get('description')}")
        elif m == "Log.entryAdded" and p["entry"]["level"] in ("error", "warning"):
            out.append(f"log {p['entry']['level']}: {p['entry']['text']} {p['entry'].get('url', '')}")
        elif m == "Network.loadingFailed":
            out.append(f"request failed: {p.get('errorText')}")
        elif m == "Network.responseReceived" and p["response"]["status"] >= 400:
            out.append(f"HTTP {p['response']['status']}: {p['response']['url']}")
        elif m == "Network.requestWillBeSent":
            url = p["request"]["url"]
            if not url.startswith((base, "data:", "blob:")):
                out.append(f"request outside the site: {url}")
    return out


def _evaluate(tools: _DevTools, session: str, expression: str) -> Any:
    result = tools.send("Runtime.evaluate", {"expression": expression, "returnByValue": True,
                                             "awaitPromise": True}, session=session)
    assert "exceptionDetails" not in result, result
    return result["result"].get("value")


@pytest.mark.slow
def test_built_site_renders_in_headless_chromium(tmp_path: Path) -> None:
    _need("mkdocs")
    _need("material")
    _need("mkdocstrings_handlers")
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        if IN_CI:
            pytest.fail("chromium is not installed: .ci/run installs it (apt-get install -y chromium)")
        pytest.skip("chromium is not installed (apt-get install -y chromium)")
    site = tmp_path / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    build = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
                           cwd=ROOT, capture_output=True, text=True, env=env, timeout=300)
    assert build.returncode == 0, build.stdout + build.stderr
    assert "WARNING" not in build.stderr, build.stderr

    handler = functools.partial(_Handler, directory=str(site))
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    base = f"http://127.0.0.1:{server.server_address[1]}/"
    tools = _DevTools(exe, tempfile.mkdtemp(dir=tmp_path, prefix="chromium-profile-"))
    try:
        session, events = _open(tools, base + "index.html")
        assert _problems(events, base) == []
        assert _evaluate(tools, session, "document.querySelector('h1').textContent").startswith(
            "Leader–follower robust-control benchmark")
        # the headline table, made from the committed leaderboards
        headline = _evaluate(tools, session, "document.querySelector('article table').innerText")
        assert "paper" in headline and "%" in headline

        session, events = _open(tools, base + "leaderboards/paper.html")
        assert _problems(events, base) == []
        rows = _evaluate(tools, session, "[...document.querySelectorAll('article table tr')].length")
        assert rows > 10  # the policies of the committed leaderboard, not an empty page
        first = (ROOT / "docs/results/paper/leaderboard.md").read_text().split("\n| 1 | ", 1)[1].split(" |")[0]
        first = first.strip("`")  # the name is code in the Markdown; the page shows it without the backticks
        assert first in _evaluate(tools, session, "document.querySelector('article table').innerText")
        images = _evaluate(tools, session, "Promise.all([...document.querySelectorAll('article img')].map("
                                           "i => i.decode().then(() => [i.getAttribute('src'), i.naturalWidth],"
                                           " () => [i.getAttribute('src'), 0])))")
        assert images, "the leaderboard page shows no figure"
        assert all(width > 0 for _, width in images), images  # every figure decodes
        assert any(src.endswith("leaderboard_paper.png") for src, _ in images)

        # the model page: every formula typeset (MathML in the site's own math font), no TeX source shown
        session, events = _open(tools, base + "model.html")
        assert _problems(events, base) == []
        text = _evaluate(tools, session, "document.querySelector('article').innerText")
        assert "$$" not in text and "\\begin{" not in text and "\\frac" not in text
        blocks = (ROOT / "docs/model.md").read_text().count("$$") // 2
        heights = _evaluate(tools, session, "[...document.querySelectorAll('article math[display=block]')].map("
                                            "m => m.getBoundingClientRect().height)")
        assert len(heights) == blocks and all(h > 10 for h in heights), heights
        assert _evaluate(tools, session, "document.fonts.ready.then(() => document.fonts.check('16px \"LF Math\"'))")
        # a 2x2 matrix between stretched brackets is as tall as two rows of text
        assert max(heights) > 40, heights

        # the API pages: cross-references are links, no reST role is left as text
        for package in _hooks().API_PACKAGES:
            session, events = _open(tools, base + f"api/{package}.html")
            text = _evaluate(tools, session, "document.querySelector('article').innerText")
            roles = re.findall(r":(?:class|func|mod|meth|attr|data|exc|obj):`", text)
            assert roles == [], (package, len(roles))
            links = _evaluate(tools, session, "document.querySelectorAll('article a.autorefs-internal').length")
            assert links > 0, package
    finally:
        tools.close()
        server.shutdown()
        server.server_close()
    served = dict(_Handler.log)
    assert served.get("/results/paper/leaderboard_paper.png") == 200, _Handler.log
