"""Command-line values checked where argparse parses them, by the same rules as the nodes' parameters.

``argument(int, at_least(0))`` is an argparse ``type`` that refuses a value with the reason a check of
``sim_node.params`` gives (``argument --seed: must be >= 0, got -1``), so a flag and the node parameter it feeds
follow one rule. ``OneLineParser`` reports every argparse error as one line naming the option and the value.
"""

from __future__ import annotations

import argparse
import math
from typing import Any, Callable

from sim_node.params import Check

KIND_NAMES = {int: "an integer", float: "a number", str: "a string"}


def argument(kind: Callable[[str], Any], *checks: Check) -> Callable[[str], Any]:
    """An argparse type: ``kind(text)`` (a float must be finite), then each check; ArgumentTypeError with the
    check's reason and the value given."""

    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {KIND_NAMES.get(kind, kind.__name__)}") from None
        if isinstance(value, float) and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
        for check in checks:
            why = check(value)
            if why is not None:  # a reason that names the value already (a path) does not repeat it
                raise argparse.ArgumentTypeError(why if why.startswith(text) else f"{why}, got {text}")
        return value

    parse.__name__ = getattr(kind, "__name__", "value")
    return parse


def int_list(*checks: Check) -> Callable[[str], str]:
    """An argparse type for a comma list of integers, each checked; the text is returned as given."""
    item = argument(int, *checks)

    def parse(text: str) -> str:
        for part in text.split(","):
            item(part.strip())
        return text

    return parse


class OneLineParser(argparse.ArgumentParser):
    """argparse's parser, but an error is one line on stderr (what is wrong, and where the help is), status 2;
    subparsers made by ``add_subparsers`` are of this class too."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")
