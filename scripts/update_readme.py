"""Copy the committed leaderboards (docs/results/<suite>/leaderboard.md) into the README's table markers.

Usage: ``python scripts/update_readme.py`` after regenerating the results with the commands the
README shows beside each table.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    """Replace every ``<!-- table:SUITE -->…<!-- /table:SUITE -->`` block."""
    readme = ROOT / "README.md"
    text = readme.read_text()
    for suite in ("paper", "robustness", "heldout"):
        board = ROOT / "docs" / "results" / suite / "leaderboard.md"
        if not board.is_file():
            continue
        pattern = re.compile(rf"<!-- table:{suite} -->.*?<!-- /table:{suite} -->", re.S)
        block = f"<!-- table:{suite} -->\n{board.read_text().strip()}\n<!-- /table:{suite} -->"
        text = pattern.sub(block.replace("\\", "\\\\"), text)  # the block literally (escape backslashes)
    readme.write_text(text)


if __name__ == "__main__":
    main()
