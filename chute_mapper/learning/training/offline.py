"""Training from recorded days: induction groups by SAA over the recorded days, and recorded transitions
to seed the replay buffer.

Days are grouped by week number from their dates (the bag's day metrics): with the scenario's history
rule when it has one (5/6/5/5 week blocks for Years 1-4, Table 3), else by calendar quarter (13-week
blocks); or by a grouping file (YAML mapping ISO date -> group label).
"""

from __future__ import annotations

import datetime as dt
import sys
from collections import defaultdict
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from chute_mapper.bag.bagfile import BagError
from chute_mapper.bag.recorded import RecordedDay, find_bags, read_days
from chute_mapper.learning.observation import Observation
from chute_mapper.learning.training.replay import Transition
from sim_node.config import ConfigError, load_yaml
from sim_node.floor import FloorConfig, agent_rewards
from sim_node.history import WEEKS_PER_YEAR, week_blocks
from sim_node.induction import GroupSet, saa
from sim_node.scenario import Scenario
from sim_node.topics import observation_from_table


@dataclass
class RecordedData:
    scenario: Scenario  # the recorded floor, with groups learned from the recorded days
    days: list[RecordedDay]
    day_groups: list[int]  # 0-based group of each day
    bags: list[Path]
    skipped: list[str]  # "bag: why" for bags that could not be read


def week_label(date: dt.date, scenario_cfg) -> str:
    iso = date.isocalendar()
    week = min(iso.week, WEEKS_PER_YEAR)
    hist = scenario_cfg.induction.history
    if hist is not None and hist.first_iso_year <= iso.year < hist.first_iso_year + hist.years:
        year = iso.year - hist.first_iso_year + 1
        blocks = week_blocks(hist.groups_per_year[year - 1])
        k = next(i for i, b in enumerate(blocks) if b[0] <= week <= b[-1])
        return f"Y{year} w{blocks[k][0]:02d}-{blocks[k][-1]:02d}"
    q = (week - 1) // 13
    return f"{iso.year} w{13 * q + 1:02d}-{min(13 * q + 13, WEEKS_PER_YEAR):02d}"


def load_grouping(path: str | Path) -> dict[dt.date, str]:
    data = load_yaml(path)
    if not isinstance(data, dict) or not data:
        raise ConfigError(f"{path}: a grouping file maps ISO dates to group labels, e.g. '2024-03-06: spring'")
    out = {}
    for k, v in data.items():
        try:
            d = k if isinstance(k, dt.date) else dt.date.fromisoformat(str(k))
        except ValueError:
            raise ConfigError(f"{path}: '{k}' is not an ISO date") from None
        out[d] = str(v)
    return out


def load_recorded(path: str | Path, grouping: str | Path | None = None, strict: bool = False,
                  log=None) -> RecordedData:
    log = log or (lambda msg: print(msg, file=sys.stderr))
    days: list[RecordedDay] = []
    skipped, used = [], []
    for bag in find_bags(path):
        try:
            got = read_days(bag)
        except BagError as exc:
            if strict:
                raise
            skipped.append(str(exc))
            log(f"skipping a bag that cannot be used: {exc}")
            continue
        if days and got[0].scenario.digest() != days[0].scenario.digest():
            msg = (f"{bag}: recorded on scenario '{got[0].scenario.name}' ({got[0].scenario.digest()}), "
                   f"other bags on '{days[0].scenario.name}' ({days[0].scenario.digest()})")
            if strict:
                raise BagError(msg)
            skipped.append(msg)
            log(f"skipping: {msg}")
            continue
        days += got
        used.append(bag)
    if not days:
        raise BagError(f"{path}: no usable recorded day" + (f" ({'; '.join(skipped)})" if skipped else ""))
    cfg = days[0].scenario
    mapping = load_grouping(grouping) if grouping else None
    labels_of = []
    for d in days:
        if mapping is not None:
            if d.date not in mapping:
                raise ConfigError(f"{grouping}: no group for {d.date} (day {d.day} of {d.bag})")
            labels_of.append(mapping[d.date])
        else:
            labels_of.append(week_label(d.date, cfg))
    labels = sorted(set(labels_of), key=lambda s: (s.split()[0], s))
    counts = defaultdict(list)
    for d, lab in zip(days, labels_of):
        counts[lab].append(d.arrivals)
    mode = cfg.induction.volume_mode
    dists = [saa(np.stack(counts[lab]), lab, mode, volume=cfg.induction.volume) for lab in labels]
    scenario = Scenario(cfg, groups=GroupSet(dists, labels))
    return RecordedData(scenario, days, [labels.index(lab) for lab in labels_of], used, skipped)


def transitions(data: RecordedData, reward_scale: float, observation: Observation | None = None) -> list[Transition]:
    """A ``Transition`` (s, a, r_i, s', budget', done, group, kept) for every recorded step whose state was
    recorded, its features in ``observation``'s set; r_i is the floor's reward of what was recorded, scaled as
    in training."""
    observation = observation or Observation()
    cfg: FloorConfig = data.scenario.config.floor
    out = []
    for d, g in zip(data.days, data.day_groups):
        T = cfg.n_steps
        if any(t not in d.states for t in range(T)):
            continue  # states were not recorded for this day
        zero = np.zeros(cfg.n_destinations, dtype=np.int64)
        feats = [replace(observation_from_table(d.states[t], cfg),  # floor/induction of step t - 1
                                     arrived_last=d.arrivals[t - 1] if t else zero) for t in range(T)]
        for t in range(T):
            a = d.applied[t]
            r = agent_rewards(d.recirculated[t], a, cfg.chute_cost) * reward_scale
            done = t == T - 1
            nxt = feats[t] if done else feats[t + 1]
            kept = np.where(d.released[t], 0, a)
            out.append(Transition(observation.features(feats[t]), a, r, observation.features(nxt), nxt.budget, done,
                                  g, kept))
    return out
