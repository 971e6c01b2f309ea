"""A model directory carries (or names) its training groups and caches its shift monitor's calibration (issue 11)."""

import json
import shutil

import numpy as np
import pytest

from chute_mapper.learning.manifest import ModelError
from chute_mapper.learning.model_io import resolve_model
from chute_mapper.learning.monitor_io import (
    CALIBRATION_FILE,
    GROUPS_FILE,
    GROUPS_KEY,
    attach_groups,
    calibrate_model,
    load_calibration,
    load_monitor,
    model_groups,
    save_calibration,
    save_groups,
)
from chute_mapper.mapping.shift import ShiftGroups, calibrate
from sim_node.induction import GroupSet


@pytest.fixture
def model(tmp_path):
    """A copy of the shipped simplified model, to change."""
    out = tmp_path / "model"
    shutil.copytree(resolve_model("default", "simplified"), out)
    return out


def _edit_manifest(path, change):
    data = json.loads((path / "manifest.json").read_text())
    change(data)
    (path / "manifest.json").write_text(json.dumps(data))


def _reversed(groups: GroupSet) -> GroupSet:
    return GroupSet(groups.distributions[::-1], groups.labels[::-1])


def test_a_scenario_model_monitors_its_scenarios_groups(simplified, large_scale):
    for sc in (simplified, large_scale):
        got = model_groups(resolve_model("default", sc.name), sc.config.floor)
        assert got.digest() == ShiftGroups.of(sc.groups).digest() and got.labels == tuple(sc.groups.labels)


def test_a_model_whose_scenario_digest_does_not_match_is_refused(model):
    _edit_manifest(model, lambda d: d["scenario"].update(digest="0123456789abcdef"))
    with pytest.raises(ModelError, match=r"manifest.json: trained on scenario 'simplified' digest 0123456789abcdef, "
                                         r"but 'simplified' here has digest [0-9a-f]{16}"):
        model_groups(model)


def test_a_model_of_another_floor_is_refused(large_scale):
    with pytest.raises(ModelError, match="its groups are 10 steps x 20 destinations, the floor is 132 x 120"):
        model_groups(resolve_model("default", "simplified"), large_scale.config.floor)


def test_training_groups_are_the_monitored_set(model, simplified):
    _edit_manifest(model, lambda d: d.update(training_groups=[2, 5]))
    got = model_groups(model)
    assert got.labels == ("mu=-3", "mu=0")
    np.testing.assert_array_equal(got.expected, ShiftGroups.of(simplified.groups).expected[[1, 4]])
    _edit_manifest(model, lambda d: d.update(training_groups=[0, 5]))
    with pytest.raises(ModelError, match=r"'training_groups' is \[0, 5\], expected group numbers 1..9"):
        model_groups(model)


def test_a_model_trained_from_bags_carries_its_groups(model, simplified):
    _edit_manifest(model, lambda d: d["training"].update(from_bags={"path": "bags/x", "days": 3}))
    with pytest.raises(ModelError, match="trained from bags .*bags/x.* carries no groups.safetensors.*"
                                         "--groups-from-bags"):
        model_groups(model)
    groups = _reversed(simplified.groups)
    entry = attach_groups(model, groups)
    assert (model / GROUPS_FILE).is_file() and entry["labels"] == groups.labels and entry["mode"] == "per_step"
    got = model_groups(model, simplified.config.floor)
    assert got.digest() == ShiftGroups.of(groups).digest() == entry["digest"]
    manifest = json.loads((model / "manifest.json").read_text())
    assert manifest[GROUPS_KEY] == entry and manifest["training"]["from_bags"]["path"] == "bags/x"  # the rest is kept


def test_a_changed_groups_file_is_refused(model, simplified):
    attach_groups(model, simplified.groups)
    save_groups(model / "elsewhere", _reversed(simplified.groups))
    shutil.copy(model / "elsewhere" / GROUPS_FILE, model / GROUPS_FILE)
    with pytest.raises(ModelError, match=r"groups.safetensors holds groups of digest [0-9a-f]+, the manifest's "
                                         r"'shift_groups' says"):
        model_groups(model)
    (model / GROUPS_FILE).write_bytes(b"not safetensors")
    with pytest.raises(ModelError, match="groups.safetensors cannot be read as the model's groups"):
        model_groups(model)


def test_calibration_is_cached_in_the_model_directory(model, simplified):
    (model / CALIBRATION_FILE).unlink(missing_ok=True)
    with pytest.raises(ModelError, match=f"{CALIBRATION_FILE} is missing.*chute-mapper shift-calibrate --model"):
        load_monitor(model)
    cal = calibrate_model(model, alpha=0.05, days=200)
    back = load_calibration(model)
    assert back.threshold == cal.threshold and back.groups_digest == cal.groups_digest
    assert load_monitor(model, simplified.config.floor).calibration.threshold == cal.threshold
    (model / CALIBRATION_FILE).write_text("{")
    with pytest.raises(ModelError, match="shift_calibration.json is not valid JSON"):
        load_calibration(model)


def test_a_calibration_for_other_groups_is_refused(model, simplified):
    other = calibrate(ShiftGroups.of(_reversed(simplified.groups)), alpha=0.1, days=100)
    save_calibration(model, other)
    with pytest.raises(ModelError, match="was made for groups [0-9a-f]+, the model's groups are [0-9a-f]+: run "
                                         "chute-mapper shift-calibrate"):
        load_monitor(model)


def test_attaching_groups_drops_a_calibration_made_for_others(model, simplified):
    save_calibration(model, calibrate(ShiftGroups.of(simplified.groups), alpha=0.1, days=100))
    attach_groups(model, _reversed(simplified.groups))
    assert not (model / CALIBRATION_FILE).exists()


def test_the_shipped_models_carry_calibrations_for_their_groups(simplified, large_scale):
    for sc in (simplified, large_scale):
        m = load_monitor(resolve_model("default", sc.name), sc.config.floor)
        assert m.calibration.alpha == 0.01 and m.calibration.days >= 2000 and m.calibration.plan.day_noise == 0
