"""Synthetic multi-year induction history and its grouping into induction groups (Section 3.2, Table 3).

The paper's large-scale data is confidential; this generator produces four ISO years of daily induction
counts (steps x destinations) with the structure a sort centre's history has: heavy-tailed destination
popularity that drifts from year to year, destination-specific seasonality and a peak season, weekday
effects for business destinations, time-of-day waves whose timing moves from year to year, and day-to-day
noise. Days are grouped by week number into 5/6/5/5 groups for Years 1-4, and each group's distribution
is its SAA estimate. Everything is drawn from ``HistoryConfig.seed``; any single day can be regenerated on
its own (its generator is seeded by the day index).
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim_node.config import HistoryConfig
from sim_node.induction import GroupSet, InductionDistribution, saa

WEEKS_PER_YEAR = 52  # ISO years 2021-2024 have 52 weeks each


@dataclass(frozen=True)
class DayInfo:
    index: int
    date: dt.date
    year: int  # 1-based year of the history
    iso_week: int
    weekday: int  # 0 = Monday
    group: int  # 0-based induction group


def week_blocks(n_groups: int) -> list[np.ndarray]:
    """Contiguous blocks of ISO weeks 1..52, as equal as possible: the 'grouping by week number'."""
    return [b for b in np.array_split(np.arange(1, WEEKS_PER_YEAR + 1), n_groups)]


def group_of(year: int, iso_week: int, groups_per_year: tuple[int, ...]) -> int:
    """0-based group of a (history year, ISO week) under the Table 3 grouping."""
    if not 1 <= year <= len(groups_per_year):
        raise ValueError(f"year {year} is outside the history (1..{len(groups_per_year)})")
    if not 1 <= iso_week <= WEEKS_PER_YEAR:
        raise ValueError(f"ISO week {iso_week} is outside 1..{WEEKS_PER_YEAR}")
    offset = sum(groups_per_year[: year - 1])
    for k, block in enumerate(week_blocks(groups_per_year[year - 1])):
        if block[0] <= iso_week <= block[-1]:
            return offset + k
    raise AssertionError("unreachable")


def group_labels(groups_per_year: tuple[int, ...]) -> list[str]:
    labels = []
    for y, n in enumerate(groups_per_year, start=1):
        for block in week_blocks(n):
            labels.append(f"Y{y} w{block[0]:02d}-{block[-1]:02d}")
    return labels


class SyntheticHistory:
    def __init__(
        self,
        cfg: HistoryConfig,
        n_steps: int,
        n_destinations: int,
        step_minutes: float,
        volume: int,
        last_departure: np.ndarray | None = None,
    ):
        """``last_departure[d]``: the step whose end is d's final departure; no package for d arrives later."""
        self.cfg = cfg
        self.n_steps = n_steps
        self.n_destinations = n_destinations
        self.step_minutes = step_minutes
        self.volume = volume
        if last_departure is None:
            last_departure = np.full(n_destinations, n_steps - 1)
        self.last_departure = np.asarray(last_departure, dtype=np.int64)
        if self.last_departure.shape != (n_destinations,):
            raise ValueError(
                f"last_departure needs one step per destination ({n_destinations}), "
                f"got {self.last_departure.shape}"
            )
        self.days = self._calendar()
        self._layout(years_total=cfg.years + 1)  # one extra year for out-of-set distributions

    # ------------------------------------------------------------------ structure
    def _calendar(self) -> list[DayInfo]:
        days = []
        for y in range(1, self.cfg.years + 1):
            iso_year = self.cfg.first_iso_year + y - 1
            for w in range(1, WEEKS_PER_YEAR + 1):
                for wd in range(7):
                    date = dt.date.fromisocalendar(iso_year, w, wd + 1)
                    days.append(DayInfo(len(days), date, y, w, wd, group_of(y, w, self.cfg.groups_per_year)))
        return days

    def _layout(self, years_total: int) -> None:
        cfg, D = self.cfg, self.n_destinations
        rng = np.random.default_rng([cfg.seed, 0])
        self.base_log_pop = rng.normal(0.0, cfg.popularity_sigma, D)
        steps = rng.normal(0.0, cfg.drift_sigma, (years_total, D))
        steps[0] = 0.0
        self.drift = np.cumsum(steps, axis=0)  # (years_total, D), year y uses row y-1
        kind = rng.random(D)
        self.residential = kind < cfg.residential_fraction
        self.business = (kind >= cfg.residential_fraction) & (kind < cfg.residential_fraction + cfg.business_fraction)
        self.season_amp = rng.uniform(0.0, cfg.season_amplitude, D)
        self.season_phase = rng.uniform(0.0, 2 * np.pi, D)
        n_waves = len(cfg.waves)
        self.wave_mix = rng.dirichlet(np.full(n_waves, cfg.wave_concentration), D)  # (D, K)
        self.wave_shift = rng.normal(0.0, cfg.wave_drift, (years_total, n_waves))
        self.wave_shift[0] = 0.0
        self.wave_shift = np.cumsum(self.wave_shift, axis=0)
        self.day_seed = cfg.seed

    def time_profile(self, year: int) -> np.ndarray:
        """(T, D) share of each destination's daily volume that arrives in each step, for a year."""
        cfg = self.cfg
        hours = (np.arange(self.n_steps) + 0.5) * self.step_minutes / 60.0
        bumps = np.stack(
            [
                np.exp(-0.5 * ((hours - (w.center_hours + self.wave_shift[year - 1, k])) / w.width_hours) ** 2)
                for k, w in enumerate(cfg.waves)
            ],
            axis=1,
        )  # (T, K)
        prof = cfg.base_level + bumps @ self.wave_mix.T  # (T, D)
        prof = np.where(np.arange(self.n_steps)[:, None] <= self.last_departure[None, :], prof, 0.0)
        return prof / prof.sum(axis=0, keepdims=True)

    def log_popularity(self, year: int, iso_week: int, weekday: int) -> np.ndarray:
        cfg = self.cfg
        lp = self.base_log_pop + self.drift[year - 1]
        lp = lp + self.season_amp * np.sin(2 * np.pi * iso_week / WEEKS_PER_YEAR + self.season_phase)
        if iso_week in cfg.peak_weeks:
            lp = lp + cfg.peak_boost * self.residential
        if weekday >= 5:
            lp = lp + np.log(cfg.weekend_factor) * self.business
        return lp

    def expected_probs(self, year: int, iso_week: int, weekday: int, day_noise: np.ndarray | None = None) -> np.ndarray:
        lp = self.log_popularity(year, iso_week, weekday)
        if day_noise is not None:
            lp = lp + day_noise
        share = np.exp(lp - lp.max())
        share /= share.sum()
        p = self.time_profile(year) * share[None, :]
        return p / p.sum()

    # ------------------------------------------------------------------ days
    def day_counts(self, day: DayInfo) -> np.ndarray:
        """One recorded day: (T, D) package counts, Multinomial(V, p_day)."""
        rng = np.random.default_rng([self.day_seed, 1, day.index])
        noise = rng.normal(0.0, self.cfg.day_noise_sigma, self.n_destinations)
        p = self.expected_probs(day.year, day.iso_week, day.weekday, noise)
        return rng.multinomial(self.volume, p.ravel()).reshape(self.n_steps, self.n_destinations)

    def days_in_group(self, group: int) -> list[DayInfo]:
        return [d for d in self.days if d.group == group]

    @property
    def n_groups(self) -> int:
        return sum(self.cfg.groups_per_year)

    # ------------------------------------------------------------------ groups
    def digest(self) -> str:
        blob = json.dumps(
            {
                "cfg": dataclasses.asdict(self.cfg),
                "T": self.n_steps,
                "D": self.n_destinations,
                "step_minutes": self.step_minutes,
                "V": self.volume,
                "last_departure": self.last_departure.tolist(),
                "version": 1,
            },
            sort_keys=True,
            default=list,
        ).encode()
        return hashlib.sha256(blob).hexdigest()[:16]

    def group_set(self, cache_dir: Path | None = None) -> GroupSet:
        """The 21 SAA group distributions; cached on disk because generating four years takes seconds."""
        labels = group_labels(self.cfg.groups_per_year)
        cache = _cache_path(cache_dir, f"history-groups-{self.digest()}.npz")
        probs = None
        if cache is not None and cache.exists():
            try:
                with np.load(cache) as data:
                    probs = data["probs"]
                if probs.shape != (self.n_groups, self.n_steps, self.n_destinations):
                    probs = None
            except (OSError, ValueError, KeyError):
                probs = None  # a damaged cache is rebuilt
        if probs is None:
            sums = np.zeros((self.n_groups, self.n_steps, self.n_destinations), dtype=np.int64)
            for day in self.days:
                sums[day.group] += self.day_counts(day)
            probs = np.stack([saa(sums[g][None], labels[g], "per_day").probs for g in range(self.n_groups)])
            if cache is not None:
                _atomic_save(cache, probs=probs)
        dists = [InductionDistribution(labels[g], probs[g], self.volume, "per_day") for g in range(self.n_groups)]
        return GroupSet(dists, labels)

    def out_of_set_distributions(self) -> list[InductionDistribution]:
        """Distributions outside the ambiguity set (Fig. 8): the history's process one year further on.

        Year 5 continues every destination's popularity random walk and the waves' timing drift, so its
        destination mix and time profile are new; it is checked (tests, report) not to be a mixture of
        the 21 groups.
        """
        year = self.cfg.years + 1
        out = []
        for _, block in enumerate(week_blocks(4)):
            week = int(block[len(block) // 2])
            p = self.expected_probs(year, week, 2)
            out.append(InductionDistribution(f"Y{year} w{block[0]:02d}-{block[-1]:02d}", p, self.volume, "per_day"))
        return out


def _cache_path(cache_dir: Path | None, name: str) -> Path | None:
    if cache_dir is None:
        env = os.environ.get("CHUTE_MAPPER_CACHE")
        if env == "off":
            return None
        if env:
            cache_dir = Path(env)
        else:
            cache_dir = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "chute_mapper"
    try:
        cache_dir.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return cache_dir / name


def _atomic_save(path: Path, **arrays: np.ndarray) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.npz")
    try:
        np.savez_compressed(tmp, **arrays)
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
