"""Resumable training: the whole state of a Q' training run, saved every ``checkpoint_every`` episodes into
``<run>/checkpoint/`` and loaded to continue as if the run had never stopped.

That state is the network, its target copy, the optimiser's moments, the replay buffer, every random
generator (episode groups, exploration, the uniform explorer, the buffer's sampling, the group selector's),
torch's generator, the counters, the best state kept for checkpoint selection so far, and the curve rows.
Tensors go to safetensors (loading a checkpoint runs no code), generator states and counters to JSON. A
checkpoint is written to a temporary folder and renamed over the old one, so a kill mid-write leaves the
previous checkpoint whole. A finished run removes its checkpoint (the model directory is what remains).
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from sim_node.config import ConfigError

CHECKPOINT = "checkpoint"
FORMAT = "chute_mapper.train_checkpoint/1"


@dataclass
class RunState:
    """What the loop carries from one episode to the next, besides the objects restored in place."""

    episode: int  # the next episode to run (0-based)
    env_steps: int
    simulated_steps: int
    wall_s: float  # training time so far
    rows: list[dict]  # curve rows so far


def _generators(parts: dict[str, Any]) -> dict[str, np.random.Generator]:
    ctl, sel = parts["controller"], parts["selector"]
    gens = {"episodes": parts["rng"], "exploration": ctl.rng, "uniform": ctl._uniform.rng,
            "buffer": parts["buffer"].rng, "demos": parts["demos"].rng}
    if isinstance(getattr(sel, "rng", None), np.random.Generator):
        gens["selector"] = sel.rng
    return gens


def prefixed(t: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    """The tensors of ``t`` whose names start with ``prefix``, the prefix taken off."""
    return {k[len(prefix):]: v for k, v in t.items() if k.startswith(prefix)}


def optimizer_tensors(opt: torch.optim.Optimizer) -> dict[str, torch.Tensor]:
    """An optimiser's per-parameter state as named tensors (``{param}.{name}``); its param_groups go to JSON."""
    return {f"{i}.{k}": v if torch.is_tensor(v) else torch.tensor(v)
            for i, st in opt.state_dict()["state"].items() for k, v in st.items()}


def load_optimizer(opt: torch.optim.Optimizer, t: dict[str, torch.Tensor], groups: list) -> None:
    state: dict[int, dict] = {}
    for k, v in t.items():
        i, name = k.split(".", 1)
        state.setdefault(int(i), {})[name] = v
    opt.load_state_dict({"state": state, "param_groups": groups})


def buffer_tensors(buf) -> dict[str, torch.Tensor]:
    """A replay buffer's filled records, one tensor per field."""
    return {name: torch.from_numpy(np.ascontiguousarray(arr[:buf.size]))
            for name, arr in zip(buf.record._fields, buf.arrays)}


def load_buffer(buf, t: dict[str, torch.Tensor], size: int, pos: int) -> None:
    for name, arr in zip(buf.record._fields, buf.arrays):
        arr[:size] = t[name].numpy()
    buf.size, buf.pos = size, pos


def _tensors(parts: dict[str, Any]) -> tuple[dict[str, torch.Tensor], dict]:
    learner, best = parts["learner"], parts["best"]
    t = {f"net.{k}": v for k, v in learner.net.state_dict().items()}
    t.update({f"target.{k}": v for k, v in learner.target.state_dict().items()})
    t.update({f"opt.{k}": v for k, v in optimizer_tensors(learner.opt).items()})
    for key in ("buffer", "demos"):  # the replay buffer and the warm start's demonstrations
        t.update({f"{key}.{k}": v for k, v in buffer_tensors(parts[key]).items()})
    if best.best_state is not None:
        t.update({f"best.{k}": v for k, v in best.best_state.items()})
    if best.companion_state is not None:
        t.update({f"best_companion.{k}": v for k, v in best.companion_state.items()})
    # a selector that learns (online Q_CB) keeps its own state; the others have none
    t.update({f"selector.{k}": v for k, v in parts["selector"].state_tensors().items()})
    t["torch_rng"] = torch.get_rng_state()
    return {k: v.detach().cpu().contiguous() for k, v in t.items()}, learner.opt.state_dict()["param_groups"]


def save_checkpoint(run_dir: Path, identity: dict, state: RunState, parts: dict[str, Any]) -> Path:
    """Write the run's state to ``run_dir/checkpoint`` (atomically: a temporary folder, then a rename)."""
    final, tmp = Path(run_dir) / CHECKPOINT, Path(run_dir) / f".{CHECKPOINT}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    tensors, groups = _tensors(parts)
    save_file(tensors, str(tmp / "state.safetensors"))
    best = parts["best"]
    meta = {
        "format": FORMAT, "identity": identity, "episode": state.episode, "env_steps": state.env_steps,
        "simulated_steps": state.simulated_steps, "wall_s": state.wall_s, "rows": state.rows,
        "updates": parts["learner"].updates, "buffer": {"size": parts["buffer"].size, "pos": parts["buffer"].pos},
        "demos": {"size": parts["demos"].size, "pos": parts["demos"].pos},
        "optimizer_groups": groups, "best": {"score": best.best_score, "episode": best.best_episode,
                                              "kept": best.best_state is not None, "warm_row": best.warm_row},
        "generators": {k: g.bit_generator.state for k, g in _generators(parts).items()},
    }
    meta["selector"] = parts["selector"].state_meta()
    (tmp / "state.json").write_text(json.dumps(meta, default=float))
    old = Path(run_dir) / f".{CHECKPOINT}.old"
    if final.exists():
        os.replace(final, old)
    os.replace(tmp, final)
    shutil.rmtree(old, ignore_errors=True)
    return final


def identity_difference(saved: dict, now: dict) -> str | None:
    """What tells the run that wrote a checkpoint from this one (None: the same run). A setting this code has and
    the checkpoint's does not is the same run when it is at its default (it was added later and changes nothing)."""
    from chute_mapper.learning.training.config import TrainConfig

    defaults = TrainConfig().to_dict()
    for key in sorted(set(saved) | set(now)):
        if key == "config":
            continue
        if saved.get(key) != now.get(key):
            return f"{key} {saved.get(key)!r} there, {now.get(key)!r} here"
    a, b = saved.get("config") or {}, now.get("config") or {}
    for key in sorted(set(a) | set(b)):
        if key not in a and b[key] == defaults.get(key):
            continue
        if a.get(key, "(absent)") != b.get(key, "(absent)"):
            return f"setting {key} {a.get(key, '(absent)')!r} there, {b.get(key, '(absent)')!r} here"
    return None


def load_checkpoint(run_dir: Path, identity: dict, parts: dict[str, Any]) -> RunState | None:
    """Restore ``parts`` in place from ``run_dir/checkpoint``; None if there is none. ConfigError if it was made
    by another run (other seed, settings or algorithm)."""
    path = Path(run_dir) / CHECKPOINT
    if not (path / "state.json").is_file():
        return None
    meta = json.loads((path / "state.json").read_text())
    differs = "its format" if meta.get("format") != FORMAT else identity_difference(
        meta.get("identity") or {}, json.loads(json.dumps(identity)))
    if differs:
        raise ConfigError(f"{path} was written by another training run ({differs}); remove it to train from the "
                          "start")
    t = load_file(str(path / "state.safetensors"))
    learner, best = parts["learner"], parts["best"]
    learner.net.load_state_dict(prefixed(t, "net."))
    learner.target.load_state_dict(prefixed(t, "target."))
    load_optimizer(learner.opt, prefixed(t, "opt."), meta["optimizer_groups"])
    learner.updates = int(meta["updates"])
    for key in ("buffer", "demos"):
        kept = meta.get(key, {"size": 0, "pos": 0})  # checkpoints written before demonstrations were kept: none
        load_buffer(parts[key], prefixed(t, f"{key}."), int(kept["size"]), int(kept["pos"]))
    b = meta["best"]
    # (score, tie-break); checkpoints written before ties could be broken hold the score alone
    score = tuple(float(x) for x in b["score"]) if isinstance(b["score"], list) else (float(b["score"]), 0.0)
    best.best_score, best.best_episode, best.warm_row = score, b["episode"], b.get("warm_row", {})
    best.best_state = prefixed(t, "best.") if b["kept"] else None
    best.companion_state = prefixed(t, "best_companion.") or None
    for k, g in _generators(parts).items():
        if k in meta["generators"]:  # "demos" is absent from checkpoints written before it existed
            g.bit_generator.state = meta["generators"][k]
    torch.set_rng_state(t["torch_rng"])
    parts["selector"].load_state(prefixed(t, "selector."), meta.get("selector"))
    return RunState(int(meta["episode"]), int(meta["env_steps"]), int(meta["simulated_steps"]),
                    float(meta["wall_s"]), list(meta["rows"]))


def remove_checkpoint(run_dir: Path) -> None:
    shutil.rmtree(Path(run_dir) / CHECKPOINT, ignore_errors=True)
