"""The sort floor (Fig. 2): induct, laden-drive and recirculation buffers, eject chutes, outbound vehicles.

All dynamics are one vectorised function, ``advance``, over a batch of floor copies (arrays shaped
(copies, destinations)). A normal step is a batch of one; the batched step advances copies of one state
under every induction group at once, which is what exhaustive DRMARL and the bandit's training need.
The modelling choices and the paper sections they come from are in docs/model.md.

One step t, in order:
 1. the joint action a_t (new chutes per destination) is checked against the range and the budget and
    applied: chutes_i += a_i;
 2. the step's new packages arrive and join the induct buffer, together with last step's recirculation
    (when recirculation re-enters);
 3. the induct stations put up to ``induct_capacity`` packages on robots (laden drive), proportionally
    per destination when over capacity; the rest wait in the induct buffer;
 4. each destination sorts min(laden_i, chute_capacity * chutes_i, room left in its vehicle);
    the rest go to the recirculation chute (recirc_i);
 5. a destination whose vehicle is full, or whose departure time is the end of this step, ships its
    vehicle and releases all its chutes (Section 5.2.1); a new empty vehicle docks at once;
 6. reward_i = -recirc_i - chute_cost * a_i.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Sequence

import numpy as np

from sim_node.config import FloorConfig
from sim_node.induction import DayNoise, GroupSet
from sim_node.induction import arrivals as draw_arrivals

INT = np.int64

FEATURE_NAMES = (
    "recirculated_total",  # Section 3.1(c): packages recirculated until t, per agent
    "chutes_available",  # Section 3.1(c): chutes that can be assigned now (uniform across agents)
    "chutes_assigned",  # Section 3.1(c): chutes currently assigned to the agent
    "step_fraction",  # t / T: the day's clock (the wave pattern depends on it)
    "recirculated_last",  # packages recirculated in the previous step
    "vehicle_fill",  # load / vehicle capacity (0 when capacity is infinite)
    "time_to_departure",  # steps until the vehicle leaves, / T
    "closed",  # 1 after the destination's final departure of the day
)


class InfeasibleActionError(ValueError):
    """A joint action that breaks the chute budget or the action range; nothing is applied."""


@dataclass(frozen=True)
class FloorDynamics:
    """Config-derived constants used by ``advance``."""

    cfg: FloorConfig
    departs: np.ndarray  # (T, D) bool: vehicle of d leaves at the end of step t
    steps_to_departure: np.ndarray  # (T, D) int: steps from t until the end of its next departure step
    last_departure: np.ndarray  # (D,) step whose end is d's final departure of the day
    closed: np.ndarray  # (T, D) bool: d's final departure is at or before the end of step t
    release_at: np.ndarray  # (T, D) bool: departs | closed (chutes are freed at the end of step t)
    any_closed: np.ndarray  # (T,) bool

    @staticmethod
    def build(cfg: FloorConfig) -> "FloorDynamics":
        T, D = cfg.n_steps, cfg.n_destinations
        departs = np.zeros((T, D), dtype=bool)
        if cfg.departures is not None:
            rng = np.random.default_rng([cfg.departures.seed, 2])
            period = rng.choice(np.asarray(cfg.departures.periods_steps, dtype=INT), D)
            phase = rng.integers(0, period)
            t = np.arange(T)[:, None]
            departs = ((t - phase[None, :]) % period[None, :]) == (period[None, :] - 1)
            none = ~departs.any(axis=0)
            departs[T - 1, none] = True  # a period longer than the day: the one departure is at its end
        else:
            departs[T - 1, :] = True  # no schedule: every vehicle leaves when the day ends
        last = (T - 1 - np.argmax(departs[::-1], axis=0)).astype(INT)
        closed = np.arange(T)[:, None] >= last[None, :]
        to_dep = np.zeros((T, D), dtype=INT)
        nxt = last.copy()
        for t in range(T - 1, -1, -1):
            nxt = np.where(departs[t], t, nxt)
            to_dep[t] = np.maximum(nxt - t, 0)
        release_at = departs | closed
        any_closed = closed.any(axis=1)
        for arr in (departs, to_dep, last, closed, release_at, any_closed):
            arr.setflags(write=False)
        return FloorDynamics(cfg, departs, to_dep, last, closed, release_at, any_closed)


@dataclass
class FloorState:
    """Floor state for a batch of copies; every array is (copies, destinations) unless noted."""

    step: int
    groups: np.ndarray  # (B,) 0-based induction group of each copy
    chutes: np.ndarray  # chutes assigned now
    induct: np.ndarray  # induct buffer: arrived, not yet on a robot
    recirc_buffer: np.ndarray  # sent to the recirculation chute last step, re-enters next step
    vehicle_load: np.ndarray  # packages in the docked vehicle
    arrived: np.ndarray  # cumulative new packages (the day's induction)
    inducted: np.ndarray  # cumulative packages put on robots (every recirculation pass counts)
    sorted: np.ndarray  # cumulative packages sorted into eject chutes (throughput)
    recirculated: np.ndarray  # cumulative packages sent to the recirculation chute
    recirc_last: np.ndarray  # recirculated in the previous step
    arrived_last: np.ndarray  # new packages of the previous step (what floor/induction published for it)
    shipped: np.ndarray  # cumulative packages that left in vehicles
    lost: np.ndarray  # recirculated packages that leave the floor (when recirculation does not re-enter)
    missed: np.ndarray  # packages still on the floor at their destination's final departure (miss the day)
    chutes_requested: np.ndarray  # cumulative sum of actions
    releases: np.ndarray  # cumulative chute-release events
    reward: np.ndarray  # (B,) cumulative team reward

    ARRAYS = (
        "chutes", "induct", "recirc_buffer", "vehicle_load", "arrived", "inducted", "sorted", "recirculated",
        "recirc_last", "arrived_last", "shipped", "lost", "missed", "chutes_requested", "releases",
    )

    @staticmethod
    def initial(n_destinations: int, groups: Sequence[int]) -> "FloorState":
        groups = np.asarray(groups, dtype=INT).reshape(-1)
        B = groups.shape[0]
        z = {name: np.zeros((B, n_destinations), dtype=INT) for name in FloorState.ARRAYS}
        return FloorState(step=0, groups=groups.copy(), reward=np.zeros(B), **z)

    @property
    def batch(self) -> int:
        return self.groups.shape[0]

    def copy(self) -> "FloorState":
        return FloorState(**{f.name: (v.copy() if isinstance(v, np.ndarray) else v) for f, v in self._items()})

    def take(self, index: int) -> "FloorState":
        """Copy ``index`` of the batch as a batch of one."""
        return FloorState(
            **{f.name: (v[index : index + 1].copy() if isinstance(v, np.ndarray) else v) for f, v in self._items()}
        )

    def repeat(self, groups: Sequence[int]) -> "FloorState":
        """Copies of a single-copy state, one per entry of ``groups``."""
        if self.batch != 1:
            raise ValueError(f"repeat needs a batch of one, got {self.batch}")
        g = np.asarray(groups, dtype=INT).reshape(-1)
        out = {f.name: (np.repeat(v, g.shape[0], axis=0) if isinstance(v, np.ndarray) else v) for f, v in self._items()}
        out["groups"] = g.copy()
        return FloorState(**out)

    def free_chutes(self, n_chutes: int) -> np.ndarray:
        return n_chutes - self.chutes.sum(axis=1)

    def equals(self, other: "FloorState") -> bool:
        return all(
            (np.array_equal(a, b) if isinstance(a, np.ndarray) else a == b)
            for (_, a), (_, b) in zip(self._items(), other._items())
        )

    def _items(self):
        return [(f, getattr(self, f.name)) for f in fields(self)]


@dataclass(frozen=True)
class StepOutcome:
    """What one step did, per copy and destination."""

    arrivals: np.ndarray
    inducted: np.ndarray
    sorted: np.ndarray
    recirculated: np.ndarray
    released: np.ndarray  # bool: the destination's chutes were released at the end of the step
    rewards: np.ndarray  # per agent: -recirc_i - chute_cost * a_i

    def take(self, index: int) -> "StepOutcome":
        """Copy ``index``'s outcome of a batched step, as a single step returns it."""
        return StepOutcome(*(np.asarray(getattr(self, f.name))[index] for f in fields(self)))


def agent_rewards(recirculated, actions, chute_cost: float) -> np.ndarray:
    """Step 6: each destination's reward, -recirc_i - chute_cost * a_i (float64, unscaled).

    The one reward formula: the floor's step and the trainers' recorded transitions both use it.
    """
    return -np.asarray(recirculated).astype(np.float64) - chute_cost * np.asarray(actions)


def validate_actions(actions, budget: int, step: int, cfg: FloorConfig) -> np.ndarray:
    """Return the joint action as int64 (D,), or raise ``InfeasibleActionError`` naming what is wrong."""
    a = np.asarray(actions)
    D = cfg.n_destinations
    if a.shape != (D,):
        raise InfeasibleActionError(
            f"step {step}: joint action must have one entry per destination ({D}), got shape {a.shape}"
        )
    if a.dtype.kind not in "iub":
        if a.dtype.kind != "f" or not np.all(np.isfinite(a)) or not np.all(a == np.round(a)):
            raise InfeasibleActionError(f"step {step}: actions must be integers, got {a.dtype} values {a[:8]}...")
    a = a.astype(INT)
    bad = np.flatnonzero((a < 0) | (a > cfg.action_max))
    if bad.size:
        i = int(bad[0])
        raise InfeasibleActionError(
            f"step {step}: action {int(a[i])} for destination {i} is outside 0..{cfg.action_max} "
            f"({bad.size} destination(s) out of range)"
        )
    total = int(a.sum())
    if total > budget:
        raise InfeasibleActionError(
            f"step {step}: joint action asks for {total} new chutes but only {budget} are available (budget {budget})"
        )
    return a


def advance(
    dyn: FloorDynamics,
    st: FloorState,
    actions: np.ndarray,
    arrivals: np.ndarray,
) -> tuple[FloorState, StepOutcome]:
    """One step for every copy in the batch; ``actions`` and ``arrivals`` are (B, D) and already valid.

    ``st`` may also be a single copy (arrays (1, D)) with ``groups`` of length B: numpy broadcasting then
    advances B copies of it without materialising them first (the batched step).
    """
    cfg = dyn.cfg
    t = st.step
    if not 0 <= t < cfg.n_steps:
        raise ValueError(f"the day is over (step {t} of {cfg.n_steps}); reset the floor")
    chutes = st.chutes + actions
    waiting = st.induct + arrivals + st.recirc_buffer
    laden = waiting
    if cfg.induct_capacity is not None:
        total = waiting.sum(axis=1, keepdims=True)
        over = total > cfg.induct_capacity
        if over.any():
            scaled = (waiting * cfg.induct_capacity) // np.maximum(total, 1)
            laden = np.where(over, scaled, waiting)
    induct = waiting - laden
    room = chutes * cfg.chute_capacity
    if cfg.vehicle_capacity is not None:
        room = np.minimum(room, cfg.vehicle_capacity - st.vehicle_load)
    sorted_ = np.minimum(laden, room)
    recirc = laden - sorted_
    load = st.vehicle_load + sorted_
    # a departure (or a destination already past its final one) frees the chutes
    release = dyn.release_at[t]
    if cfg.vehicle_capacity is not None:
        release = release | (load >= cfg.vehicle_capacity)
    shipped = st.shipped + np.where(release, load, 0)
    releases = st.releases + (release & (chutes > 0))
    load = np.where(release, 0, load)
    chutes = np.where(release, 0, chutes)
    if cfg.recirculation_reenters:
        recirc_buffer, lost = recirc, st.lost
    else:
        recirc_buffer, lost = np.zeros_like(recirc), st.lost + recirc
    # after a destination's final departure, what is left of it on the floor misses the day
    missed = st.missed
    if dyn.any_closed[t]:
        closed = dyn.closed[t]
        missed = missed + np.where(closed, induct + recirc_buffer, 0)
        induct = np.where(closed, 0, induct)
        recirc_buffer = np.where(closed, 0, recirc_buffer)
    rewards = agent_rewards(recirc, actions, cfg.chute_cost)
    shape = arrivals.shape

    def b(x: np.ndarray) -> np.ndarray:  # a batched step from one copy: views, never written in place
        return x if x.shape == shape else np.broadcast_to(x, shape)

    new = FloorState(
        step=t + 1,
        groups=st.groups,
        chutes=b(chutes),
        induct=b(induct),
        recirc_buffer=b(recirc_buffer),
        vehicle_load=b(load),
        arrived=st.arrived + arrivals,
        inducted=b(st.inducted + laden),
        sorted=b(st.sorted + sorted_),
        recirculated=b(st.recirculated + recirc),
        recirc_last=b(recirc),
        arrived_last=b(arrivals),
        shipped=b(shipped),
        lost=b(lost),
        missed=b(missed),
        chutes_requested=b(st.chutes_requested + actions),
        releases=b(releases),
        reward=b1(st.reward + rewards.sum(axis=1), shape[:1]),
    )
    return new, StepOutcome(arrivals, laden, sorted_, recirc, b(release), rewards)


@dataclass(frozen=True)
class FloorObservation:
    """What the floor shows at the start of a step (before the action); raw counts, one row per agent."""

    cfg: FloorConfig
    step: int
    budget: int
    chutes_assigned: np.ndarray
    recirculated_total: np.ndarray
    recirculated_last: np.ndarray
    vehicle_load: np.ndarray
    steps_to_departure: np.ndarray
    closed: np.ndarray
    arrived_last: np.ndarray | None = None  # the previous step's new packages: floor/induction, not floor/state

    @staticmethod
    def of(dyn: FloorDynamics, st: FloorState, index: int = 0) -> "FloorObservation":
        cfg = dyn.cfg
        t = min(st.step, cfg.n_steps - 1)
        return FloorObservation(
            cfg=cfg,
            step=st.step,
            budget=int(cfg.n_chutes - st.chutes[index].sum()),
            chutes_assigned=st.chutes[index].copy(),
            recirculated_total=st.recirculated[index].copy(),
            recirculated_last=st.recirc_last[index].copy(),
            vehicle_load=st.vehicle_load[index].copy(),
            steps_to_departure=dyn.steps_to_departure[t].copy(),
            closed=st.step > dyn.last_departure,
            arrived_last=st.arrived_last[index].copy(),
        )

    def features(self) -> np.ndarray:
        """(D, F) float32 features in FEATURE_NAMES order, each scaled to order one (docs/model.md)."""
        return observation_features(
            self.cfg,
            np.asarray([self.step]),
            np.asarray([self.budget]),
            self.chutes_assigned[None],
            self.recirculated_total[None],
            self.recirculated_last[None],
            self.vehicle_load[None],
            self.steps_to_departure[None],
            self.closed[None],
        )[0]


def observation_features(
    cfg: FloorConfig,
    step,
    budget,
    chutes,
    recirc_total,
    recirc_last,
    load,
    to_dep,
    closed,
) -> np.ndarray:
    """Batched features: inputs are (B,) or (B, D); returns (B, D, F) float32."""
    B, D = np.shape(chutes)
    k = float(cfg.chute_capacity)
    fair_share = cfg.n_chutes / cfg.n_destinations
    f = np.empty((B, D, len(FEATURE_NAMES)), dtype=np.float32)
    f[..., 0] = np.asarray(recirc_total) / (k * cfg.n_steps)
    f[..., 1] = (np.asarray(budget, dtype=np.float64) / cfg.n_chutes)[:, None]
    f[..., 2] = np.asarray(chutes) / fair_share
    f[..., 3] = (np.asarray(step, dtype=np.float64) / cfg.n_steps)[:, None]
    f[..., 4] = np.asarray(recirc_last) / k
    f[..., 5] = 0.0 if cfg.vehicle_capacity is None else np.asarray(load) / cfg.vehicle_capacity
    f[..., 6] = np.asarray(to_dep) / cfg.n_steps
    f[..., 7] = np.asarray(closed, dtype=np.float32)
    return f


def state_features(dyn: FloorDynamics, st: FloorState) -> np.ndarray:
    """(B, D, F) features of every copy in a batch: what FloorObservation.features() gives for each."""
    cfg = dyn.cfg
    t = min(st.step, cfg.n_steps - 1)
    shape = st.chutes.shape
    return observation_features(
        cfg,
        np.full(shape[0], st.step),
        cfg.n_chutes - st.chutes.sum(axis=1),
        st.chutes,
        st.recirculated,
        st.recirc_last,
        st.vehicle_load,
        np.broadcast_to(dyn.steps_to_departure[t], shape),
        np.broadcast_to(st.step > dyn.last_departure, shape),
    )


@dataclass(frozen=True)
class DayMetrics:
    """The paper's per-day metrics (Tables 1-3) plus what explains them."""

    arrived: int  # new packages in the day
    throughput: int  # packages sorted into eject chutes
    recirculation_amount: int  # packages sent to the recirculation chute (each pass counts)
    recirculation_rate: float  # recirculation_amount / packages put on robots (sorted + recirculated)
    missed_departure: int  # packages on the floor at their destination's final departure
    unsorted_end: int  # arrived but never sorted (missed the day, or recirculated off the floor)
    chutes_assigned: int  # sum of all actions
    chute_releases: int
    total_reward: float
    fallback_steps: int = 0  # steps whose action was replaced by the fallback (ROS sim, wrappers)

    @staticmethod
    def of(st: FloorState, index: int = 0, fallback_steps: int = 0) -> "DayMetrics":
        arrived = int(st.arrived[index].sum())
        sorted_ = int(st.sorted[index].sum())
        recirc = int(st.recirculated[index].sum())
        passes = sorted_ + recirc
        return DayMetrics(
            arrived=arrived,
            throughput=sorted_,
            recirculation_amount=recirc,
            recirculation_rate=(recirc / passes) if passes else 0.0,
            missed_departure=int(st.missed[index].sum()),
            unsorted_end=arrived - sorted_,
            chutes_assigned=int(st.chutes_requested[index].sum()),
            chute_releases=int(st.releases[index].sum()),
            total_reward=float(st.reward[index]),
            fallback_steps=fallback_steps,
        )

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class FloorSnapshot:
    state: FloorState
    noise: DayNoise | None
    seed: object
    recorded: np.ndarray | None = None


@dataclass(frozen=True)
class BatchedStep:
    """Copies of one state advanced one step under several groups (same actions, same noise)."""

    groups: np.ndarray
    state: FloorState
    outcome: StepOutcome


class Floor:
    """One simulated floor for one day at a time; seeded, deterministic, snapshot-able."""

    def __init__(self, cfg: FloorConfig, groups: GroupSet):
        if groups.n_destinations != cfg.n_destinations or groups.n_steps != cfg.n_steps:
            raise ValueError(
                f"induction groups are {groups.n_steps} steps x {groups.n_destinations} destinations, "
                f"the floor is {cfg.n_steps} x {cfg.n_destinations}"
            )
        self.cfg = cfg
        self.groups = groups
        self.dyn = FloorDynamics.build(cfg)
        self._all_groups = np.arange(len(groups), dtype=INT)
        self._all_groups.setflags(write=False)
        self.state: FloorState | None = None
        self.noise: DayNoise | None = None
        self.recorded: np.ndarray | None = None  # (T, D) arrivals of a recorded day, when replaying one
        self.seed: object = None

    # -------------------------------------------------------------- day control
    def reset(self, seed, group: int) -> FloorObservation:
        """Start a day under induction group ``group`` (0-based); ``seed`` fixes the day's induction."""
        self._check_group(group)
        self.seed = seed
        self.noise = DayNoise.draw(np.random.default_rng(seed), self.groups.mode, self.groups.volume, self.cfg.n_steps)
        self.recorded = None
        self.state = FloorState.initial(self.cfg.n_destinations, [group])
        return self.observe()

    def reset_recorded(self, arrivals, label: str = "recorded day") -> FloorObservation:
        """Start a day whose new packages are given: (steps, destinations) counts of a recorded day.

        Used to replay a recorded or historical day exactly (closed-loop replay, history days). There is
        no group to switch to, so the batched and group-override steps are not available.
        """
        x = np.asarray(arrivals)
        want = (self.cfg.n_steps, self.cfg.n_destinations)
        if x.shape != want:
            raise ValueError(f"{label}: arrivals are shaped {x.shape}, the floor needs (steps, destinations) = {want}")
        if x.dtype.kind not in "iu" or np.any(x < 0):
            raise ValueError(f"{label}: arrivals must be non-negative integers")
        self.seed = label
        self.noise = None
        self.recorded = x.astype(INT)
        self.recorded.setflags(write=False)
        self.state = FloorState.initial(self.cfg.n_destinations, [0])
        return self.observe()

    @property
    def done(self) -> bool:
        return self.state is not None and self.state.step >= self.cfg.n_steps

    @property
    def step_index(self) -> int:
        return self._require().step

    @property
    def group(self) -> int:
        return int(self._require().groups[0])

    def set_group(self, group: int) -> None:
        """Switch the induction group for the rest of the day (the day's noise stays the same)."""
        self._check_group(group)
        self._require().groups = np.asarray([group], dtype=INT)

    def observe(self) -> FloorObservation:
        return FloorObservation.of(self.dyn, self._require())

    def budget(self) -> int:
        return int(self._require().free_chutes(self.cfg.n_chutes)[0])

    def metrics(self, fallback_steps: int = 0) -> DayMetrics:
        return DayMetrics.of(self._require(), 0, fallback_steps)

    # -------------------------------------------------------------- stepping
    def step(self, actions, group: int | None = None) -> StepOutcome:
        """Apply a joint action for the current step (optionally under another group for this step only)."""
        st = self._require()
        self._check_running(st)
        a = validate_actions(actions, self.budget(), st.step, self.cfg)[None]
        if self.recorded is not None:
            if group is not None:
                raise ValueError("a recorded day has fixed arrivals: it cannot be stepped under another group")
            use, x = st, self.recorded[st.step][None]
        else:
            use = st if group is None else replace(st, groups=np.asarray([self._check_group(group)], dtype=INT))
            x = draw_arrivals(self.noise, self.groups.edges[use.groups, st.step])
        new, out = advance(self.dyn, use, a, x)
        new.groups = st.groups.copy()
        self.state = new
        return out.take(0)

    def step_all_groups(self, actions, groups: Sequence[int] | None = None) -> BatchedStep:
        """What this (state, action) gives one step later under each group; the floor is not changed."""
        st = self._require()
        self._check_running(st)
        if self.recorded is not None:
            raise ValueError("a recorded day has fixed arrivals: there is nothing to compare across groups")
        a = validate_actions(actions, self.budget(), st.step, self.cfg)
        if groups is None:
            g = self._all_groups
        else:
            g = np.asarray(groups, dtype=INT).reshape(-1)
            if g.size == 0 or g.min() < 0 or g.max() >= len(self.groups):
                raise ValueError(f"groups {groups!r} must be a non-empty list of 0..{len(self.groups) - 1}")
        if groups is None:
            x = self.groups.all_group_arrivals(self.noise, st.step)
        else:
            x = draw_arrivals(self.noise, self.groups.edges[g, st.step])
        new, out = advance(self.dyn, replace(st, groups=g), np.broadcast_to(a, x.shape), x)
        return BatchedStep(groups=g, state=new, outcome=out)

    def commit(self, batched: BatchedStep, index: int) -> StepOutcome:
        """Continue the day from copy ``index`` of a batched step (eq. 17: reward and next state together) and
        return that copy's outcome, as ``step`` would have.

        The committed copy keeps the group it was advanced under for this step; the day's own group is
        unchanged for the following steps.
        """
        st = self._require()
        if batched.state.step != st.step + 1:
            raise ValueError(f"batched step is for step {batched.state.step - 1}, the floor is at step {st.step}")
        new = batched.state.take(index)
        new.groups = st.groups.copy()
        self.state = new
        return batched.outcome.take(index)

    def snapshot(self) -> FloorSnapshot:
        return FloorSnapshot(self._require().copy(), self.noise, self.seed, self.recorded)

    def restore(self, snap: FloorSnapshot) -> None:
        self.state = snap.state.copy()
        self.noise = snap.noise
        self.seed = snap.seed
        self.recorded = snap.recorded

    def conservation_error(self) -> int:
        """arrived - (sorted + in buffers + recirculated off the floor + missed the day); 0 when conserved."""
        st = self._require()
        return int(
            st.arrived.sum()
            - (st.sorted.sum() + st.induct.sum() + st.recirc_buffer.sum() + st.lost.sum() + st.missed.sum())
        )

    # -------------------------------------------------------------- helpers
    def _require(self) -> FloorState:
        if self.state is None:
            raise RuntimeError("the floor has no day yet: call reset(seed, group) first")
        return self.state

    def _check_running(self, st: FloorState) -> None:
        if st.step >= self.cfg.n_steps:
            raise RuntimeError(f"the day is over ({self.cfg.n_steps} steps); call reset(seed, group) for a new day")

    def _check_group(self, group: int) -> int:
        if not isinstance(group, (int, np.integer)) or not 0 <= int(group) < len(self.groups):
            raise ValueError(f"group {group!r} is not one of 0..{len(self.groups) - 1} (groups are 0-based here)")
        return int(group)


def b1(x: np.ndarray, shape: tuple) -> np.ndarray:
    return x if x.shape == shape else np.broadcast_to(x, shape)


