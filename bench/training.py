"""Training wall time per method: simplified (300 episodes) and large-scale (a short run, scaled).

Run: .venv/bin/python bench/training.py [--large-episodes 20] [--throughput-only]
Goals (issue 3), on this machine: simplified DRMARL (Q_CB) under 120 s; large-scale DRMARL (Q_CB) 200
episodes under 30 minutes. The paper's figures: simplified DRMARL with Q_CB under 300 s against at least
2,900 s for exhaustive search; about 924 hours on 64 vCPUs for exhaustive large-scale training.
DRMARL (Q_CB) is reported for its own training (Algorithm 2) and with its prerequisites (the MARL policy
that explores for Algorithm 1, and Q_CB itself). All runs in one process, one after the other.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

from chute_mapper.learning.training.cb import train_cb  # noqa: E402
from chute_mapper.learning.training.config import default_train_config  # noqa: E402
from chute_mapper.learning.training.groups import (  # noqa: E402
    BanditGroups,
    EpisodeGroups,
    ExhaustiveGroups,
    RandomGroups,
)
from chute_mapper.learning.training.loop import reward_scale, train_vdn  # noqa: E402
from sim_node.scenario import Scenario  # noqa: E402


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def bench(name: str, episodes: int, cb_episodes: int, scale_to: int | None) -> None:
    sc = Scenario.load(name)
    cfg = default_train_config(name).with_overrides(episodes=episodes, eval_every=0).with_cb(episodes=cb_episodes)
    G = len(sc.groups)
    allg = list(range(G))
    marl, t_marl = timed(lambda: train_vdn(sc, cfg, EpisodeGroups(allg), 0, progress=False))
    cb, t_cb = timed(lambda: train_cb(sc, cfg, marl.net, 0, progress=False))
    _, t_drcb = timed(lambda: train_vdn(sc, cfg, BanditGroups(cb.net), 0, progress=False))
    _, t_rand = timed(lambda: train_vdn(sc, cfg, RandomGroups(G, 0), 0, progress=False))
    exhaustive = ExhaustiveGroups(cfg.worst_case, cfg.gamma, reward_scale(sc), None)
    ex, t_exh = timed(lambda: train_vdn(sc, cfg, exhaustive, 0, progress=False))
    f = (scale_to / episodes) if scale_to else 1.0
    unit = f"scaled from {episodes} to {scale_to} episodes" if scale_to else f"{episodes} episodes"
    print(f"{name} ({unit}; Q_CB {cb_episodes} episodes{', scaled alike' if scale_to else ''}), wall time in s")
    rows = [
        ("MARL (all groups)", t_marl * f),
        ("Q_CB (Algorithm 1)", t_cb * f),
        ("DRMARL (Q_CB), Algorithm 2 alone", t_drcb * f),
        ("DRMARL (Q_CB), with MARL + Q_CB", (t_marl + t_cb + t_drcb) * f),
        ("DRMARL (random)", t_rand * f),
        ("DRMARL (exhaustive)", t_exh * f),
    ]
    for label, t in rows:
        print(f"  {label:<36s} {t:9.1f}")
    print(f"  exhaustive / Q_CB (Algorithm 2 alone)      {t_exh / t_drcb:6.2f} x")
    print(f"  exhaustive / Q_CB (with prerequisites)     {t_exh / (t_marl + t_cb + t_drcb):6.2f} x")
    print(f"  simulated single-group steps, exhaustive / Q_CB: {ex.simulated_steps / max(1, marl.env_steps):.0f} x "
          f"({ex.simulated_steps} vs {marl.env_steps}): the cost a slow simulator would multiply")


# issue 10's lockstep settings (docs/learning_ablation.md, "Issue 10's levers"): 16 days at once, one update
# of 256 transitions per 16 environment steps (16 sampled transitions per step instead of 64)
LOCKSTEP = {"n_envs": 16, "train_every": 16, "batch_size": 256}
# where issue 10 started, quoted from it (sequential training, this machine): environment steps a second, and
# milliseconds a gradient update of 64 transitions took
ISSUE_START_STEPS_PER_S, ISSUE_START_UPDATE_MS = 26.0, 30.0


def throughput(episodes: int) -> None:
    """Environment steps and gradient updates per second on the large floor (MARL, all groups), sequential
    days with the default settings against days in lockstep, measured one after the other in this run."""
    sc = Scenario.load("large_scale")
    base = default_train_config("large_scale").with_overrides(episodes=episodes, eval_every=0, checkpoint_every=0,
                                                                learning_starts=sc.config.floor.n_steps)
    allg = list(range(len(sc.groups)))
    print(f"large_scale training throughput ({episodes} episodes each, MARL on all groups, learning from step 133)")
    rates = {}
    # the third: one run alone on the machine, its network on both cores (what the two-at-a-time sweeps leave out)
    for label, kw in (("sequential (defaults)", {}), ("lockstep " + str(LOCKSTEP), LOCKSTEP),
                      ("lockstep, torch_threads 2", {**LOCKSTEP, "torch_threads": 2})):
        cfg = base.with_overrides(**kw)
        res, t = timed(lambda cfg=cfg: train_vdn(sc, cfg, EpisodeGroups(allg), 0, progress=False))
        rates[label] = (res.env_steps / t, res.updates / t, res.updates * cfg.batch_size / t)
        s, u, x = rates[label]
        print(f"  {label:<62s} {s:7.1f} env steps/s {u:6.1f} updates/s {x:7.0f} sampled transitions/s")
    (s0, u0, x0), (s1, u1, x1), (s2, _, x2) = rates.values()
    print(f"  lockstep / sequential: env steps {s1 / s0:.2f} x, updates {u1 / u0:.2f} x, sampled transitions "
          f"{x1 / x0:.2f} x; two torch threads / one, in lockstep: env steps {s2 / s1:.2f} x, sampled transitions "
          f"{x2 / x1:.2f} x")
    start_s, start_ms = ISSUE_START_STEPS_PER_S, ISSUE_START_UPDATE_MS
    x_start = 64 * 1e3 / start_ms
    print(f"  against issue 10's start ({start_s:.0f} env steps/s, {start_ms:.0f} ms an update of 64 = {x_start:.0f} "
          f"sampled transitions/s): lockstep env steps {s1 / start_s:.1f} x, sampled transitions {x1 / x_start:.1f} x; "
          f"sequential env steps {s0 / start_s:.1f} x, updates of 64 {u0 * start_ms / 1e3:.1f} x")
    update_cost(sc, base.with_overrides(**LOCKSTEP, learning_starts=10**9))


def update_cost(sc: Scenario, cfg, repeats: int = 5) -> None:
    """Where a gradient update's time goes: the whole update against the exact DP of its TD target and the
    network's passes (the target's forward, the online network's forward and backward), per batch size (the
    buffer holds one lockstep round of days, collected without updates)."""
    from chute_mapper.learning.training import loop
    from chute_mapper.mapping.allocation import allocate_batch

    torch.set_num_threads(cfg.torch_threads)  # one core, whatever the runs before it set
    parts = loop._parts(sc, cfg, EpisodeGroups(list(range(len(sc.groups)))), 0, None)
    loop._run_days(parts, sc, cfg, 0, 0, cfg.n_envs, loop.TrainResult(parts["net"], parts["shape"]), 0.0)
    learner, buffer = parts["learner"], parts["buffer"]

    def passes(batch) -> None:
        with torch.no_grad():
            learner.target(torch.from_numpy(batch.s2))
        learner.net.zero_grad()
        learner.net(torch.from_numpy(batch.s)).sum().backward()

    for b in (64, 256):
        batch = buffer.sample(b)
        q_next = learner.target(torch.from_numpy(batch.s2)).detach().numpy()
        _, t_update = timed(lambda batch=batch: [learner.update(batch) for _ in range(repeats)])
        _, t_dp = timed(lambda q=q_next, batch=batch: [allocate_batch(q, batch.budget2, dtype=np.float32,
                                                                      marginal=True) for _ in range(repeats)])
        _, t_net = timed(lambda batch=batch: [passes(batch) for _ in range(repeats)])
        print(f"  an update of {b}: {1e3 * t_update / repeats:.1f} ms ({1e3 * t_update / repeats / b:.3f} ms per "
              f"sampled transition); the TD target's exact DP {1e3 * t_dp / repeats:.1f} ms, the network's passes "
              f"{1e3 * t_net / repeats:.1f} ms, so at most {b * repeats / t_net:.0f} sampled transitions/s on one core")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--simplified-episodes", type=int, default=300)
    p.add_argument("--large-episodes", type=int, default=20)
    p.add_argument("--throughput-episodes", type=int, default=16)
    p.add_argument("--throughput-only", action="store_true", help="only the large floor's steps/s and updates/s")
    args = p.parse_args()
    throughput(args.throughput_episodes)
    if args.throughput_only:
        return
    bench("simplified", args.simplified_episodes, default_train_config("simplified").cb.episodes, None)
    print("  goal: DRMARL (Q_CB) under 120 s; paper: under 300 s (Q_CB) vs at least 2,900 s (exhaustive)")
    large = default_train_config("large_scale")
    cb_eps = max(1, round(large.cb.episodes * args.large_episodes / large.episodes))
    bench("large_scale", args.large_episodes, cb_eps, large.episodes)
    print("  goal: DRMARL (Q_CB) 200 episodes under 30 min (1800 s); paper: about 924 h on 64 vCPUs for exhaustive")


if __name__ == "__main__":
    main()
