"""Typed scenario configuration, loaded from YAML.

Every number the simulator uses lives in one of these dataclasses, so a scenario is fully described by
one YAML file (the presets are in ``sim_node/scenarios/``). Loading is strict: an unknown key, a wrong
type or an out-of-range value is a ``ConfigError`` that names the file and the field.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal, TypeVar

import dacite
import yaml

from sim_node.errors import InputError


class ConfigError(InputError):
    """A configuration file or value is invalid; the message names the source and the field."""


T = TypeVar("T")


def from_mapping(cls: type[T], data: Any, source: str) -> T:
    """Build dataclass ``cls`` from a mapping, strictly (unknown keys and wrong types are errors)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a mapping for {cls.__name__}, got {type(data).__name__}")
    try:
        return dacite.from_dict(cls, data, config=dacite.Config(strict=True, cast=[tuple], type_hooks=_NOT_BOOL))
    except dacite.UnexpectedDataError as exc:
        raise ConfigError(f"{source}: unknown field(s) {sorted(exc.keys)} for {cls.__name__}") from None
    except dacite.MissingValueError as exc:
        raise ConfigError(f"{source}: missing field '{exc.field_path}' for {cls.__name__}") from None
    except dacite.WrongTypeError as exc:
        kind = getattr(exc.field_type, "__name__", exc.field_type)
        raise ConfigError(f"{source}: field '{exc.field_path}' should be {kind}, got {exc.value!r}") from None
    except dacite.DaciteError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    except ConfigError as exc:  # raised by a __post_init__ check
        raise ConfigError(f"{source}: {exc}") from None


def _not_bool(kind: type) -> Any:
    """A dacite type hook: YAML's ``true`` is a bool, and a bool is no number here (Python's bool is an int)."""
    def hook(value: Any) -> Any:
        if isinstance(value, bool):
            raise dacite.WrongTypeError(field_type=kind, value=value)
        return value

    return hook


_NOT_BOOL = {int: _not_bool(int), float: _not_bool(float)}


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.safe_load``'s loader, but a key given twice in one mapping is an error, not the last one winning."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                line = key_node.start_mark.line + 1
                if isinstance(key, (str, int, float, bool)) and key in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"key '{key}' is given twice (first on line {seen[key]}); give each key once",
                        key_node.start_mark)
                if isinstance(key, (str, int, float, bool)):
                    seen[key] = line
        return super().construct_mapping(node, deep=deep)


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """One line for a YAML error: where (line, column) and what."""
    mark = getattr(exc, "problem_mark", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    what = getattr(exc, "problem", None) or str(exc)
    context = getattr(exc, "context", None)
    return " ".join(f"{where}{what}{f' ({context})' if context else ''}".split())


def parse_yaml(text: str, source: str) -> Any:
    """YAML text strictly: a syntax error or a key given twice is a ConfigError naming ``source`` and the line."""
    try:
        return yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: not valid YAML at {_yaml_problem(exc)}") from None


def load_yaml(path: str | Path) -> Any:
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read ({getattr(exc, 'strerror', None) or exc})") from None
    return parse_yaml(text, str(path))


def _check(cond: bool, message: str) -> None:
    if not cond:
        raise ConfigError(message)


@dataclass(frozen=True)
class DepartureConfig:
    """Outbound vehicle schedule (Section 5.2.1: chutes are released when a departure time comes).

    Each destination gets one period from ``periods_steps`` and a phase, drawn with ``seed``; its vehicle
    leaves at the end of every ``period``-th step after the phase, and always at the end of the day.
    """

    periods_steps: tuple[int, ...]
    seed: int

    def __post_init__(self) -> None:
        _check(len(self.periods_steps) > 0, "departures.periods_steps must not be empty")
        _check(
            all(p >= 1 for p in self.periods_steps),
            f"departures.periods_steps must be >= 1, got {self.periods_steps}",
        )


@dataclass(frozen=True)
class FloorConfig:
    """The physical floor (Fig. 2): chutes, buffers, vehicles and the reward (Sections 3.1, 5.1, 5.2.1)."""

    n_destinations: int
    n_chutes: int
    n_steps: int
    step_minutes: float
    action_max: int
    chute_capacity: int  # packages one eject chute can sort in one step
    vehicle_capacity: int | None  # packages per outbound vehicle; None = infinite (App. C)
    induct_capacity: int | None  # packages the induct stations can put on robots per step; None = unlimited
    recirculation_reenters: bool  # recirculated packages re-enter induction at the next step (Section 5.2.1)
    chute_cost: float  # reward is -recirc_i - chute_cost * a_i (Section 3.1 uses 2; App. C uses 0)
    departures: DepartureConfig | None = None

    def __post_init__(self) -> None:
        for name in ("n_destinations", "n_chutes", "n_steps", "chute_capacity"):
            _check(getattr(self, name) >= 1, f"floor.{name} must be >= 1, got {getattr(self, name)}")
        _check(self.action_max >= 1, f"floor.action_max must be >= 1, got {self.action_max}")
        _check(self.step_minutes > 0, f"floor.step_minutes must be > 0, got {self.step_minutes}")
        _check(self.chute_cost >= 0, f"floor.chute_cost must be >= 0, got {self.chute_cost}")
        if self.vehicle_capacity is not None:
            _check(
                self.vehicle_capacity >= 1,
                f"floor.vehicle_capacity must be >= 1 or null, got {self.vehicle_capacity}",
            )
        if self.induct_capacity is not None:
            _check(self.induct_capacity >= 1, f"floor.induct_capacity must be >= 1 or null, got {self.induct_capacity}")


@dataclass(frozen=True)
class NormalGroupsConfig:
    """App. C: group g draws each package's destination from eq. (14) with N(mu_g, sigma)."""

    means: tuple[float, ...]
    sigma: float

    def __post_init__(self) -> None:
        _check(len(self.means) >= 1, "induction.normal_groups.means must not be empty")
        _check(self.sigma > 0, f"induction.normal_groups.sigma must be > 0, got {self.sigma}")


@dataclass(frozen=True)
class WaveConfig:
    """One time-of-day induction wave: a Gaussian bump over the day (hours since the floor opens)."""

    center_hours: float
    width_hours: float


@dataclass(frozen=True)
class HistoryConfig:
    """Synthetic multi-year induction history (stands in for the confidential data of Section 5.2).

    Daily counts are Multinomial(V, p_day) over (step, destination) cells, with
    log p_day(t, d) = popularity(d, year) + season(d, week) + weekday(d) + noise + log wave_d(t).
    See docs/model.md for the structure and why each term is there.
    """

    first_iso_year: int
    years: int
    groups_per_year: tuple[int, ...]  # Table 3: days grouped by week number, 5/6/5/5 groups
    seed: int
    popularity_sigma: float  # spread of log popularity across destinations (heavy-tailed volumes)
    drift_sigma: float  # year-to-year random walk of each destination's log popularity
    season_amplitude: float  # max amplitude of each destination's yearly cycle (log scale)
    peak_weeks: tuple[int, ...]  # ISO weeks of the peak season
    peak_boost: float  # log boost of residential destinations in peak weeks
    residential_fraction: float
    business_fraction: float
    weekend_factor: float  # multiplier of business destinations' volume on Saturday and Sunday
    day_noise_sigma: float  # day-to-day log noise per destination
    waves: tuple[WaveConfig, ...]
    wave_concentration: float  # Dirichlet concentration of each destination's mix over waves
    wave_drift: float  # yearly shift (hours) of each wave's centre
    base_level: float  # floor of every destination's time profile, relative to its peak

    def __post_init__(self) -> None:
        _check(self.years >= 1, f"induction.history.years must be >= 1, got {self.years}")
        _check(
            len(self.groups_per_year) == self.years,
            f"induction.history.groups_per_year needs one entry per year ({self.years}), got {self.groups_per_year}",
        )
        _check(
            all(1 <= g <= 52 for g in self.groups_per_year),
            f"induction.history.groups_per_year entries must be in 1..52, got {self.groups_per_year}",
        )
        _check(len(self.waves) >= 1, "induction.history.waves must not be empty")
        _check(
            0 <= self.residential_fraction + self.business_fraction <= 1,
            "induction.history: residential_fraction + business_fraction must be in [0, 1]",
        )
        _check(self.weekend_factor > 0, f"induction.history.weekend_factor must be > 0, got {self.weekend_factor}")
        _check(self.wave_concentration > 0, "induction.history.wave_concentration must be > 0")
        _check(0 < self.base_level < 1, f"induction.history.base_level must be in (0, 1), got {self.base_level}")


@dataclass(frozen=True)
class InductionConfig:
    """Section 3.2: multinomial induction with a constant volume.

    ``volume_mode`` ``per_step``: every step has exactly ``volume`` packages (App. C, 1,200 a step);
    ``per_day``: the day has ``volume`` packages over all (step, destination) cells (Section 3.2).
    """

    kind: Literal["normal_groups", "history"]
    volume: int
    volume_mode: Literal["per_step", "per_day"]
    normal_groups: NormalGroupsConfig | None = None
    history: HistoryConfig | None = None

    def __post_init__(self) -> None:
        _check(self.volume >= 1, f"induction.volume must be >= 1, got {self.volume}")
        if self.kind == "normal_groups":
            _check(
                self.normal_groups is not None,
                "induction.kind is normal_groups but induction.normal_groups is missing",
            )
        if self.kind == "history":
            _check(self.history is not None, "induction.kind is history but induction.history is missing")


@dataclass(frozen=True)
class ScenarioConfig:
    name: str
    floor: FloorConfig
    induction: InductionConfig
    description: str = ""
    source: str = field(default="<memory>", compare=False)

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data.pop("source")
        return data

    def digest(self) -> str:
        """Stable hash of the scenario's content (for caches and model manifests)."""
        blob = json.dumps(self.to_dict(), sort_keys=True, default=list).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


PRESETS = ("simplified", "large_scale")
# what `chute-mapper`'s commands and launch_scripts/sim_and_mapper.py run without --scenario (the floor the demo
# and the sim node run), and the help of that option wherever it appears
DEFAULT_SCENARIO = "large_scale"
SCENARIO_HELP = f"floor to run: a preset ({', '.join(PRESETS)}) or a scenario YAML file (default: {DEFAULT_SCENARIO})"


def load_scenario(name_or_path: str | Path) -> ScenarioConfig:
    """Load a preset by name (``simplified``, ``large_scale``) or a scenario YAML file by path."""
    text_name = str(name_or_path)
    if text_name in PRESETS:
        ref = resources.files("sim_node") / "scenarios" / f"{text_name}.yaml"
        with resources.as_file(ref) as path:
            return _load_scenario_file(Path(path))
    path = Path(text_name)
    if not path.exists():
        raise ConfigError(f"unknown scenario '{text_name}': not a preset ({', '.join(PRESETS)}) and no such file")
    return _load_scenario_file(path)


def _load_scenario_file(path: Path) -> ScenarioConfig:
    data = load_yaml(path)
    if isinstance(data, dict):
        data = {**data, "source": str(path)}
    cfg = from_mapping(ScenarioConfig, data, str(path))
    if cfg.induction.kind == "normal_groups" and cfg.induction.volume_mode != "per_step":
        raise ConfigError(f"{path}: induction.volume_mode must be per_step for normal_groups (App. C)")
    return cfg
