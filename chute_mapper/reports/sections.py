"""Generated sections inside a generated document: one command writes the document, others write a section of
it between two markers. Writing a section replaces only that section; rebuilding the document keeps them."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence


def write_section(doc: Path, start: str, end: str, section: str, title: str) -> None:
    """Replace the text from ``start`` to ``end`` in ``doc`` with ``section`` (which holds both markers), or append
    it; a missing ``doc`` starts with the line ``title``."""
    text = doc.read_text() if doc.is_file() else title + "\n"
    if start in text and end in text:
        text = text[: text.index(start)] + section + text[text.index(end) + len(end):]
    else:
        text = text.rstrip("\n") + "\n\n" + section + "\n"
    doc.write_text(text)


def keep_sections(path: Path, text: str, sections: Sequence[tuple[str, str]]) -> str:
    """``text`` with the ``sections`` of the document now at ``path`` appended, where ``text`` lacks them."""
    old = path.read_text() if path.is_file() else ""
    for start, end in sections:
        if start in old and end in old and start not in text:
            text = text.rstrip("\n") + "\n\n" + old[old.index(start): old.index(end) + len(end)] + "\n"
    return text
