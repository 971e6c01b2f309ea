"""The typed manifest of a model directory: what the model is for, how it was made, how it did.

Readers (the mapper, the CLI, the reports, the trainers) use these fields instead of string keys; a file whose
fields have the wrong type is refused with a message naming the field. Keys the reader does not type
(reward scale, gamma, code version, how a model was shipped, ...) are kept in ``extra`` and written back
as they were, so nothing in a manifest is lost when it is read and written again.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Mapping

from chute_mapper.learning.qnet import NetShape
from sim_node.config import FloorConfig
from sim_node.errors import InputError
from sim_node.floor import FEATURE_NAMES

FORMAT = "chute_mapper.model/1"
KINDS = ("vdn", "cb", "group-specific")


class ModelError(InputError):
    """A model directory is missing, damaged, or does not fit the floor; the message says which and why."""


@dataclass(frozen=True)
class FloorSignature:
    """The kind of floor a model fits: agents, observation layout, action range."""

    n_agents: int
    observation: tuple[str, ...]
    action_min: int
    action_max: int

    @staticmethod
    def of(cfg: FloorConfig, observation: tuple[str, ...] = tuple(FEATURE_NAMES)) -> "FloorSignature":
        """``observation``: the feature names of the model's observation set (learning/observation.py)."""
        return FloorSignature(cfg.n_destinations, tuple(observation), 0, cfg.action_max)

    def to_dict(self) -> dict[str, Any]:
        return {"n_agents": self.n_agents, "observation": list(self.observation), "action_min": self.action_min,
                "action_max": self.action_max}


@dataclass(frozen=True)
class TrainingRecord:
    """How a model was made. ``extra``: what only some trainers record (updates, from_bags, cb_model, ...)."""

    command: str
    seed: int
    config: dict[str, Any]
    wall_s: float = 0.0
    prerequisite_wall_s: float = 0.0  # runs trained first (DRMARL with Q_CB: its MARL policy and Q_CB)
    episodes: int | None = None
    simulated_steps: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Manifest:
    kind: str  # vdn | cb | group-specific
    name: str
    scenario_name: str
    scenario_digest: str | None
    floor: FloorSignature
    training: TrainingRecord
    groups: tuple[str, ...] = ()
    net: NetShape | None = None  # vdn and cb
    members: dict[str, str] | None = None  # group-specific: 0-based group -> member directory
    algo: str | None = None
    group_selection: str | None = None
    n_groups: int | None = None  # cb: groups it predicts
    evaluation: dict[str, Any] | None = None  # test-day summary (vdn) or Q_CB accuracy (cb)
    extra: dict[str, Any] = field(default_factory=dict)

    @staticmethod
    def from_dict(data: Mapping[str, Any], where: str) -> "Manifest":
        """Check and type a manifest read from ``where``; ModelError names the first bad field."""
        return _parse(data, where)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"format": FORMAT}
        out.update({k: v for k, v in self.extra.items() if k in _LEADING})
        out.update({"kind": self.kind, "name": self.name,
                    "scenario": {"name": self.scenario_name, "digest": self.scenario_digest},
                    "floor": self.floor.to_dict(), "groups": list(self.groups)})
        for key in ("algo", "group_selection", "n_groups", "members", "evaluation"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        if self.net is not None:
            out["net"] = self.net.to_dict()
        t = self.training
        rec = {"command": t.command, "config": t.config, "seed": t.seed, "wall_s": t.wall_s}
        rec.update({k: getattr(t, k) for k in ("episodes", "simulated_steps") if getattr(t, k) is not None})
        if t.prerequisite_wall_s:
            rec["prerequisite_wall_s"] = t.prerequisite_wall_s
        out["training"] = {**rec, **t.extra}
        out.update({k: v for k, v in self.extra.items() if k not in _LEADING})
        return out


_LEADING = ("created",)
_TOP = {f.name for f in fields(Manifest)} - {"scenario_name", "scenario_digest", "extra"} | {"scenario", "format"}
_TRAINING = {f.name for f in fields(TrainingRecord)} - {"extra"}


def _need(data: Mapping[str, Any], key: str, types, where: str, default=None, required=True):
    if key not in data or data[key] is None:
        if required:
            raise ModelError(f"{where}: field '{key}' is missing")
        return default
    value = data[key]
    if not isinstance(value, types) or isinstance(value, bool) and bool not in _as_tuple(types):
        raise ModelError(f"{where}: field '{key}' is {value!r}, expected {_names(types)}")
    return value


def _opt(data: Mapping[str, Any], key: str, types, where: str, default=None):
    return _need(data, key, types, where, default, required=False)


def _as_tuple(types) -> tuple:
    return types if isinstance(types, tuple) else (types,)


def _names(types) -> str:
    return " or ".join(t.__name__ for t in _as_tuple(types))


def _parse_floor(data: Mapping[str, Any], where: str) -> FloorSignature:
    fl = _need(data, "floor", dict, where)
    w = f"{where}: floor"
    obs = _need(fl, "observation", list, w)
    return FloorSignature(_need(fl, "n_agents", int, w), tuple(str(x) for x in obs), _opt(fl, "action_min", int, w, 0),
                          _need(fl, "action_max", int, w))


def _parse_training(data: Mapping[str, Any], where: str) -> TrainingRecord:
    tr = _opt(data, "training", dict, where, {})
    w, num = f"{where}: training", (int, float)
    return TrainingRecord(
        command=str(tr.get("command", "")), seed=_opt(tr, "seed", int, w, 0), config=_opt(tr, "config", dict, w, {}),
        wall_s=float(_opt(tr, "wall_s", num, w, 0.0)),
        prerequisite_wall_s=float(_opt(tr, "prerequisite_wall_s", num, w, 0.0)),
        episodes=_opt(tr, "episodes", int, w), simulated_steps=_opt(tr, "simulated_steps", int, w),
        extra={k: v for k, v in tr.items() if k not in _TRAINING},
    )


def _parse_net(data: Mapping[str, Any], where: str) -> NetShape | None:
    if data["kind"] == "group-specific":
        return None
    net = _need(data, "net", dict, where)
    try:
        return NetShape.from_dict(net)
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelError(f"{where}: field 'net' is incomplete ({exc})") from None


def _parse(data: Mapping[str, Any], where: str) -> Manifest:
    if not isinstance(data, Mapping) or data.get("format") != FORMAT:
        got = data.get("format") if isinstance(data, Mapping) else None
        raise ModelError(f"{where}: 'format' is {got!r}, expected {FORMAT!r}")
    if data.get("kind") not in KINDS:
        raise ModelError(f"{where}: 'kind' is {data.get('kind')!r}, expected one of {KINDS}")
    scenario = _need(data, "scenario", dict, where)
    members = _need(data, "members", dict, where) if data["kind"] == "group-specific" else None
    return Manifest(
        kind=data["kind"], name=str(data.get("name", data["kind"])),
        scenario_name=str(_need(scenario, "name", str, f"{where}: scenario")), scenario_digest=scenario.get("digest"),
        floor=_parse_floor(data, where), training=_parse_training(data, where),
        groups=tuple(str(g) for g in _opt(data, "groups", list, where, [])), net=_parse_net(data, where),
        members=members, algo=_opt(data, "algo", str, where), group_selection=_opt(data, "group_selection", str, where),
        n_groups=_opt(data, "n_groups", int, where), evaluation=_opt(data, "evaluation", dict, where),
        extra={k: v for k, v in data.items() if k not in _TOP},
    )
