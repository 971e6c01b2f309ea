"""The joint action under the chute budget (Section 3.4): the integer program

    maximise  sum_i Q'(i, s_i, a_i)   subject to  sum_i a_i <= M,  a_i in {0..a_max}

``q[i, a]`` is agent i's Q' value for "a new chutes". Two exact solvers:

* ``solver="dp"``: a dynamic program over agents and chutes (the multiple-choice knapsack), with two exact
  shortcuts: actions that a smaller action dominates are never needed, and when the agents' unconstrained
  best actions fit the budget they are the answer;
* ``solver="ortools"``: the same integer program, one-hot binaries per agent, solved by SCIP through
  OR-Tools with a zero optimality gap.

``allocate_batch`` / ``best_values`` solve many instances at once (the TD targets of a minibatch) with the same DP,
compiled by numba: a gradient update solves 256 such programs of 120 agents, and a loop of numpy calls over agents
and actions spent most of its time on the calls.
Ties go to fewer chutes, so the DP is deterministic.
"""

from __future__ import annotations

import numba
import numpy as np

SOLVERS = ("dp", "ortools")


class AllocationError(ValueError):
    """Bad input to the allocation: the message names what is wrong."""


def _check_q(q, batched: bool) -> np.ndarray:
    arr = np.asarray(q, dtype=np.float64)
    want = 3 if batched else 2
    if arr.ndim != want:
        shape = "(instances, agents, actions)" if batched else "(agents, actions)"
        raise AllocationError(f"q must be a {want}-d array {shape}, got shape {arr.shape}")
    if arr.shape[-1] < 1 or arr.shape[-2] < 1:
        raise AllocationError(f"q needs at least one agent and one action, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise AllocationError(f"q has a non-finite value {arr[tuple(bad)]} at index {tuple(int(i) for i in bad)}")
    return arr


def _check_budget(budget) -> int:
    if isinstance(budget, (bool, np.bool_)) or not isinstance(budget, (int, np.integer)):
        if isinstance(budget, (float, np.floating)) and float(budget).is_integer():
            budget = int(budget)
        else:
            raise AllocationError(f"budget must be a whole number of chutes, got {budget!r}")
    if budget < 0:
        raise AllocationError(f"budget must be >= 0, got {budget}")
    return int(budget)


def objective(q: np.ndarray, actions: np.ndarray) -> float:
    q = np.asarray(q, dtype=np.float64)
    return float(q[np.arange(q.shape[0]), np.asarray(actions)].sum())


def allocate(q, budget, solver: str = "dp") -> np.ndarray:
    """Best joint action (int64, one per agent) for per-agent Q' values ``q`` under ``budget`` chutes."""
    q = _check_q(q, batched=False)
    budget = _check_budget(budget)
    if solver == "dp":
        return _dp_single(q, budget)
    if solver == "ortools":
        return _ortools(q, budget)
    raise AllocationError(f"unknown solver {solver!r} (choose from {', '.join(SOLVERS)})")


def _dp_single(q: np.ndarray, budget: int) -> np.ndarray:
    N, A1 = q.shape
    greedy = np.argmax(q, axis=1)  # first (smallest) maximiser: ties go to fewer chutes
    if greedy.sum() <= budget:
        return greedy.astype(np.int64)
    # Exact reductions. Give agent i a share b_i of the budget and let it take its best action within
    # the share: its value is r_i(b) = max_{a <= b} q_i(a), non-decreasing in b. No agent needs more than
    # its greedy action, and an agent whose greedy action is 0 needs nothing, so only the "active" agents
    # compete. Active agents whose r_i is concave are merged into one aggregate (the best k units of all
    # their marginal gains, which respects each agent's prefix); a DP over the other agents and one
    # max-plus convolution with the aggregate finish the job.
    active = np.flatnonzero(greedy > 0)
    M = budget
    r = np.maximum.accumulate(q[active], axis=1)[:, : min(A1, M + 1)]
    gains = np.diff(r, axis=1)  # (n, K-1), >= 0
    concave = np.all(gains[:, 1:] <= gains[:, :-1], axis=1) if gains.shape[1] > 1 else np.ones(len(active), bool)
    conc, nonc = active[concave], active[~concave]
    r_conc, r_nonc = r[concave], r[~concave]
    # aggregate of the concave agents: F(k) = sum r_i(0) + the k largest marginal gains
    g = gains[concave].ravel()
    owner = np.repeat(np.arange(len(conc)), gains.shape[1])
    order = np.argsort(-g, kind="stable")
    kmax = min(M, int((g > 0).sum()))
    F = r_conc[:, 0].sum() + np.concatenate([[0.0], np.cumsum(g[order[:kmax]])])
    # DP over the non-concave agents on the chute axis 0..M (index M+1 is a -inf sentinel)
    K = r_nonc.shape[1] if len(nonc) else 1
    m_idx = np.arange(M + 1)[:, None] - np.arange(K)[None, :]
    m_idx = np.where(m_idx >= 0, m_idx, M + 1)
    v = np.zeros(M + 2)
    v[M + 1] = -np.inf
    choice = np.empty((len(nonc), M + 1), dtype=np.int16)
    rows = np.arange(M + 1)
    for j in range(len(nonc)):
        cand = v[m_idx] + r_nonc[j]
        c = np.argmax(cand, axis=1)
        choice[j] = c
        v[: M + 1] = cand[rows, c]
    # combine: total(M) = max_k v(M - k) + F(k)
    k = np.arange(kmax + 1)
    k_best = int(np.argmax(v[M - k] + F))
    share = np.zeros(N, dtype=np.int64)
    np.add.at(share, conc[owner[order[:k_best]]], 1)
    m = M - k_best
    for j in range(len(nonc) - 1, -1, -1):
        b = int(choice[j, m])
        share[nonc[j]] = b
        m -= b
    # each agent takes its best action within its share (first maximiser: fewer chutes on ties)
    out = np.zeros(N, dtype=np.int64)
    for_idx = np.flatnonzero(share > 0)
    if for_idx.size:
        sub = q[for_idx]
        mask = np.arange(A1)[None, :] <= share[for_idx][:, None]
        out[for_idx] = np.argmax(np.where(mask, sub, -np.inf), axis=1)
    return out


def _ortools(q: np.ndarray, budget: int) -> np.ndarray:
    from ortools.linear_solver import pywraplp

    N, A1 = q.shape
    solver = pywraplp.Solver.CreateSolver("SCIP")
    if solver is None:
        raise RuntimeError("OR-Tools was built without SCIP")
    x = [[solver.BoolVar(f"x_{i}_{a}") for a in range(A1)] for i in range(N)]
    for i in range(N):
        solver.Add(solver.Sum(x[i]) == 1)
    solver.Add(solver.Sum([a * x[i][a] for i in range(N) for a in range(1, A1)]) <= budget)
    solver.Maximize(solver.Sum([float(q[i, a]) * x[i][a] for i in range(N) for a in range(A1)]))
    params = pywraplp.MPSolverParameters()
    params.SetDoubleParam(params.RELATIVE_MIP_GAP, 0.0)
    status = solver.Solve(params)
    if status != pywraplp.Solver.OPTIMAL:
        raise RuntimeError(f"OR-Tools did not prove optimality (status {status}) for {N} agents, budget {budget}")
    return np.array([int(np.argmax([x[i][a].solution_value() for a in range(A1)])) for i in range(N)], dtype=np.int64)


def _check_budgets(budgets, n: int) -> np.ndarray:
    b = np.asarray(budgets)
    if b.shape != (n,):
        raise AllocationError(f"budgets must have one entry per instance ({n}), got shape {b.shape}")
    if b.dtype.kind == "f":
        if not np.all(np.isfinite(b)) or not np.all(b == np.round(b)):
            raise AllocationError("budgets must be whole numbers of chutes")
    elif b.dtype.kind not in "iu":
        raise AllocationError(f"budgets must be integers, got {b.dtype}")
    b = b.astype(np.int64)
    if np.any(b < 0):
        raise AllocationError(f"budgets must be >= 0, got {int(b.min())}")
    return b


def allocate_batch(
    q, budgets, want_actions: bool = True, dtype=np.float64, marginal: bool = False
) -> tuple[np.ndarray | None, np.ndarray] | tuple[np.ndarray | None, np.ndarray, np.ndarray]:
    """Many instances at once: q (B, N, A+1), budgets (B,) -> (actions (B, N) or None, values (B,)).

    The DP over agents, compiled (numba) and run instance by instance, each on its own chute axis: no agent
    needs more chutes than its unconstrained best action, so instance k's axis stops at min(budget + 1, sum of
    its best actions) and agent i's loop at its own best action. ``dtype=np.float32`` for training targets (the
    network's precision). With ``marginal=True`` also returns the value of one more chute, V(budget+1) -
    V(budget) (the budget's shadow price), as a third array.
    """
    q = np.ascontiguousarray(_check_q(q, batched=True).astype(dtype, copy=False))
    B, N, A1 = q.shape
    greedy = np.argmax(q, axis=2)
    budgets = _check_budgets(budgets, B)
    b = np.minimum(budgets, greedy.sum(axis=1))
    b_plus = np.minimum(budgets + 1, greedy.sum(axis=1))
    actions = np.zeros((B, N), dtype=np.int64)
    values, upper = np.zeros(B), np.zeros(B)
    _dp_kernel(q, greedy, b, b_plus, want_actions, actions, values, upper)
    out = actions if want_actions else None
    if marginal:
        return out, values, upper - values
    return out, values


@numba.njit(cache=True, nogil=True)
def _dp_kernel(q, greedy, b, b_plus, want_actions, actions, values, upper):
    """v[m]: the best value of agents 0..i with at most m chutes, in q's dtype (the same additions, in the same
    order, as a DP in numpy would make). A larger action replaces a smaller one only if strictly better, so
    ties go to fewer chutes."""
    B, N, A1 = q.shape
    width = int(b_plus.max()) + 1 if B else 1
    v = np.zeros(width, dtype=q.dtype)
    new = np.zeros(width, dtype=q.dtype)
    choice = np.zeros((N, width), dtype=np.int16)
    for k in range(B):
        M = b_plus[k]
        v[: M + 1] = 0
        for i in range(N):
            base = q[k, i, 0]
            for m in range(M + 1):
                new[m] = v[m] + base
                choice[i, m] = 0
            for a in range(1, min(greedy[k, i], M) + 1):
                qa = q[k, i, a]
                for m in range(a, M + 1):
                    c = v[m - a] + qa
                    if c > new[m]:
                        new[m] = c
                        choice[i, m] = a
            v, new = new, v
        values[k] = v[b[k]]
        upper[k] = v[M]
        if want_actions:
            m = b[k]
            for i in range(N - 1, -1, -1):
                a = choice[i, m]
                actions[k, i] = a
                m -= a


def best_values(q, budgets, dtype=np.float64) -> np.ndarray:
    """max over feasible joint actions of sum_i q[b, i, a_i], for each instance b (the VDN TD target)."""
    return allocate_batch(q, budgets, want_actions=False, dtype=dtype)[1]
