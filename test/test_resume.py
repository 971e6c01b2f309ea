"""A training run that stops resumes from its last checkpoint and ends with the same model as one that never
stopped (byte for byte: every generator, the buffer, the optimiser and the selection state are restored)."""

import csv

import pytest

from chute_mapper.cli import main
from chute_mapper.learning.model_io import read_manifest
from chute_mapper.learning.training.config import default_train_config
from chute_mapper.learning.training.resume import CHECKPOINT, save_checkpoint
from chute_mapper.learning.training.train import TrainJob, run_job
from sim_node.config import ConfigError
from training_helpers import Stop, resumable_run


def _cfg(**kw):
    base = dict(episodes=6, learning_starts=20, eval_every=2, checkpoint_every=2, select="worst", buffer_size=500)
    return default_train_config("simplified").with_overrides(**{**base, **kw})


def _weights(net):
    return {k: v.numpy().tobytes() for k, v in net.state_dict().items()}


def _curves(path):
    with open(path) as fh:
        return [{k: v for k, v in row.items() if k != "wall_s"} for row in csv.DictReader(fh)]


def test_a_stopped_run_resumes_to_the_same_model_and_curves(tmp_path, simplified):
    cfg = _cfg()
    whole = resumable_run(simplified, cfg, tmp_path / "whole")
    with pytest.raises(Stop):
        resumable_run(simplified, cfg, tmp_path / "parts", stop_at=5)  # stops in episode 6, after the checkpoint at 4
    assert (tmp_path / "parts" / CHECKPOINT / "state.safetensors").is_file()
    resumed = resumable_run(simplified, cfg, tmp_path / "parts")
    assert _weights(resumed.net) == _weights(whole.net)
    assert resumed.selected_episode == whole.selected_episode and resumed.updates == whole.updates > 0
    assert resumed.env_steps == whole.env_steps
    assert _curves(tmp_path / "parts" / "curves.csv") == _curves(tmp_path / "whole" / "curves.csv")


def test_a_checkpoint_of_another_run_is_refused(tmp_path, simplified):
    with pytest.raises(Stop):
        resumable_run(simplified, _cfg(), tmp_path, stop_at=3)
    with pytest.raises(ConfigError, match="another training run .*setting lr"):
        resumable_run(simplified, _cfg(lr=1e-2), tmp_path)


def test_a_checkpoint_written_before_a_setting_existed_resumes_when_it_is_at_its_default(tmp_path, simplified):
    """A setting added to TrainConfig later (here: demonstrator), at its default, changes nothing: the run resumes.
    The same setting away from its default is another run."""
    import json

    from chute_mapper.learning.training.resume import identity_difference

    with pytest.raises(Stop):
        resumable_run(simplified, _cfg(), tmp_path, stop_at=5)
    state = tmp_path / CHECKPOINT / "state.json"
    meta = json.loads(state.read_text())
    del meta["identity"]["config"]["demonstrator"]
    state.write_text(json.dumps(meta))
    whole = resumable_run(simplified, _cfg(), tmp_path / "whole")
    resumed = resumable_run(simplified, _cfg(), tmp_path)
    assert _weights(resumed.net) == _weights(whole.net)
    now = {**meta["identity"], "config": {**meta["identity"]["config"], "demonstrator": "tuned_induction"}}
    assert "setting demonstrator" in identity_difference(meta["identity"], now)
    assert "seed" in identity_difference(meta["identity"], {**meta["identity"], "seed": 99})


def test_a_kill_while_writing_leaves_the_previous_checkpoint(tmp_path, simplified, monkeypatch):
    with pytest.raises(Stop):
        resumable_run(simplified, _cfg(), tmp_path, stop_at=3)  # checkpoint after episode 2
    before = (tmp_path / CHECKPOINT / "state.json").read_text()

    def dies(*args, **kw):
        raise Stop

    monkeypatch.setattr("chute_mapper.learning.training.resume.save_file", dies)
    with pytest.raises(Stop):
        resumable_run(simplified, _cfg(), tmp_path)  # the next checkpoint (after episode 4) dies while writing
    assert (tmp_path / CHECKPOINT / "state.json").read_text() == before
    assert save_checkpoint.__module__.endswith("resume")


def test_train_refuses_a_finished_model_without_force_and_resumes_group_members(tmp_path, capsys, simplified):
    args = ["train", "--algo", "group-marl", "--scenario", "simplified", "--groups", "1,2", "--episodes", "2",
            "--no-progress", "--summary-days", "0", "--out", str(tmp_path / "gm")]
    assert main(args) == 0
    first = (tmp_path / "gm" / "group_01" / "weights.safetensors").stat().st_mtime_ns
    assert main(args) == 2 and "already holds a finished model" in capsys.readouterr().err
    (tmp_path / "gm" / "manifest.json").unlink()  # as if stopped while training the second member
    (tmp_path / "gm" / "group_02" / "manifest.json").unlink()
    assert main(args) == 0
    assert (tmp_path / "gm" / "group_01" / "weights.safetensors").stat().st_mtime_ns == first  # reused
    assert read_manifest(tmp_path / "gm").members == {"0": "group_01", "1": "group_02"}
    assert main([*args, "--force"]) == 0
    assert (tmp_path / "gm" / "group_01" / "weights.safetensors").stat().st_mtime_ns != first
    assert not list((tmp_path / "gm").glob(f"**/{CHECKPOINT}"))  # a finished run keeps no checkpoint


def test_run_job_removes_the_checkpoint_of_a_finished_run(tmp_path, simplified):
    job = TrainJob("marl", simplified, _cfg(episodes=4), 1, tmp_path / "m", groups=[0], summary_days=0,
                   progress=False)
    run_job(job)
    assert not (tmp_path / "m" / CHECKPOINT).exists() and (tmp_path / "m" / "weights.safetensors").is_file()
