"""Learning curves: one row per episode, kept in memory and (optionally) written to a CSV file as it goes."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Sequence


class CurveLog:
    """``with CurveLog(path, fields) as log: log.write(row)``: each row is kept in ``log.rows`` and, with a
    path, written and flushed at once (a long run can be watched); the file is closed on leaving."""

    def __init__(self, path: Path | None, fields: Sequence[str], rows: Sequence[dict] = ()):
        """``rows``: the rows of an earlier part of the run (a resumed one): written first, then the new ones."""
        self.path = path
        self.fields = tuple(fields)
        self.rows: list[dict] = list(rows)
        self._fh = None
        self._writer = None

    def __enter__(self) -> "CurveLog":
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "w", newline="")
            self._writer = csv.DictWriter(self._fh, fieldnames=self.fields)
            self._writer.writeheader()
            self._writer.writerows(self.rows)
        return self

    def write(self, row: dict) -> None:
        self.rows.append(row)
        if self._writer is not None:
            self._writer.writerow(row)
            self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = self._writer = None

    def __exit__(self, *exc) -> None:
        self.close()
