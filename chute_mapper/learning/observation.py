"""Observation sets: which per-destination features the shared Q' sees (a named option of training and the model).

* ``paper``: Section 3.1(c)'s observation (sim_node.floor.FEATURE_NAMES). Demand shows only through
  recirculation, a signal that arrives after the failure. The reproduction tables use it.
* ``reactive_hint``: ``paper`` plus what the tuned reactive rule (mapping/tuning.py) would give the destination
  now, as a share of ``action_max``. The rule is a function of the same floor state, so nothing new has to be
  published or recorded; with it Q' can start from the heuristic (imitate it, then learn where it is wrong)
  instead of rediscovering it (issue 10, "start from the heuristic": a residual on top of the rule).

The model manifest records the set by its feature names (``floor.observation``) and, for ``reactive_hint``,
the rule's parameters (``observation_hint``), so the mapper computes exactly what the model was trained on.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from chute_mapper.mapping.tuning import load_tuned
from sim_node.config import ConfigError, FloorConfig
from sim_node.fallback import PLAIN, ReactiveParams, reactive_action
from sim_node.floor import FEATURE_NAMES, FloorDynamics, FloorObservation, FloorState, state_features

HINT_FEATURE = "reactive_new_chutes"  # tuned reactive's new chutes for the destination / action_max
OBSERVATIONS: dict[str, tuple[str, ...]] = {
    "paper": tuple(FEATURE_NAMES),
    "reactive_hint": (*FEATURE_NAMES, HINT_FEATURE),
}


@dataclass(frozen=True)
class Observation:
    """One observation set; ``hint`` is the rule ``reactive_hint`` asks (ignored by ``paper``)."""

    name: str = "paper"
    hint: ReactiveParams = field(default=PLAIN)

    def __post_init__(self):
        if self.name not in OBSERVATIONS:
            raise ConfigError(f"observation must be one of {sorted(OBSERVATIONS)}, got {self.name!r}")

    @property
    def names(self) -> tuple[str, ...]:
        return OBSERVATIONS[self.name]

    @property
    def n_features(self) -> int:
        return len(self.names)

    def features(self, obs: FloorObservation) -> np.ndarray:
        """(D, F) float32 features of one observation."""
        base = obs.features()
        if self.name == "paper":
            return base
        return np.concatenate([base, self._hint(obs)[:, None]], axis=1)

    def batch(self, observations: Sequence[FloorObservation]) -> np.ndarray:
        """(B, D, F) features of several observations (the days of a vectorised rollout)."""
        return np.stack([self.features(o) for o in observations])

    def state_features(self, dyn: FloorDynamics, st: FloorState) -> np.ndarray:
        """(B, D, F) features of every copy of a batched floor state (exhaustive DRMARL's next states)."""
        base = state_features(dyn, st)
        if self.name == "paper":
            return base
        hints = np.stack([self._hint(FloorObservation.of(dyn, st, i)) for i in range(st.batch)])
        return np.concatenate([base, hints[..., None]], axis=2)

    def _hint(self, obs: FloorObservation) -> np.ndarray:
        cfg: FloorConfig = obs.cfg
        return (reactive_action(obs, cfg, self.hint) / cfg.action_max).astype(np.float32)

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
                try:
                    return Observation(name, ReactiveParams(**hint))
                except TypeError as exc:
                    raise ConfigError(f"{where}: observation_hint {dict(hint)!r} is not a reactive rule ({exc})") \
                        from None
        raise ConfigError(f"{where}: observation layout {list(names)} is none this code knows "
                          f"({', '.join(f'{k}: {list(v)}' for k, v in OBSERVATIONS.items())})")


def training_observation(name: str, scenario_name: str) -> Observation:
    """The set a training run uses: ``reactive_hint`` asks the scenario's shipped tuned rule (mapping/tuning.py)."""
    if name == "paper":
        return Observation()
    return Observation(name, load_tuned(scenario_name))
