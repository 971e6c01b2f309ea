"""What a model directory says about the groups it was trained on, and its shift monitor's calibration (issue 11).

The shift monitor (mapping/shift.py) tests today's induction against the model's own training groups:

* a model trained on a scenario names them: the manifest's ``scenario`` (name and config digest) and
  ``training_groups`` (1-based; all groups when absent). They are rebuilt from the scenario, and refused
  when its digest is not the manifest's (the scenario changed since the model was trained);
* a model trained from bags (``training.from_bags``) learned its groups from the recorded days: it carries them,
  ``groups.safetensors`` (tensor ``probs``, float64 (G, T, D), ``InductionDistribution.probs`` per group) with a
  manifest entry ``shift_groups`` (file, volume mode, volume, labels and the ``ShiftGroups.digest`` of the
  table). ``save_groups`` writes both parts; ``attach_groups`` adds them to a finished model.

The calibration (``Calibration``, made by ``chute-mapper shift-calibrate --model DIR``) is cached next to the
weights as ``shift_calibration.json``; it names the groups' digest, so a calibration for other groups is refused.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
from safetensors import SafetensorError
from safetensors.numpy import load_file, save_file

from chute_mapper.learning.manifest import Manifest, ModelError
from chute_mapper.learning.model_io import MANIFEST, read_manifest, save_manifest
from chute_mapper.mapping.shift import Calibration, InSetDays, ShiftGroups, ShiftInputError, ShiftMonitor, calibrate
from sim_node.config import ConfigError, FloorConfig
from sim_node.induction import GroupSet
from sim_node.scenario import Scenario

GROUPS_FILE = "groups.safetensors"
GROUPS_KEY = "shift_groups"  # the manifest's entry for GROUPS_FILE
CALIBRATION_FILE = "shift_calibration.json"


def _calibrate_hint(path: Path) -> str:
    return f"chute-mapper shift-calibrate --model {path}"


# ---------------------------------------------------------------------------------------------- groups
def save_groups(path: str | Path, groups: GroupSet) -> dict[str, Any]:
    """Write ``groups`` as ``path/groups.safetensors``; return the manifest entry (``manifest["shift_groups"]``)
    that names it. A trainer calls this before writing the manifest of a model trained from bags."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    probs = np.ascontiguousarray(groups.probs(), dtype=np.float64)
    save_file({"probs": probs}, str(path / GROUPS_FILE))
    sg = ShiftGroups.from_probs(probs, groups.volume, groups.mode, groups.labels)
    return {"file": GROUPS_FILE, "mode": groups.mode, "volume": int(groups.volume), "labels": list(groups.labels),
            "digest": sg.digest()}


def attach_groups(path: str | Path, groups: GroupSet) -> dict[str, Any]:
    """Add ``groups`` to a finished model directory: the file and its manifest entry (the manifest is rewritten
    with everything else in it kept). Any shift calibration there was made for other groups: it is removed."""
    path = Path(path)
    read_manifest(path)  # a model directory, with a manifest the reader accepts
    data = json.loads((path / MANIFEST).read_text())
    data[GROUPS_KEY] = save_groups(path, groups)
    save_manifest(path, data)
    (path / CALIBRATION_FILE).unlink(missing_ok=True)
    return data[GROUPS_KEY]


def _stored_groups(path: Path, entry: Any) -> ShiftGroups:
    where = f"{path / MANIFEST}: '{GROUPS_KEY}'"
    if not isinstance(entry, dict) or not {"file", "mode", "volume", "labels", "digest"} <= set(entry):
        raise ModelError(f"{where} must hold file, mode, volume, labels and digest, got {entry!r:.200}")
    file = path / str(entry["file"])
    try:
        probs = load_file(str(file))["probs"]
    except (SafetensorError, OSError, KeyError, ValueError) as exc:
        raise ModelError(f"{file} cannot be read as the model's groups (a safetensors file with 'probs'): "
                         f"{exc}") from None
    try:
        sg = ShiftGroups.from_probs(probs, int(entry["volume"]), entry["mode"], [str(x) for x in entry["labels"]])
    except (ShiftInputError, TypeError, ValueError) as exc:
        raise ModelError(f"{file}: {exc}") from None
    if sg.digest() != entry["digest"]:
        raise ModelError(f"{file} holds groups of digest {sg.digest()}, the manifest's '{GROUPS_KEY}' says "
                         f"{entry['digest']}: the file was changed or belongs to another model")
    return sg


def _scenario_groups(path: Path, m: Manifest) -> ShiftGroups:
    if m.training.extra.get("from_bags"):
        raise ModelError(f"{path} was trained from bags ({m.training.extra['from_bags'].get('path')}) and carries "
                         f"no {GROUPS_FILE}, so the groups it was trained on are unknown; add them with "
                         f"chute-mapper shift-calibrate --model {path} --groups-from-bags BAGS")
    try:
        scenario = Scenario.load(m.scenario_name)
    except ConfigError as exc:
        raise ModelError(f"{path}: the scenario it was trained on, '{m.scenario_name}', cannot be loaded "
                         f"({exc})") from None
    digest = scenario.config.digest()
    if m.scenario_digest != digest:
        raise ModelError(f"{path / MANIFEST}: trained on scenario '{m.scenario_name}' digest {m.scenario_digest}, "
                         f"but '{m.scenario_name}' here has digest {digest}: its groups are not the ones the model "
                         "was trained on")
    if m.groups and list(m.groups) != list(scenario.groups.labels):
        raise ModelError(f"{path / MANIFEST}: groups {list(m.groups)[:3]}... are not scenario '{m.scenario_name}''s "
                         f"{list(scenario.groups.labels)[:3]}...")
    return ShiftGroups.of(scenario.groups)


def _training_subset(path: Path, m: Manifest, sg: ShiftGroups) -> ShiftGroups:
    chosen = m.extra.get("training_groups")
    if chosen is None or list(chosen) == list(range(1, sg.shape[0] + 1)):
        return sg
    if not isinstance(chosen, list) or not chosen or not all(isinstance(g, int) and 1 <= g <= sg.shape[0]
                                                             for g in chosen):
        raise ModelError(f"{path / MANIFEST}: 'training_groups' is {chosen!r}, expected group numbers "
                         f"1..{sg.shape[0]}")
    idx = [g - 1 for g in chosen]
    return ShiftGroups(sg.expected[idx], sg.mode, tuple(sg.labels[i] for i in idx))


def model_groups(path: str | Path, cfg: FloorConfig | None = None) -> ShiftGroups:
    """The groups the model at ``path`` was trained on (module docstring); with ``cfg``, checked to fit that floor.
    ModelError names the file and what does not match."""
    path = Path(path)
    m = read_manifest(path)
    entry = m.extra.get(GROUPS_KEY)
    sg = _stored_groups(path, entry) if entry is not None else _scenario_groups(path, m)
    sg = _training_subset(path, m, sg)
    _, T, D = sg.shape
    if cfg is not None and (T, D) != (cfg.n_steps, cfg.n_destinations):
        raise ModelError(f"{path}: its groups are {T} steps x {D} destinations, the floor is {cfg.n_steps} x "
                         f"{cfg.n_destinations}")
    return sg


# ---------------------------------------------------------------------------------------------- calibration
def save_calibration(path: str | Path, cal: Calibration) -> Path:
    out = Path(path) / CALIBRATION_FILE
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(json.dumps(cal.to_dict(), indent=1) + "\n")
    os.replace(tmp, out)
    return out


def load_calibration(path: str | Path) -> Calibration:
    """The calibration cached in the model directory ``path``; ModelError when it is missing or unreadable."""
    file = Path(path) / CALIBRATION_FILE
    if not file.is_file():
        raise ModelError(f"{file} is missing: the model's shift monitor is not calibrated; run "
                         f"{_calibrate_hint(Path(path))}")
    try:
        data = json.loads(file.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelError(f"{file} is not valid JSON ({exc})") from None
    return Calibration.from_dict(data, str(file))


def calibrate_model(path: str | Path, alpha: float = 0.01, days: int = 2000,
                    plan: InSetDays | None = None) -> Calibration:
    """Calibrate the model's shift monitor on simulated in-set days of its groups and cache it in the directory."""
    cal = calibrate(model_groups(path), alpha=alpha, days=days, plan=plan)
    save_calibration(path, cal)
    return cal


def load_monitor(path: str | Path, cfg: FloorConfig | None = None) -> ShiftMonitor:
    """The model's shift monitor: its groups and its cached calibration (ModelError when either is wrong)."""
    path = Path(path)
    groups = model_groups(path, cfg)
    cal = load_calibration(path)
    if cal.groups_digest != groups.digest() or cal.n_steps != groups.shape[1]:
        raise ModelError(f"{path / CALIBRATION_FILE} was made for groups {cal.groups_digest}, the model's groups are "
                         f"{groups.digest()}: run {_calibrate_hint(path)} again")
    return ShiftMonitor(groups, cal)
