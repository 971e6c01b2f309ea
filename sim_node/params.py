"""Node parameters, ROS-free: each one's default, description, whether only its start-up value counts, and the
check that rejects a bad value with a reason naming the parameter and the value.

``sim_node.node_runtime.parameters`` turns a table of ``Param`` into ROS parameter descriptors and an
on-set-parameters callback that calls ``rejection`` (at declaration, for the start-up values from a params file or
``-p``, and for every later ``set_parameters`` call), so what a node accepts is decided, and unit-tested, here.
The simulator's table is ``SIM_PARAMS``; the mapper's and the recorder's are in ``chute_mapper/ros/params.py``.
"""

from __future__ import annotations

import datetime as dt
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

from sim_node.config import DEFAULT_SCENARIO, PRESETS
from sim_node.errors import InputError

Check = Callable[[Any], "str | None"]  # what the value must be, or None when it is allowed


class ParameterError(InputError):
    """A node parameter has a value the node cannot use; the message names the parameter and the value."""


@dataclass(frozen=True)
class Param:
    default: Any
    description: str
    read_only: bool = True  # only the start-up value counts: setting it later is refused
    check: Check | None = None
    constraints: str = ""  # shown by ``ros2 param describe`` (additional_constraints)


# ------------------------------------------------------------------------------------------ checks
def one_of(*choices: str) -> Check:
    return lambda v: None if v in choices else f"must be one of {', '.join(choices)}"


def at_least(low: float) -> Check:
    return lambda v: None if v >= low else f"must be >= {low:g}"


def positive(v) -> str | None:
    return None if v > 0 else "must be > 0"


def directory_path(v) -> str | None:
    """A directory to write into, new or existing ("" leaves the choice to the program): nothing on its way may be
    a file, and the nearest existing folder must be writable."""
    if v == "":
        return None
    for q in (Path(v), *Path(v).parents):
        if q.exists():
            if not q.is_dir():
                return f"{q} exists and is not a directory" if q == Path(v) else f"{q} is a file, not a folder"
            return None if os.access(q, os.W_OK | os.X_OK) else f"{q} is not writable"
    return None


def iso_date(v) -> str | None:
    try:
        dt.date.fromisoformat(v)
    except (TypeError, ValueError):
        return "must be an ISO date (YYYY-MM-DD)"
    return None


def iso_dates(v) -> str | None:
    bad = [d for d in v if d and iso_date(d)]
    return f"must hold ISO dates (YYYY-MM-DD); {bad[0]!r} is not one" if bad else None


def scenario_name(v) -> str | None:
    if v in PRESETS or Path(v).is_file():
        return None
    return f"must be a preset ({', '.join(PRESETS)}) or a scenario YAML file"


def node_names(v) -> str | None:
    """ROS node names: ``recorder`` (in the node's namespace) or fully qualified ``/site1/recorder``."""
    for name in (n for n in v if n):
        base = name.rstrip("/").rsplit("/", 1)[-1]
        if not base or not (base[0].isalpha() or base[0] == "_") or not all(c.isalnum() or c == "_" for c in base):
            return f"must hold node names (letters, digits, _; optionally /namespace/ first); {name!r} is not one"
    return None


# ------------------------------------------------------------------------------------------ decisions
def rejection(specs: Mapping[str, Param], name: str, value: Any, at_startup: bool = True) -> str | None:
    """Why ``name`` cannot take ``value`` (one line naming both), or None when it can.

    ``at_startup``: the value comes with the node's start (params file, ``-p``); later, a read-only parameter
    refuses every value. Names not in ``specs`` (``use_sim_time``) are not this table's to judge."""
    spec = specs.get(name)
    if spec is None:
        return None
    if not at_startup and spec.read_only:
        return (f"parameter {name} is read-only: only its start-up value counts "
                f"(restart the node with -p {name}:=...)")
    if spec.check is None:
        return None
    try:
        why = spec.check(value)
    except TypeError:
        why = f"must be of the type of its default ({type(spec.default).__name__})"
    return None if why is None else f"parameter {name} = {value!r}: {why}"


def defaults(specs: Mapping[str, Param]) -> dict[str, Any]:
    return {k: s.default for k, s in specs.items()}


# ------------------------------------------------------------------------------------------ the simulator's
SIM_PARAMS: dict[str, Param] = {
    "scenario": Param(DEFAULT_SCENARIO, "scenario preset (simplified, large_scale) or scenario YAML file",
                      check=scenario_name),
    "group": Param(1, "induction group, numbered from 1 (source group)", check=at_least(1)),
    "source": Param("group", "group: sample each day from the group's distribution; history: replay history days",
                    check=one_of("group", "history")),
    "induction": Param("", "source group: empty draws each day from the group; the name of an out-of-set distribution "
                       "of the scenario's history (Y5 w01-13, Y5 w14-26, Y5 w27-39, Y5 w40-52: the history one year "
                       "further on) draws every day from it instead, outside the model's training set"),
    "history_dates": Param([""], "source history: ISO dates of synthetic-history days, one per simulated day",
                           check=iso_dates),
    "seed": Param(0, "seed of the day sampler", check=at_least(0)),
    "days": Param(0, "days to run at start-up; 0 waits for sim/start_day", check=at_least(0)),
    "mode": Param("lockstep", "lockstep: wait for each answer; realtime: one step every step_period_s",
                  check=one_of("lockstep", "realtime")),
    "assignment_timeout_s": Param(2.0, "lockstep: seconds to wait for each answer (announced in floor/info)",
                                  check=positive, constraints="> 0"),
    "step_period_s": Param(1.0, "realtime: seconds of wall time per step (announced in floor/info)",
                           check=positive, constraints="> 0"),
    "fallback": Param("reactive", "what a step without a usable answer applies: reactive or none",
                      check=one_of("reactive", "none")),
    "start_date": Param("2025-01-06", "date of day 0 (source group)", check=iso_date),
    "wait_for_mapper_s": Param(10.0, "seconds to wait for a mapper before a lockstep day; takes effect at once",
                               read_only=False, check=at_least(0), constraints=">= 0"),
    "wait_for_subscribers": Param([""], "node names (besides the mapper) that must subscribe to floor/state before "
                                  "a day starts, e.g. recorder; takes effect from the next day",
                                  read_only=False, check=node_names),
    "wait_for_subscribers_s": Param(10.0, "seconds to wait for wait_for_subscribers before a day; takes effect at "
                                    "once", read_only=False, check=at_least(0), constraints=">= 0"),
    "exit_when_done": Param(False, "exit after the days given by days", read_only=False),
}
