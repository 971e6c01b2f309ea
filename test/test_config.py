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
        # YAML's true is a bool, and a bool is no number (Python's bool is an int: dacite took it as 1)
        (lambda d: d["floor"].update(n_chutes=True), ["field 'floor.n_chutes' should be int, got True"]),
        (lambda d: d["floor"].update(step_minutes=False), ["field 'floor.step_minutes' should be float, got False"]),
        (lambda d: d["floor"].update(vehicle_capacity=True),  # int | None
         ["floor.vehicle_capacity", "got True"]),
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


def test_a_key_given_twice_is_an_error_naming_the_key_and_both_lines(tmp_path):
    """yaml.safe_load keeps the last of two equal keys without a word; every YAML the project reads refuses it."""
    text = open(load_scenario("simplified").source).read()
    dup = tmp_path / "dup.yaml"
    dup.write_text(text.replace("  n_chutes: 10\n", "  n_chutes: 10\n  n_chutes: 12\n"))
    first = text.splitlines().index("  n_chutes: 10") + 1
    with pytest.raises(ConfigError) as exc:
        load_scenario(dup)
    assert str(exc.value) == (f"{dup}: not valid YAML at line {first + 1}, column 3: key 'n_chutes' is given twice "
                              f"(first on line {first}); give each key once")


def test_a_yaml_error_is_one_line_with_its_line_and_column(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("floor: [n_chutes: 10\nname: x\n")
    with pytest.raises(ConfigError) as exc:
        load_scenario(bad)
    assert "\n" not in str(exc.value) and str(exc.value).startswith(f"{bad}: not valid YAML at line ")


def test_merge_keys_may_repeat_what_they_merge():
    from sim_node.config import parse_yaml

    assert parse_yaml("a: &x {p: 1, q: 2}\nb:\n  <<: *x\n  p: 3\n", "m.yaml")["b"] == {"p": 3, "q": 2}
