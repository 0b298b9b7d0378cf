"""The Python blocks of a page of docs/, to run as the page writes them (``tests/*/test_extending.py``)."""

from __future__ import annotations

import re
from pathlib import Path

DOCS = Path(__file__).resolve().parents[2] / "docs"
_BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def python_blocks(page: str, section: str) -> list[str]:
    """The ```python blocks under the heading ``section`` (up to the next heading of its level or above)."""
    text = (DOCS / page).read_text(encoding="utf-8")
    start = text.index(f"\n{section}\n")
    level = section.split()[0]
    rest = text[start + len(section) + 2:]
    end = re.search(rf"^#{{1,{len(level)}}} ", rest, re.M)
    return _BLOCK.findall(rest[: end.start()] if end else rest)


def run_block(code: str) -> dict:
    """A block's names, the block run in a namespace of its own."""
    namespace: dict = {"__name__": "docs_block"}
    exec(compile(code, "<docs block>", "exec"), namespace)
    return namespace
