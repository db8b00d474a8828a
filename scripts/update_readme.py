"""Copy the committed leaderboards (docs/results/<suite>/leaderboard.md) into the README's table markers.

Usage: ``python scripts/update_readme.py`` after regenerating the results with the commands the
README shows beside each table; ``--check`` changes nothing and exits 1 if the README's tables
differ from the committed leaderboards (the tests run it).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SUITES = ("paper", "robustness", "heldout")


def updated(text: str, root: Path = ROOT) -> str:
    """``text`` with every ``<!-- table:SUITE -->…<!-- /table:SUITE -->`` block replaced by the leaderboard."""
    for suite in SUITES:
        board = root / "docs" / "results" / suite / "leaderboard.md"
        if not board.is_file():
            continue
        pattern = re.compile(rf"<!-- table:{suite} -->.*?<!-- /table:{suite} -->", re.S)
        block = f"<!-- table:{suite} -->\n{board.read_text().strip()}\n<!-- /table:{suite} -->"
        text = pattern.sub(block.replace("\\", "\\\\"), text)  # the block literally (escape backslashes)
    return text


def main(argv: list[str] | None = None) -> int:
    """Rewrite the README (or, with ``--check``, report whether it is up to date)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="exit 1 if the README's tables are out of date")
    args = parser.parse_args(argv)
    readme = ROOT / "README.md"
    text = readme.read_text()
    new = updated(text)
    if args.check:
        if new != text:
            print("README.md tables differ from docs/results/*/leaderboard.md: run python scripts/update_readme.py")
            return 1
        return 0
    readme.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
