"""Functions and methods longer than a limit, measured with Python's ``ast`` (issue 8: none over 80 lines).

    .venv/bin/python tools/function_lengths.py [--limit 80] [--show N] [ROOT]

A function's length is its lines from ``def`` to its last line (docstring and nested functions included,
decorators not). Every ``.py`` file under ROOT (default: the repository) is measured except those in
``test/``, ``.venv``, ``build`` and hidden folders. It prints each function longer than ``--show`` lines
(default: the limit), longest first, and exits 1 if any is longer than ``--limit``.
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path
from typing import NamedTuple

ROOT = Path(__file__).resolve().parents[1]
SKIP_DIRS = {"test", ".venv", "build", "__pycache__"}


class FunctionLength(NamedTuple):
    lines: int
    path: str  # relative to the root
    lineno: int
    name: str  # qualified: Class.method, outer.inner

    def __str__(self) -> str:
        return f"{self.lines:4d}  {self.path}:{self.lineno}  {self.name}"


def python_files(root: Path) -> list[Path]:
    """Every .py file under ``root`` outside the skipped folders, hidden folders and *.egg-info."""

    def skipped(part: str) -> bool:
        return part in SKIP_DIRS or part.startswith(".") or part.endswith(".egg-info")

    return sorted(p for p in root.rglob("*.py") if not any(skipped(part) for part in p.relative_to(root).parts[:-1]))


def functions(tree: ast.AST, prefix: str = ""):
    """(qualified name, node) of every function and method in ``tree``, nested ones included."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield prefix + node.name, node
            yield from functions(node, f"{prefix}{node.name}.")
        elif isinstance(node, ast.ClassDef):
            yield from functions(node, f"{prefix}{node.name}.")
        else:
            yield from functions(node, prefix)


def measure(root: Path = ROOT) -> list[FunctionLength]:
    """Every function under ``root``, longest first."""
    out = []
    for path in python_files(root):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        rel = path.relative_to(root).as_posix()
        for name, node in functions(tree):
            out.append(FunctionLength(node.end_lineno - node.lineno + 1, rel, node.lineno, name))
    return sorted(out, key=lambda f: (-f.lines, f.path, f.lineno))


def longer_than(limit: int, root: Path = ROOT) -> list[FunctionLength]:
    return [f for f in measure(root) if f.lines > limit]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("root", nargs="?", type=Path, default=ROOT)
    p.add_argument("--limit", type=int, default=80, help="exit 1 if any function is longer than this (default 80)")
    p.add_argument("--show", type=int, default=None, help="print every function longer than this (default: the limit)")
    args = p.parse_args(argv)
    root = args.root.resolve()
    measured = measure(root)
    show = args.limit if args.show is None else args.show
    for f in measured:
        if f.lines > show:
            print(f)
    over = [f for f in measured if f.lines > args.limit]
    print(f"{len(over)} function(s) longer than {args.limit} lines under {root}", file=sys.stderr)
    return 1 if over else 0


if __name__ == "__main__":
    sys.exit(main())
