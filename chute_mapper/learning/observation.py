"""Observation sets: which per-destination features the shared Q' sees (a named option of training and the model).

* ``paper``: Section 3.1(c)'s observation (sim_node.floor.FEATURE_NAMES). Demand shows only through
  recirculation, a signal that arrives after the failure. The reproduction tables use it.
* ``reactive_hint``: ``paper`` plus what the tuned reactive rule (mapping/tuning.py) would give the destination
  now, as a share of ``action_max``. The rule is a function of the same floor state, so nothing new has to be
  published or recorded; with it Q' can start from the heuristic (imitate it, then learn where it is wrong)
  instead of rediscovering it (issue 10, "start from the heuristic": a residual on top of the rule).
* ``induction``: ``reactive_hint`` plus the previous step's new packages per destination, per chute's worth
  (``arrived_last`` / chute capacity). The paper's observation sees demand only after it failed (recirculation);
  a floor controller also knows what it inducted (issue 10, "Observation"; ``../shared/notes/headroom.md``: a plain
  rule fed this signal is 3 points better than reactive on the mean). It is not on ``floor/state``: the sim
  publishes it on ``floor/induction`` after each step, the mapper waits for it (ros/guarded_mapper.py) and
  offline training reads it from the bag's induction. The induct buffer's backlog is not published, so no
  set has it.
* ``induction_hint``: ``paper`` plus ``arrived_last`` plus what the tuned induction rule (mapping/induction_rule.py)
  would give the destination now: the residual-on-the-rule idea with the rule that reads the same input.

The model manifest records the set by its feature names (``floor.observation``) and, for a hinted set, the rule's
parameters (``observation_hint``), so the mapper computes exactly what the model was trained on.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from chute_mapper.mapping.induction_rule import InductionParams, induction_action
from chute_mapper.mapping.tuning import get_rule, load_tuned
from sim_node.config import ConfigError, FloorConfig
from sim_node.fallback import ReactiveParams, reactive_action
from sim_node.floor import FEATURE_NAMES, FloorDynamics, FloorObservation, FloorState, state_features

HINT_FEATURE = "reactive_new_chutes"  # tuned reactive's new chutes for the destination / action_max
INDUCTION_FEATURE = "arrived_last"  # the previous step's new packages / chute capacity
INDUCTION_HINT_FEATURE = "induction_new_chutes"  # tuned induction rule's new chutes for the destination / action_max
OBSERVATIONS: dict[str, tuple[str, ...]] = {
    "paper": tuple(FEATURE_NAMES),
    "reactive_hint": (*FEATURE_NAMES, HINT_FEATURE),
    "induction": (*FEATURE_NAMES, HINT_FEATURE, INDUCTION_FEATURE),
    "induction_hint": (*FEATURE_NAMES, INDUCTION_FEATURE, INDUCTION_HINT_FEATURE),
}
HINT_RULE = {"reactive_hint": "reactive", "induction": "reactive", "induction_hint": "induction"}  # whose proposal


@dataclass(frozen=True)
class Observation:
    """One observation set; ``hint`` holds the knobs of the rule a hinted set asks (None: that rule's plain knobs;
    ignored by ``paper``)."""

    name: str = "paper"
    hint: ReactiveParams | InductionParams | None = field(default=None)

    def __post_init__(self):
        if self.name not in OBSERVATIONS:
            raise ConfigError(f"observation must be one of {sorted(OBSERVATIONS)}, got {self.name!r}")
        rule = get_rule(HINT_RULE.get(self.name, "reactive"))
        if self.hint is None:
            object.__setattr__(self, "hint", rule.plain)
        elif self.name != "paper" and not isinstance(self.hint, rule.params):
            raise ConfigError(f"observation '{self.name}' asks the {rule.name} rule, got {type(self.hint).__name__}")

    @property
    def names(self) -> tuple[str, ...]:
        return OBSERVATIONS[self.name]

    @property
    def n_features(self) -> int:
        return len(self.names)

    @property
    def needs_induction(self) -> bool:
        """Whether a decision needs the previous step's ``floor/induction`` (``FloorObservation.arrived_last``)."""
        return INDUCTION_FEATURE in self.names

    def features(self, obs: FloorObservation) -> np.ndarray:
        """(D, F) float32 features of one observation."""
        base = obs.features()
        if self.name == "paper":
            return base
        if self.needs_induction and obs.arrived_last is None:
            raise ValueError(f"observation '{self.name}' needs the previous step's induction (arrived_last), "
                             f"the observation of step {obs.step} has none")
        extra = [self._extra(name, obs)[:, None] for name in self.names[len(FEATURE_NAMES):]]
        return np.concatenate([base, *extra], axis=1)

    def batch(self, observations: Sequence[FloorObservation]) -> np.ndarray:
        """(B, D, F) features of several observations (the days of a vectorised rollout)."""
        return np.stack([self.features(o) for o in observations])

    def state_features(self, dyn: FloorDynamics, st: FloorState) -> np.ndarray:
        """(B, D, F) features of every copy of a batched floor state (exhaustive DRMARL's next states)."""
        base = state_features(dyn, st)
        if self.name == "paper":
            return base
        copies = [FloorObservation.of(dyn, st, i) for i in range(st.batch)]
        more = self.names[len(FEATURE_NAMES):]
        extra = [np.stack([self._extra(name, o) for o in copies])[..., None] for name in more]
        return np.concatenate([base, *extra], axis=2)

    def _extra(self, name: str, obs: FloorObservation) -> np.ndarray:
        """(D,) float32 values of one feature beyond the paper's."""
        cfg: FloorConfig = obs.cfg
        if name == INDUCTION_FEATURE:
            return (np.asarray(obs.arrived_last) / cfg.chute_capacity).astype(np.float32)
        action = reactive_action(obs, cfg, self.hint) if name == HINT_FEATURE else induction_action(obs, cfg, self.hint)
        return (action / cfg.action_max).astype(np.float32)

    def to_manifest(self) -> dict[str, Any]:
        """The manifest's record of the set (``observation_hint``); empty for ``paper``."""
        return {} if self.name == "paper" else {"observation_hint": self.hint.to_dict()}

    @staticmethod
    def from_manifest(names: Sequence[str], extra: Mapping[str, Any], where: str) -> "Observation":
        """The set a manifest's ``floor.observation`` names; ConfigError if this code does not know it."""
        names = tuple(names)
        for name, known in OBSERVATIONS.items():
            if names == known:
                if name == "paper":
                    return Observation()
                hint = extra.get("observation_hint")
                if not isinstance(hint, Mapping):
                    raise ConfigError(f"{where}: observation '{name}' needs 'observation_hint' (the rule's parameters)")
                rule = get_rule(HINT_RULE[name])
                try:
                    return Observation(name, rule.params(**hint))
                except TypeError as exc:
                    raise ConfigError(f"{where}: observation_hint {dict(hint)!r} is not a {rule.name} rule "
                                      f"({exc})") from None
        raise ConfigError(f"{where}: observation layout {list(names)} is none this code knows "
                          f"({', '.join(f'{k}: {list(v)}' for k, v in OBSERVATIONS.items())})")


def training_observation(name: str, scenario_name: str) -> Observation:
    """The set a training run uses: a hinted set asks the scenario's shipped tuned rule (mapping/tuning.py)."""
    if name == "paper":
        return Observation()
    return Observation(name, load_tuned(scenario_name, rule=HINT_RULE[name]))
