"""The mapper's and the recorder's parameters, ROS-free (``sim_node.params.Param``: default, description,
read-only, check); the node runtime declares them and rejects bad values with the reason ``rejection`` gives."""

from __future__ import annotations

from pathlib import Path

from chute_mapper.mapping.allocation import SOLVERS
from chute_mapper.mapping.guard import GUARDS
from sim_node import topics as T
from sim_node.params import Param, at_least, directory_path, one_of

MIN_FLUSH_PERIOD_S = 0.1  # flush_period_s:=0.0 flushed without pause: 75-80 % of a core (issue 13)
SHIPPED_MODEL = "default"  # chute_mapper.learning.model_io.SHIPPED, without importing torch here


def model_spec(v) -> str | None:
    if v == SHIPPED_MODEL or Path(v).is_dir():
        return None
    return f"must be {SHIPPED_MODEL} (the shipped model of the floor's scenario) or a model directory"


def contract_topics(v) -> str | None:
    if not v:
        return "must name at least one topic"
    for name in v:
        try:
            T.contract_topic(name)
        except T.TopicError as exc:
            return f"must hold topics of the contract: {exc}"
    return None


MAPPER_PARAMS: dict[str, Param] = {
    "model": Param(SHIPPED_MODEL, "model directory, or default: the shipped model of the floor's scenario",
                   check=model_spec),
    "solver": Param("dp", "integer program solver: dp or ortools", check=one_of(*SOLVERS)),
    "guard": Param("tuned_induction", "the rule that maps the rest of a day the model's shift monitor flags as "
                   "outside its training set: off (monitor and report only), reactive, tuned_reactive or "
                   "tuned_induction (reactive where the scenario has no tuned knobs for it)", check=one_of(*GUARDS)),
    "torch_threads": Param(1, "threads of the Q' forward pass; takes effect at once", read_only=False,
                           check=at_least(1), constraints=">= 1"),
}

RECORDER_PARAMS: dict[str, Param] = {
    "output": Param("", "bag directory, new or empty (empty: bags/recording_<time>)", check=directory_path),
    "topics": Param([T.relative(t) for t in T.RECORDED], "contract topics to record, relative to the node's "
                    "namespace (a leading / is read as the same contract topic; /clock is absolute)",
                    check=contract_topics),
    "flush_period_s": Param(1.0, "seconds between flushes of the bag (what a killed recorder loses); at least "
                            f"{MIN_FLUSH_PERIOD_S:g}, as flushing more often only burns a core",
                            check=at_least(MIN_FLUSH_PERIOD_S), constraints=f">= {MIN_FLUSH_PERIOD_S:g}"),
}
