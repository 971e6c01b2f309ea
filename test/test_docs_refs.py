"""Every test a document names (`test/FILE.py::NAME`, and `::NAME` for another test of the same file) exists, so a
promise in docs/ never points at a test that was renamed or removed."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _references(text: str):
    current = None
    for ref in re.findall(r"`((?:test/[\w./]+\.py)?::\w+|test/[\w./]+\.py)`", text):
        path, _, name = ref.partition("::")
        if path:
            current = path
        if name:
            yield current, name


def test_every_test_a_document_names_exists():
    missing, seen = [], 0
    for doc in sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]:
        for path, name in _references(doc.read_text()):
            seen += 1
            source = ROOT / path if path else None
            if source is None or not source.is_file() or not re.search(rf"^def {name}\(", source.read_text(), re.M):
                missing.append(f"{doc.name}: {path}::{name}")
    assert seen >= 20 and not missing, missing
