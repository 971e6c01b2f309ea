"""Joint-action solvers: DP vs OR-Tools (SCIP) on the large-scale shape, and the batched DP.

Run: .venv/bin/python bench/allocation.py
Goals (issue 3): the DP at least 20x faster than OR-Tools; the batched DP at least 100x (per instance).
Four kinds of Q' values: random normal (no structure to exploit: the worst case), concave in the number
of chutes (diminishing returns), "chute-cost" rows whose gains fall below zero after 0-3 chutes, and
"trained": the shipped large-scale model's Q' on the states of a simulated day with their real budgets
(the mapper's and the trainer's actual workload).
"""

from __future__ import annotations

import os
import statistics

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import numpy as np  # noqa: E402

from chute_mapper.mapping.allocation import allocate, allocate_batch, best_values, objective  # noqa: E402
from timing import median_ms  # noqa: E402  (bench/ is the script's directory)

N, A1 = 120, 11


def instances(rng, kind, n):
    if kind == "random":
        return rng.normal(size=(n, N, A1)) * 10
    g = -np.sort(-np.abs(rng.normal(size=(n, N, A1 - 1))), axis=2)
    if kind == "chute-cost":
        g = g - np.take_along_axis(g, rng.integers(0, 4, (n, N, 1)), axis=2)  # gains < 0 after 0-3 chutes
    return np.concatenate([np.zeros((n, N, 1)), g], axis=2).cumsum(axis=2)


def trained_instances(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The shipped large-scale model's Q' and budgets at n states of days it runs itself."""
    from chute_mapper.learning.model_io import load_model, resolve_model
    from chute_mapper.learning.qnet import q_values
    from sim_node.scenario import Scenario

    sc = Scenario.load("large_scale")
    net = load_model(resolve_model("default", "large_scale"), sc.config.floor).net
    floor = sc.floor()
    qs, budgets = [], []
    day = 0
    while len(qs) < n:
        obs = floor.reset([7, day], day % len(sc.groups))
        while not floor.done and len(qs) < n:
            q = q_values(net, obs.features())  # float64, as allocate and objective take it
            qs.append(q)
            budgets.append(obs.budget)
            floor.step(allocate(q, obs.budget))
            obs = floor.observe()
        day += 1
    return np.stack(qs), np.array(budgets)


def main() -> None:
    rng = np.random.default_rng(0)
    trained_q, trained_b = trained_instances(132)
    print(f"joint action for {N} agents x {A1} actions (median ms)")
    print(f"{'Q values':>9s} {'budget':>6s} {'dp':>9s} {'ortools':>9s} {'ratio':>8s}  objective gap")
    for kind in ("random", "concave", "chute-cost"):
        for budget in (10, 30, 187):
            qs = instances(rng, kind, 5)
            dp = statistics.median(median_ms(lambda q=q: allocate(q, budget, "dp"), 20) for q in qs)
            ort = statistics.median(median_ms(lambda q=q: allocate(q, budget, "ortools"), 1) for q in qs)
            gap = max(abs(objective(q, allocate(q, budget)) - objective(q, allocate(q, budget, "ortools"))) for q in qs)
            print(f"{kind:>9s} {budget:>6d} {dp:>9.3f} {ort:>9.1f} {ort / dp:>7.0f}x  {gap:.1e}")
    # the trained model's states through a day: early steps have most of the floor free, later ones little
    picks = np.linspace(0, len(trained_q) - 1, 5).astype(int)
    qs, bs = trained_q[picks], trained_b[picks]
    dp = statistics.median(median_ms(lambda q=q, b=b: allocate(q, int(b), "dp"), 20) for q, b in zip(qs, bs))
    ort = statistics.median(median_ms(lambda q=q, b=b: allocate(q, int(b), "ortools"), 1) for q, b in zip(qs, bs))
    gap = max(
        abs(objective(q, allocate(q, int(b))) - objective(q, allocate(q, int(b), "ortools")))
        for q, b in zip(qs, bs)
    )
    budget_list = ", ".join(str(int(b)) for b in bs)
    print(f"{'trained':>9s} {'day':>6s} {dp:>9.3f} {ort:>9.1f} {ort / dp:>7.0f}x  {gap:.1e}   (budgets {budget_list})")
    B = 64
    for kind in ("random", "chute-cost", "trained"):
        if kind == "trained":
            sel = rng.choice(len(trained_q), B, replace=False)
            q, budgets = trained_q[sel], trained_b[sel]
        else:
            q = instances(rng, kind, B)
            budgets = rng.integers(0, 188, B)
        one_ort = statistics.median(
            median_ms(lambda i=i: allocate(q[i], int(budgets[i]), "ortools"), 1) for i in range(8)
        )
        batch_actions = median_ms(lambda: allocate_batch(q, budgets), 5) / B
        batch_values64 = median_ms(lambda: best_values(q, budgets), 5) / B
        batch_values32 = median_ms(lambda: best_values(q, budgets, dtype=np.float32), 5) / B
        span = "budgets of the day's states" if kind == "trained" else "budgets 0..187"
        print(f"batched DP, {B} instances, {kind} Q, {span} (ms per instance; OR-Tools {one_ort:.1f} ms per instance)")
        print(f"  actions + values, float64 : {batch_actions:8.3f}   ({one_ort / batch_actions:5.0f}x OR-Tools)")
        print(f"  values only, float64      : {batch_values64:8.3f}   ({one_ort / batch_values64:5.0f}x OR-Tools)")
        print(
            f"  values only, float32      : {batch_values32:8.3f}   "
            f"({one_ort / batch_values32:5.0f}x OR-Tools; training targets)"
        )


if __name__ == "__main__":
    main()
