"""Model directories: ``weights.safetensors`` (tensors only; loading cannot run code) + ``manifest.json``.

The manifest says what the model is for (scenario, agent count, observation layout, action range,
groups), how it was made (training command, config, seed, code version, wall time) and how it did
(evaluation summary). Loading a model for a floor it does not fit fails with a message naming both sides.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import subprocess
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from chute_mapper import __version__
from chute_mapper.learning.manifest import FORMAT, FloorSignature, Manifest, ModelError
from chute_mapper.learning.observation import Observation
from chute_mapper.learning.qnet import BanditNet, SharedQNet
from sim_node.config import ConfigError, FloorConfig

WEIGHTS = "weights.safetensors"
MANIFEST = "manifest.json"


def code_version() -> dict[str, Any]:
    root = Path(__file__).resolve().parents[1]
    commit = None
    dirty = None
    try:
        def git(*args: str) -> str:
            return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=5).stdout.strip()

        commit = git("rev-parse", "HEAD") or None
        dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError):
        pass
    return {"package": __version__, "git_commit": commit, "git_dirty": dirty}


def floor_signature(cfg: FloorConfig, observation: Observation | None = None) -> dict[str, Any]:
    return FloorSignature.of(cfg, (observation or Observation()).names).to_dict()


def _write_manifest(path: Path, full: dict[str, Any]) -> None:
    Manifest.from_dict(full, str(path / MANIFEST))  # never write a manifest the reader would refuse
    tmp = path / f".{MANIFEST}.tmp"
    tmp.write_text(json.dumps(full, indent=2, sort_keys=False) + "\n")
    os.replace(tmp, path / MANIFEST)


def save_model(path: str | Path, net: torch.nn.Module, manifest: dict[str, Any]) -> Path:
    """Write weights + manifest so that a kill at any point never leaves a model that loads wrong: an old manifest
    is removed first, the weights are written to a temporary file and renamed, the manifest (atomic) comes last.
    A directory without a manifest is not a model (readers say so), so it is either the new model or none."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    (path / MANIFEST).unlink(missing_ok=True)
    tensors = {k: v.detach().cpu().contiguous() for k, v in net.state_dict().items()}
    tmp = path / f".{WEIGHTS}.tmp"
    save_file(tensors, str(tmp))
    os.replace(tmp, path / WEIGHTS)
    created = dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")
    _write_manifest(path, {"format": FORMAT, "created": created, **manifest})
    return path


def save_manifest(path: str | Path, manifest: dict[str, Any]) -> Path:
    """A model directory without weights of its own (kind ``group-specific``: its manifest names the member
    directories, each a model written by ``save_model``)."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    _write_manifest(path, {"format": FORMAT, **manifest})
    return path


def read_manifest(path: str | Path) -> Manifest:
    path = Path(path)
    if not path.is_dir():
        raise ModelError(f"model directory {path} does not exist")
    mf = path / MANIFEST
    if not mf.is_file():
        raise ModelError(f"{mf} is missing: {path} is not a model directory")
    try:
        data = json.loads(mf.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelError(f"{mf} is not valid JSON ({exc})") from None
    return Manifest.from_dict(data, str(mf))


def check_fits(manifest: Manifest, cfg: FloorConfig, where: str) -> None:
    """Raise ModelError naming both sides when the model was made for another kind of floor."""
    have = manifest.floor
    try:
        obs = Observation.from_manifest(have.observation, manifest.extra, where)
    except ConfigError as exc:
        raise ModelError(str(exc)) from None
    want = FloorSignature.of(cfg, obs.names)
    problems = []
    if have.n_agents != want.n_agents:
        problems.append(f"{have.n_agents} agents (destinations), the floor has {want.n_agents}")
    if have.observation != want.observation:
        problems.append(f"observation layout {list(have.observation)}, the floor gives {list(want.observation)}")
    if have.action_max != want.action_max or have.action_min != 0:
        problems.append(f"actions {have.action_min}..{have.action_max}, the floor allows 0..{want.action_max}")
    if problems:
        raise ModelError(f"model {where} does not fit this floor: the model has " + "; ".join(problems))


def _load_weights(path: Path) -> dict[str, torch.Tensor]:
    wf = path / WEIGHTS
    if not wf.is_file():
        raise ModelError(f"{wf} is missing")
    try:
        tensors = load_file(str(wf))
    except (SafetensorError, OSError, ValueError) as exc:
        raise ModelError(f"{wf} cannot be read as safetensors ({exc})") from None
    for name, t in tensors.items():
        if t.is_floating_point() and not bool(torch.isfinite(t).all()):
            bad = t[~torch.isfinite(t)]
            raise ModelError(f"{wf}: tensor '{name}' has {bad.numel()} non-finite value(s) (first: {bad[0].item()}); "
                             "a model with NaN or infinite weights cannot decide")
    return tensors


@dataclass
class LoadedModel:
    path: Path
    manifest: Manifest
    net: torch.nn.Module

    @property
    def observation(self) -> Observation:
        """The observation set the model was trained on (its manifest's feature names and hint)."""
        try:
            return Observation.from_manifest(self.manifest.floor.observation, self.manifest.extra, str(self.path))
        except ConfigError as exc:
            raise ModelError(str(exc)) from None


SHIPPED = "default"
KIND_NAMES = {"vdn": "a chute-mapping (vdn) policy", "cb": "a Q_CB predictor (train one with --algo cb)",
              "group-specific": "a set of group-specific models"}


def resolve_model(spec: str | Path, scenario_name: str) -> Path:
    """``default`` -> the shipped model of the scenario (ModelError if there is none); else the path given."""
    if str(spec) != SHIPPED:
        return Path(spec)
    path = Path(str(resources.files("chute_mapper") / "models" / scenario_name))
    if not (path / MANIFEST).is_file():
        raise ModelError(f"no shipped default model for scenario '{scenario_name}' (looked in {path})")
    return path


def check_kind(manifest: Manifest, kind: str, path: str | Path) -> None:
    """Raise ModelError naming both kinds when the model directory at ``path`` is not a ``kind`` model."""
    if manifest.kind != kind:
        raise ModelError(f"{path} is a '{manifest.kind}' model, not {KIND_NAMES.get(kind, kind)}")


def load_model(path: str | Path, cfg: FloorConfig | None = None, kind: str | None = None) -> LoadedModel:
    """Load a VDN or CB model directory; with ``cfg``, also check that it fits that floor; with ``kind``,
    that it is that kind of model."""
    path = Path(path)
    manifest = read_manifest(path)
    if kind is not None:
        check_kind(manifest, kind, path)
    if manifest.kind == "group-specific":
        raise ModelError(f"{path} holds one model per group; load it with load_group_specific")
    if cfg is not None:
        check_fits(manifest, cfg, str(path))
    net: torch.nn.Module
    if manifest.kind == "vdn":
        net = SharedQNet(manifest.net)
    else:
        net = BanditNet(manifest.net, manifest.n_groups or len(manifest.groups))
    state = _load_weights(path)
    try:
        net.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        first = str(exc).splitlines()[0]
        raise ModelError(f"{path / WEIGHTS} does not match the network in the manifest ({first})") from None
    net.eval()
    return LoadedModel(path, manifest, net)


def load_group_specific(path: str | Path,
                        cfg: FloorConfig | None = None) -> tuple[Manifest, dict[int, LoadedModel]]:
    """A directory of one VDN model per group: {group (0-based): model}."""
    path = Path(path)
    manifest = read_manifest(path)
    check_kind(manifest, "group-specific", path)
    members = {}
    for g_str, sub in manifest.members.items():
        members[int(g_str)] = load_model(path / sub, cfg)
    return manifest, members
