"""Replay buffers: one numpy ring buffer of typed records, for the Q' trainers' transitions and Q_CB's contexts.

A buffer holds one array per field of a ``NamedTuple`` type; ``add`` takes one record (one value per field),
``sample`` draws ``batch`` indices uniformly with replacement from its generator and returns the same type
with a leading batch axis on every field.
"""

from __future__ import annotations

from typing import Generic, NamedTuple, TypeVar

import numpy as np


class Transition(NamedTuple):
    """One floor step as the Q' trainers learn from it (played, or recorded in a bag)."""

    s: np.ndarray  # (N, F) features before the step
    a: np.ndarray  # (N,) new chutes
    r: np.ndarray  # (N,) the agents' rewards r_i (Section 3.1), already scaled
    s2: np.ndarray  # (N, F) features after the step
    budget2: int  # chutes free after the step
    done: bool  # the step ended the day
    group: int  # the induction group it ran under (0-based)
    kept: np.ndarray  # (N,) a_i where i's chutes were not released (still held at s')


class Batch(NamedTuple):
    """Transitions drawn from the buffer: the fields of ``Transition`` with a leading batch axis."""

    s: np.ndarray  # (B, N, F) float32
    a: np.ndarray  # (B, N) int64
    r: np.ndarray  # (B, N) float32
    s2: np.ndarray  # (B, N, F) float32
    budget2: np.ndarray  # (B,) int64
    done: np.ndarray  # (B,) float32: 1.0 where the day ended
    group: np.ndarray  # (B,) int64
    kept: np.ndarray  # (B, N) int64


R = TypeVar("R", bound=tuple)


class ReplayBuffer(Generic[R]):
    """A ring buffer of records of type ``record``: ``fields`` gives each field's (shape, dtype) per record."""

    def __init__(self, record: type[R], capacity: int, fields: dict[str, tuple[tuple[int, ...], type]],
                 rng: np.random.Generator):
        if tuple(fields) != record._fields:
            raise ValueError(f"buffer fields {tuple(fields)} are not those of {record.__name__} {record._fields}")
        self.record = record
        self.capacity = capacity
        self.arrays = [np.zeros((capacity, *shape), dtype=dtype) for shape, dtype in fields.values()]
        self.size = 0
        self.pos = 0
        self.rng = rng

    def __len__(self) -> int:
        return self.size

    def add(self, item: tuple) -> None:
        """One record, its values in the record type's field order (each is cast to its field's dtype)."""
        i = self.pos
        for arr, value in zip(self.arrays, item, strict=True):
            arr[i] = value
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch: int) -> R:
        idx = self.rng.integers(0, self.size, batch)
        return self.record(*(arr[idx] for arr in self.arrays))


def transition_buffer(capacity: int, n_agents: int, n_features: int, seed=0) -> ReplayBuffer[Batch]:
    """The Q' trainers' buffer: ``add`` takes a ``Transition``, ``sample`` gives a ``Batch``."""
    N, F = n_agents, n_features
    fields = {
        "s": ((N, F), np.float32), "a": ((N,), np.int64), "r": ((N,), np.float32), "s2": ((N, F), np.float32),
        "budget2": ((), np.int64), "done": ((), np.float32), "group": ((), np.int64), "kept": ((N,), np.int64),
    }
    return ReplayBuffer(Batch, capacity, fields, np.random.default_rng(seed))
