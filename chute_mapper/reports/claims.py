"""How the results report decides a claim: the yes/no table, and paired seed differences against their spread."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def claims_table(checks: list[tuple[str, bool, str]]) -> list[str]:
    """The 'what the paper claims' table: one (claim, holds, numbers) row per check."""
    L = ["### What the paper claims, measured here", "", "| claim | holds here | numbers |", "|---|---|---|"]
    for text, ok, nums in checks:
        L.append(f"| {text} | {'yes' if ok else '**no**'} | {nums} |")
    L.append("")
    return L


def paired(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Mean of a - b over seeds and its standard error (nan with one seed)."""
    d = np.asarray(a, float) - np.asarray(b, float)
    return float(d.mean()), float(d.std(ddof=1) / np.sqrt(d.size)) if d.size > 1 else float("nan")


def resolved(mean: float, se: float) -> str:
    """A paired difference counts only beyond two standard errors; with one seed it is not tested."""
    if not np.isfinite(se):
        return "one seed: not tested"
    if abs(mean) > 2 * se:
        return "resolved (beyond 2 standard errors)"
    return "not resolved (within 2 standard errors: seed noise)"


def versus(a: Sequence[float], b: Sequence[float]) -> str:
    """'a% vs b%' (seed means) with the paired difference a - b over training seeds, its standard error and
    whether it is resolved. A sequence of one value is a policy that does not train (a rule): the same every seed."""
    x, y = np.asarray(a, float), np.asarray(b, float)
    n = max(x.size, y.size)
    x, y = (np.full(n, v[0]) if v.size == 1 else v for v in (x, y))
    mu, se = paired(x, y)
    if not np.isfinite(se):
        return f"{x.mean():.2f}% vs {y.mean():.2f}% (one seed)"
    verdict = "resolved" if abs(mu) > 2 * se else "not resolved"
    return f"{x.mean():.2f}% vs {y.mean():.2f}% ({mu:+.2f} ± {se:.2f} over {n} seeds, {verdict})"
