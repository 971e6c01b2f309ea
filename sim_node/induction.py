"""Induction generating distributions (Section 3.2) and how a day's packages are drawn from them.

A distribution gives, for every (step, destination) cell, the probability that a package falls in it.
Two volume modes:

* ``per_step`` (App. C): every step has exactly ``volume`` packages; ``p[t]`` sums to 1 for each step.
* ``per_day`` (Section 3.2): the day has ``volume`` packages; ``p`` sums to 1 over all cells.

Sampling uses common random numbers: a day's randomness is one sorted vector of uniforms (``DayNoise``),
and the packages of group ``g`` in step ``t`` are the uniforms that fall between that group's cumulative
cell edges. Each group's day is an exact multinomial sample, every group sees the same noise, and one
``searchsorted`` call gives a step's arrivals for any set of groups at once (the batched step).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np

VolumeMode = Literal["per_step", "per_day"]


def normal_destination_probabilities(mu: float, sigma: float, n_destinations: int) -> np.ndarray:
    """Eq. (14): P(package -> i) = [Phi((i-mu)/s) - Phi((i-1-mu)/s)] / [Phi((N-mu)/s) - Phi(-mu/s)], i=1..N."""
    if sigma <= 0:
        raise ValueError(f"sigma must be > 0, got {sigma}")
    if n_destinations < 1:
        raise ValueError(f"n_destinations must be >= 1, got {n_destinations}")
    z = (np.arange(n_destinations + 1, dtype=np.float64) - mu) / sigma
    cdf = np.array([_std_normal_cdf(v) for v in z])
    return np.diff(cdf) / (cdf[-1] - cdf[0])


def _std_normal_cdf(z: float) -> float:
    return 0.5 * math.erfc(-z / math.sqrt(2.0))


@dataclass(frozen=True)
class InductionDistribution:
    """One induction generating distribution: a multinomial over (step, destination) cells."""

    name: str
    probs: np.ndarray  # (T, D) float64
    volume: int
    mode: VolumeMode

    def __post_init__(self) -> None:
        p = np.asarray(self.probs, dtype=np.float64)
        if p.ndim != 2:
            raise ValueError(f"distribution '{self.name}': probs must be (steps, destinations), got shape {p.shape}")
        if not np.all(np.isfinite(p)) or np.any(p < 0):
            raise ValueError(f"distribution '{self.name}': probs must be finite and >= 0")
        if self.mode == "per_step":
            sums = p.sum(axis=1)
            if not np.allclose(sums, 1.0, atol=1e-9):
                bad = int(np.argmax(np.abs(sums - 1.0)))
                raise ValueError(f"distribution '{self.name}': step {bad} probabilities sum to {sums[bad]}, not 1")
        elif self.mode == "per_day":
            if not math.isclose(p.sum(), 1.0, abs_tol=1e-9):
                raise ValueError(f"distribution '{self.name}': probabilities sum to {p.sum()}, not 1")
        else:
            raise ValueError(f"distribution '{self.name}': unknown volume mode {self.mode!r}")
        object.__setattr__(self, "probs", p)

    @property
    def n_steps(self) -> int:
        return self.probs.shape[0]

    @property
    def n_destinations(self) -> int:
        return self.probs.shape[1]

    def expected_counts(self) -> np.ndarray:
        """Expected packages per (step, destination)."""
        return self.probs * self.volume

    def destination_shares(self) -> np.ndarray:
        """Share of the day's volume that goes to each destination."""
        counts = self.expected_counts().sum(axis=0)
        return counts / counts.sum()

    def edges(self) -> np.ndarray:
        """(T, D+1) cumulative cell edges on the noise axis (see module docstring)."""
        T, D = self.probs.shape
        out = np.empty((T, D + 1), dtype=np.float64)
        if self.mode == "per_step":
            cum = np.cumsum(self.probs, axis=1)
            out[:, 0] = 0.0
            out[:, 1:] = cum
            out[:, -1] = 1.0
            out += np.arange(T, dtype=np.float64)[:, None]
        else:
            cum = np.concatenate([[0.0], np.cumsum(self.probs.ravel())])
            cum[-1] = 1.0
            starts = np.arange(T) * D
            out[:] = cum[starts[:, None] + np.arange(D + 1)[None, :]]
        return out

    def sample_day(self, rng: np.random.Generator) -> np.ndarray:
        """One day's counts (T, D), drawn with fresh noise."""
        noise = DayNoise.draw(rng, self.mode, self.volume, self.n_steps)
        edges = self.edges()
        return np.diff(np.searchsorted(noise.uniforms, edges.ravel()).reshape(edges.shape), axis=1)


@dataclass(frozen=True)
class DayNoise:
    """A day's randomness: sorted uniforms on the noise axis ([t, t+1) per step, or [0, 1) for the day)."""

    uniforms: np.ndarray
    mode: VolumeMode

    @staticmethod
    def draw(rng: np.random.Generator, mode: VolumeMode, volume: int, n_steps: int) -> "DayNoise":
        if mode == "per_step":
            u = _sorted_uniforms(rng, (n_steps, volume))
            u = (u + np.arange(n_steps, dtype=np.float64)[:, None]).ravel()
        else:
            u = _sorted_uniforms(rng, (1, volume)).ravel()
        u.setflags(write=False)
        return DayNoise(uniforms=u, mode=mode)


def _sorted_uniforms(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    """Rows of sorted U(0,1) order statistics via normalised exponential spacings (no sort needed)."""
    rows, n = shape
    e = rng.standard_exponential((rows, n + 1))
    s = np.cumsum(e, axis=1)
    return s[:, :-1] / s[:, -1:]


def arrivals(noise: DayNoise, step_edges: np.ndarray) -> np.ndarray:
    """Packages per destination for the given edges: (..., D+1) edges -> (..., D) int64 counts."""
    u = noise.uniforms
    # search only the slice of the day that the edges span: it fits in cache, which is most of the cost
    lo = int(np.searchsorted(u, step_edges.min()))
    hi = int(np.searchsorted(u, step_edges.max(), side="right"))
    idx = np.searchsorted(u[lo:hi], step_edges.ravel()).reshape(step_edges.shape)
    return np.diff(idx, axis=-1)


class GroupSet:
    """The ambiguity set's basis: m induction distributions on one floor (groups are 0-based inside)."""

    def __init__(self, distributions: Sequence[InductionDistribution], labels: Sequence[str] | None = None):
        if len(distributions) == 0:
            raise ValueError("a group set needs at least one distribution")
        first = distributions[0]
        for d in distributions:
            if d.probs.shape != first.probs.shape or d.mode != first.mode or d.volume != first.volume:
                raise ValueError(
                    f"distribution '{d.name}' has shape {d.probs.shape}, mode {d.mode}, volume {d.volume}; "
                    f"'{first.name}' has {first.probs.shape}, {first.mode}, {first.volume}"
                )
        self.distributions = list(distributions)
        self.labels = list(labels) if labels is not None else [d.name for d in distributions]
        self.edges = np.stack([d.edges() for d in distributions])  # (G, T, D+1)
        self.edges.setflags(write=False)
        # every group's edges of step t as one sorted key vector (and the way back): a search with sorted
        # keys walks the day's noise in order, which is what makes the all-groups step cheap
        G, T, E = self.edges.shape
        flat = self.edges.transpose(1, 0, 2).reshape(T, G * E)
        self._order = np.argsort(flat, axis=1, kind="stable")
        self._sorted_keys = np.take_along_axis(flat, self._order, axis=1)
        self._unsort = np.argsort(self._order, axis=1, kind="stable")

    def all_group_arrivals(self, noise: "DayNoise", step: int) -> np.ndarray:
        """(G, D) packages of every group in ``step``, equal to ``arrivals(noise, edges[:, step])``."""
        keys = self._sorted_keys[step]
        u = noise.uniforms
        lo = int(np.searchsorted(u, keys[0]))
        hi = int(np.searchsorted(u, keys[-1], side="right"))
        idx = np.searchsorted(u[lo:hi], keys)[self._unsort[step]]
        return np.diff(idx.reshape(self.edges.shape[0], self.edges.shape[2]), axis=1)

    def __len__(self) -> int:
        return len(self.distributions)

    @property
    def mode(self) -> VolumeMode:
        return self.distributions[0].mode

    @property
    def volume(self) -> int:
        return self.distributions[0].volume

    @property
    def n_steps(self) -> int:
        return self.distributions[0].n_steps

    @property
    def n_destinations(self) -> int:
        return self.distributions[0].n_destinations

    def probs(self) -> np.ndarray:
        return np.stack([d.probs for d in self.distributions])

    def mixture(self, weights: Sequence[float], name: str = "mixture") -> InductionDistribution:
        """A member of the ambiguity set (eq. 7): sum_g q_g P_g with q on the simplex."""
        q = np.asarray(weights, dtype=np.float64)
        if q.shape != (len(self),) or np.any(q < 0) or not math.isclose(q.sum(), 1.0, abs_tol=1e-9):
            raise ValueError(f"mixture weights must be {len(self)} non-negative numbers summing to 1, got {weights}")
        p = np.tensordot(q, self.probs(), axes=1)
        return InductionDistribution(name=name, probs=p, volume=self.volume, mode=self.mode)


def saa(day_counts: np.ndarray, name: str, mode: VolumeMode, volume: int | None = None) -> InductionDistribution:
    """Sample-average approximation (Section 3.2): pooled cell frequencies of a set of recorded days.

    ``day_counts`` is (days, T, D). In ``per_day`` mode the estimate is the pooled share of each cell;
    in ``per_step`` mode each step is normalised on its own. ``volume`` defaults to the mean daily
    (or per-step) count of the days.
    """
    x = np.asarray(day_counts)
    if x.ndim != 3 or x.shape[0] == 0:
        raise ValueError(f"SAA for '{name}' needs counts shaped (days, steps, destinations), got {x.shape}")
    if np.any(x < 0):
        raise ValueError(f"SAA for '{name}': counts must be >= 0")
    pooled = x.sum(axis=0).astype(np.float64)
    if mode == "per_day":
        total = pooled.sum()
        if total <= 0:
            raise ValueError(f"SAA for '{name}': the days hold no packages")
        probs = pooled / total
        vol = int(round(x.sum() / x.shape[0])) if volume is None else volume
    else:
        per_step = pooled.sum(axis=1, keepdims=True)
        if np.any(per_step <= 0):
            bad = int(np.argmin(per_step[:, 0]))
            raise ValueError(f"SAA for '{name}': step {bad} holds no packages")
        probs = pooled / per_step
        vol = int(round(x.sum() / (x.shape[0] * x.shape[1]))) if volume is None else volume
    return InductionDistribution(name=name, probs=probs, volume=vol, mode=mode)


def total_variation(p: np.ndarray, q: np.ndarray) -> float:
    return 0.5 * float(np.abs(np.asarray(p) - np.asarray(q)).sum())
