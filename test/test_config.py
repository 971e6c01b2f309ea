import pytest
import yaml

from sim_node.config import ConfigError, load_scenario


def _write(tmp_path, mutate):
    data = yaml.safe_load(open(load_scenario("simplified").source))
    mutate(data)
    p = tmp_path / "scenario.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_presets_load(simplified, large_scale):
    assert simplified.config.floor.n_chutes == 10 and large_scale.config.floor.n_chutes == 187
    assert simplified.config.digest() != large_scale.config.digest()


@pytest.mark.parametrize(
    "mutate, words",
    [
        (lambda d: d["floor"].update(n_chutes=0), ["floor.n_chutes", ">= 1"]),
        (lambda d: d["floor"].update(n_chutes="ten"), ["floor.n_chutes", "'ten'"]),
        (lambda d: d["floor"].update(chutes_per_hour=3), ["unknown field", "chutes_per_hour"]),
        (lambda d: d["floor"].pop("action_max"), ["missing field", "floor.action_max"]),
        (lambda d: d["induction"].update(kind="poisson"), ["induction.kind"]),
        (lambda d: d["induction"].update(volume_mode="per_day"), ["per_step"]),
        (lambda d: d["induction"]["normal_groups"].update(sigma=-1), ["sigma"]),
    ],
)
def test_bad_scenarios_name_the_file_and_field(tmp_path, mutate, words):
    p = _write(tmp_path, mutate)
    with pytest.raises(ConfigError) as exc:
        load_scenario(p)
    msg = str(exc.value)
    assert str(p) in msg
    for w in words:
        assert w in msg


def test_unreadable_inputs(tmp_path):
    with pytest.raises(ConfigError, match="not a preset"):
        load_scenario(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("floor: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_scenario(bad)
    lst = tmp_path / "list.yaml"
    lst.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="expected a mapping"):
        load_scenario(lst)
