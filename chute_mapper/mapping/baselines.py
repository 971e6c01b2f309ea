"""What sort centres use instead of a learned policy: a static plan, a reactive rule, and random.

* ``static``: a plan fixed before the day from forecast volume shares: every destination the forecast
  expects packages for gets at least one chute, the rest are shared in proportion to volume; whenever a
  destination holds fewer chutes than its plan (at the start, after a release) it asks for the
  difference. It never looks at what happens on the floor.
* ``reactive``: each step the free chutes go to the destinations with the most recirculation per chute
  in the last step, each asking for as many chutes as would have sorted what it recirculated.
* ``tuned_reactive``: the same rule with its knobs tuned on validation days (mapping/tuning.py).
* ``induction`` / ``tuned_induction``: chutes sized from the previous step's induction (mapping/induction_rule.py),
  plain and tuned.
* ``random``: a joint action drawn uniformly from all feasible ones (range and budget).
"""

from __future__ import annotations

import numpy as np

from chute_mapper.mapping.policy import Policy
from sim_node.config import FloorConfig
from sim_node.fallback import PLAIN, ReactiveParams, reactive_action, take_top_units
from sim_node.floor import FloorObservation
from sim_node.induction import InductionDistribution


def static_targets(cfg: FloorConfig, forecast: InductionDistribution) -> np.ndarray:
    """Chutes per destination: one for each active destination, the rest by largest remainder of share."""
    expected = forecast.expected_counts().sum(axis=0)
    active = expected >= 1.0
    C = cfg.n_chutes
    target = np.zeros(cfg.n_destinations, dtype=np.int64)
    order = np.argsort(-expected, kind="stable")
    if active.sum() >= C:
        target[order[:C]] = 1
        return target
    target[active] = 1
    spare = C - int(active.sum())
    share = expected / expected.sum()
    ideal = share * C - target  # chutes beyond the first that volume would justify
    ideal = np.maximum(ideal, 0.0)
    if ideal.sum() > 0:
        ideal = ideal * spare / ideal.sum()
        base = np.floor(ideal).astype(np.int64)
        left = spare - int(base.sum())
        rem = ideal - base
        extra = np.argsort(-rem, kind="stable")[:left]
        base[extra] += 1
        target += base
    return target


class StaticPolicy(Policy):
    name = "static"

    def __init__(self, cfg: FloorConfig, forecast: InductionDistribution):
        self.cfg = cfg
        self.forecast_name = forecast.name
        self.target = static_targets(cfg, forecast)
        self.share = forecast.destination_shares()

    def act(self, obs: FloorObservation) -> np.ndarray:
        A = self.cfg.action_max
        k = np.arange(1, A + 1)[None, :]
        held = obs.chutes_assigned[:, None]
        wanted = held + k <= self.target[:, None]
        marginal = np.where(wanted, (self.share[:, None] + 1e-12) / (held + k), 0.0)
        return take_top_units(marginal, obs.budget)


class ForecastStaticPolicy(Policy):
    """A static plan remade each day from a forecast spec (``group`` needs the day's group: an oracle)."""

    def __init__(self, cfg: FloorConfig, groups, years: list[int], spec: str):
        self.cfg, self.groups, self.years, self.spec = cfg, groups, years, spec
        self.name = f"static ({spec})"
        self.plan: StaticPolicy | None = None
        if spec != "group":
            self.plan = StaticPolicy(cfg, forecast_distribution(groups, years, spec, 0))

    def reset(self, seed, group=None) -> None:
        if self.spec == "group":
            if group is None:
                raise ValueError("the static plan tuned to the day's group needs the group")
            self.plan = StaticPolicy(self.cfg, forecast_distribution(self.groups, self.years, "group", group))

    def act(self, obs: FloorObservation) -> np.ndarray:
        return self.plan.act(obs)


class ReactivePolicy(Policy):
    """The reactive rule; with ``params``, its tuned variant (``reactive (tuned)``, mapping/tuning.py)."""

    def __init__(self, cfg: FloorConfig, params: ReactiveParams = PLAIN, name: str | None = None):
        self.cfg = cfg
        self.params = params
        self.name = name or ("reactive" if params == PLAIN else "reactive (tuned)")

    def act(self, obs: FloorObservation) -> np.ndarray:
        return reactive_action(obs, self.cfg, self.params)  # the simulator's own fallback rule, maybe tuned


class RandomPolicy(Policy):
    """Uniform over {a in 0..A^N : sum a <= budget}, sampled exactly by counting completions (log-space DP)."""

    name = "random"

    def __init__(self, cfg: FloorConfig, seed=0):
        self.cfg = cfg
        self.rng = np.random.default_rng(seed)

    def reset(self, seed, group=None) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, obs: FloorObservation) -> np.ndarray:
        N, A = self.cfg.n_destinations, self.cfg.action_max
        M = min(obs.budget, N * A)
        # logw[i, m]: log #ways agents i..N-1 can use at most m chutes
        logw = np.full((N + 1, M + 1), 0.0)
        for i in range(N - 1, -1, -1):
            nxt = logw[i + 1]
            cols = []
            for a in range(A + 1):
                shifted = np.full(M + 1, -np.inf)
                if a <= M:
                    shifted[a:] = nxt[: M + 1 - a]
                cols.append(shifted)
            logw[i] = np.logaddexp.reduce(np.stack(cols), axis=0)
        out = np.zeros(N, dtype=np.int64)
        m = M
        for i in range(N):
            a = np.arange(min(A, m) + 1)
            lw = logw[i + 1][m - a]
            p = np.exp(lw - lw.max())
            choice = int(self.rng.choice(a, p=p / p.sum()))
            out[i] = choice
            m -= choice
        return out


BASELINES = ("static", "reactive", "tuned_reactive", "induction", "tuned_induction", "random")


def make_baseline(name: str, cfg: FloorConfig, forecast: InductionDistribution | None = None, seed=0,
                  scenario: str | None = None) -> Policy:
    """``tuned_reactive`` needs ``scenario``: its knobs are the ones tuned for that scenario (shipped file)."""
    if name == "static":
        if forecast is None:
            raise ValueError("the static policy needs a forecast distribution")
        return StaticPolicy(cfg, forecast)
    if name == "reactive":
        return ReactivePolicy(cfg)
    if name == "tuned_reactive":
        if scenario is None:
            raise ValueError("the tuned reactive rule needs the scenario it was tuned for")
        from chute_mapper.mapping.tuning import load_tuned

        return ReactivePolicy(cfg, load_tuned(scenario))
    if name in ("induction", "tuned_induction"):
        from chute_mapper.mapping.induction_rule import InductionRulePolicy

        if name == "induction":
            return InductionRulePolicy(cfg)
        if scenario is None:
            raise ValueError("the tuned induction rule needs the scenario it was tuned for")
        from chute_mapper.mapping.tuning import load_tuned

        return InductionRulePolicy(cfg, load_tuned(scenario, rule="induction"))
    if name == "random":
        return RandomPolicy(cfg, seed)
    raise ValueError(f"unknown baseline policy '{name}' (choose from {', '.join(BASELINES)})")



def forecast_distribution(groups, years: list[int], spec: str, group: int) -> InductionDistribution:
    """The forecast a static plan is made from.

    ``spec``: ``group`` (the day's own group: a plan tuned to it), ``mixture`` (all groups equally), or
    ``yearN`` (the groups of history year N equally, e.g. ``year4``: a plan tuned on the latest year).
    """
    n = len(groups)
    if spec == "group":
        return groups.distributions[group]
    if spec == "mixture":
        return groups.mixture(np.full(n, 1.0 / n), "mixture of all groups")
    if spec.startswith("year") and spec[4:].isdigit():
        y = int(spec[4:])
        members = np.array([yy == y for yy in years], dtype=np.float64)
        if members.sum() == 0:
            raise ValueError(f"forecast '{spec}': no group belongs to year {y} (years are {sorted(set(years))})")
        return groups.mixture(members / members.sum(), f"year {y}")
    raise ValueError(f"unknown forecast '{spec}' (use group, mixture or yearN)")
