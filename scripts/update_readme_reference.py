"""Rewrite the README's generated configuration reference from the schemas (io.config)."""

from __future__ import annotations

import re
from pathlib import Path

from rheosim.io.config import reference_markdown

README = Path(__file__).resolve().parents[1] / "README.md"


def main() -> None:
    text = README.read_text(encoding="utf-8")
    m = re.search(r"^## Configuration reference\s*$", text, flags=re.M)
    start = text.index("-->\n", m.end()) + 4
    end = text.index("<!-- end of generated reference -->", start)
    README.write_text(text[:start] + reference_markdown() + text[end:], encoding="utf-8")


if __name__ == "__main__":
    main()
