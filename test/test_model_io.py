import json
import shutil
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file, save_file

from chute_mapper.learning.learned_policy import VDNPolicy, load_policy
from chute_mapper.learning.model_io import (
    ModelError,
    floor_signature,
    load_group_specific,
    load_model,
    read_manifest,
    resolve_model,
    save_manifest,
    save_model,
)
from chute_mapper.learning.qnet import NetShape, SharedQNet
from sim_node.floor import FEATURE_NAMES


def _save(tmp_path, cfg, **manifest):
    shape = NetShape(cfg.n_destinations, len(FEATURE_NAMES), cfg.action_max + 1, 4, (8,))
    net = SharedQNet(shape)
    base = {"kind": "vdn", "name": "t", "scenario": {"name": "x"}, "floor": floor_signature(cfg),
            "net": shape.to_dict()}
    base.update(manifest)
    return save_model(tmp_path / "model", net, base), net


def test_round_trip_loads_the_same_weights(tmp_path, simplified):
    cfg = simplified.config.floor
    path, net = _save(tmp_path, cfg)
    m = load_model(path, cfg)
    for k, v in net.state_dict().items():
        assert torch.equal(v, m.net.state_dict()[k])
    assert (path / "weights.safetensors").read_bytes()[:8] != b"\x80\x04\x95"  # not a pickle
    pol = load_policy(path, cfg)
    assert isinstance(pol, VDNPolicy)
    obs = simplified.floor().reset(0, 0)
    a = pol.act(obs)
    assert a.sum() <= obs.budget


def test_a_model_for_another_floor_is_refused_naming_both_sides(tmp_path, simplified, large_scale):
    path, _ = _save(tmp_path, simplified.config.floor)
    with pytest.raises(ModelError) as exc:
        load_model(path, large_scale.config.floor)
    msg = str(exc.value)
    assert "20 agents" in msg and "has 120" in msg and "0..1" in msg and "0..10" in msg


def test_changed_observation_layout_is_refused(tmp_path, simplified):
    cfg = simplified.config.floor
    sig = floor_signature(cfg)
    sig["observation"] = sig["observation"][:-1]
    path, _ = _save(tmp_path, cfg, floor=sig)
    with pytest.raises(ModelError, match="observation layout"):
        load_model(path, cfg)


def test_missing_and_corrupt_files_get_clear_errors(tmp_path, simplified):
    cfg = simplified.config.floor
    with pytest.raises(ModelError, match="does not exist"):
        load_model(tmp_path / "nowhere", cfg)
    path, _ = _save(tmp_path, cfg)
    (path / "weights.safetensors").write_bytes(b"garbage" * 10)
    with pytest.raises(ModelError, match="cannot be read as safetensors"):
        load_model(path, cfg)
    (path / "weights.safetensors").unlink()
    with pytest.raises(ModelError, match="weights.safetensors is missing"):
        load_model(path, cfg)
    (path / "manifest.json").write_text("{not json")
    with pytest.raises(ModelError, match="not valid JSON"):
        read_manifest(path)
    (path / "manifest.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(ModelError, match="'format'"):
        read_manifest(path)
    (path / "manifest.json").unlink()
    with pytest.raises(ModelError, match="manifest.json is missing"):
        read_manifest(path)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), float("-inf")])
def test_a_model_with_non_finite_weights_is_refused_at_load_naming_file_and_tensor(tmp_path, simplified, bad):
    """The shipped simplified model, copied, with one weight made NaN or infinite: it must not load (it would
    announce itself ready and then fail at the first state)."""
    path = tmp_path / "model"
    shutil.copytree(resolve_model("default", "simplified"), path)
    weights = path / "weights.safetensors"
    tensors = load_file(str(weights))
    name = sorted(k for k, v in tensors.items() if v.is_floating_point())[-1]
    tensors[name].view(-1)[1] = bad
    save_file(tensors, str(weights))
    with pytest.raises(ModelError) as exc:
        load_model(path, simplified.config.floor)
    assert str(weights) in str(exc.value) and f"tensor '{name}'" in str(exc.value)
    assert "1 non-finite value(s)" in str(exc.value)
    with pytest.raises(ModelError, match="non-finite"):
        VDNPolicy.load(path, simplified.config.floor)  # what the mapper loads


def test_weights_that_do_not_match_the_manifest_are_refused(tmp_path, simplified):
    cfg = simplified.config.floor
    path, _ = _save(tmp_path, cfg)
    m = json.loads((path / "manifest.json").read_text())
    m["net"]["hidden"] = [16]
    (path / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ModelError, match="does not match the network"):
        load_model(path, cfg)


def test_load_model_checks_the_kind_and_a_weightless_manifest_is_a_model_directory(tmp_path, simplified):
    cfg = simplified.config.floor
    path, _ = _save(tmp_path, cfg)
    assert load_model(path, cfg, kind="vdn").manifest.kind == "vdn"
    with pytest.raises(ModelError, match="is a 'vdn' model, not a Q_CB predictor"):
        load_model(path, cfg, kind="cb")
    top = {"kind": "group-specific", "name": "gs", "scenario": {"name": "x"}, "floor": floor_signature(cfg),
           "members": {"0": "model"}}
    save_manifest(tmp_path, top)
    text = (tmp_path / "manifest.json").read_text()
    assert text == json.dumps({"format": "chute_mapper.model/1", **top}, indent=2) + "\n"
    manifest, members = load_group_specific(tmp_path, cfg)
    assert manifest.name == "gs" and set(members) == {0}
    with pytest.raises(ModelError, match="not a set of group-specific models"):
        load_group_specific(path, cfg)
    with pytest.raises(ModelError, match="one model per group"):
        load_model(tmp_path, cfg)


def test_the_shipped_manifests_read_and_write_back_without_losing_a_field():
    for name in ("simplified", "large_scale"):
        path = resolve_model("default", name)
        data = json.loads((path / "manifest.json").read_text())
        typed = read_manifest(path)
        assert typed.to_dict() == data  # every key kept (order aside)
        assert typed.training.wall_s > 0 and typed.net is not None and typed.floor.n_agents > 0


def test_a_manifest_field_of_the_wrong_type_is_refused_naming_the_field(tmp_path, simplified):
    path, _ = _save(tmp_path, simplified.config.floor)
    data = json.loads((path / "manifest.json").read_text())
    for field, value, words in (("floor", {**data["floor"], "n_agents": "many"}, "'n_agents'"),
                                ("groups", "g1", "'groups'"),
                                ("training", {"wall_s": "long"}, "'wall_s'"), ("net", {"n_agents": 3}, "'net'")):
        bad = {**data, field: value}
        (path / "manifest.json").write_text(json.dumps(bad))
        with pytest.raises(ModelError, match=words):
            read_manifest(path)


def test_a_kill_while_saving_never_pairs_new_weights_with_an_old_manifest(tmp_path, monkeypatch):
    import chute_mapper.learning.model_io as mio
    from chute_mapper.learning.model_io import resolve_model

    model = tmp_path / "m"
    shutil.copytree(resolve_model("default", "simplified"), model)
    loaded = load_model(model)

    def killed(tensors, filename):
        Path(filename).write_bytes(b"half")  # the process dies while writing the weights
        raise KeyboardInterrupt

    monkeypatch.setattr(mio, "save_file", killed)
    with pytest.raises(KeyboardInterrupt):
        mio.save_model(model, loaded.net, {k: v for k, v in json.loads((model / "manifest.json").read_text()).items()
                                           if k not in ("format", "created")})
    with pytest.raises(ModelError, match="not a model directory"):
        load_model(model)
