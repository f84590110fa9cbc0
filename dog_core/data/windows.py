"""Training samples cut from offline episodes: planner windows and executor pairs.

Planner windows are H states at stride k (plan step i is i*k env steps after step 0), never
crossing an episode end. Executor samples are the paper's HER-style (s, a, s') triples: s' lies
Δ ~ Uniform(1..T_a) steps after s within the same episode, and a is the action recorded at s.
Both index one flat array of all episodes, so sampling a batch is a single gather.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dog_core.data.loader import OfflineDataset
from dog_core.errors import DogError


@dataclass
class FlatEpisodes:
    """All episodes' states and actions concatenated, with each step's episode end."""

    states: np.ndarray  # [sum(T_k + 1), D]
    actions: np.ndarray  # [sum(T_k + 1), A]; the row at each episode's last state is unused
    episode_start: np.ndarray  # [num_episodes] index of each episode's first state
    episode_last: np.ndarray  # [num_episodes] index of each episode's last state

    @classmethod
    def from_dataset(cls, dataset: OfflineDataset) -> FlatEpisodes:
        lengths = np.array([len(o) for o in dataset.observations])
        starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        states = np.concatenate(dataset.observations).astype(np.float32)
        a_dim = dataset.actions[0].shape[1]
        actions = np.zeros((len(states), a_dim), dtype=np.float32)
        for s, a in zip(starts, dataset.actions):
            actions[s : s + len(a)] = a
        return cls(states=states, actions=actions, episode_start=starts, episode_last=starts + lengths - 1)


class PlannerWindows:
    """Every window of `horizon` states at `stride` that fits inside one episode."""

    def __init__(self, flat: FlatEpisodes, horizon: int, stride: int = 1) -> None:
        if horizon < 1 or stride < 1:
            raise DogError(f"horizon and stride must be >= 1, got horizon={horizon}, stride={stride}")
        self.flat, self.horizon, self.stride = flat, horizon, stride
        span = (horizon - 1) * stride
        starts = [
            np.arange(s, last - span + 1) for s, last in zip(flat.episode_start, flat.episode_last) if last - s >= span
        ]
        if not starts:
            raise DogError(
                f"no episode is long enough for a window of {horizon} states at stride {stride} ({span + 1} env steps)"
            )
        self.starts = np.concatenate(starts)
        self.offsets = np.arange(horizon) * stride

    def __len__(self) -> int:
        return len(self.starts)

    def indices(self, which: np.ndarray) -> np.ndarray:
        """Flat state indices [B, H] of windows number `which`."""
        return self.starts[which][:, None] + self.offsets[None, :]

    def sample(self, batch: int, rng: np.random.Generator) -> np.ndarray:
        """A batch of windows [B, H, D] drawn uniformly."""
        which = rng.integers(len(self.starts), size=batch)
        return self.flat.states[self.indices(which)]


class ExecutorSamples:
    """(s, a, s', Δ) with Δ ~ Uniform(1..max_delta) and s' = Δ steps after s in the same episode."""

    def __init__(self, flat: FlatEpisodes, max_delta: int) -> None:
        if max_delta < 1:
            raise DogError(f"max_delta (T_a) must be >= 1, got {max_delta}")
        self.flat, self.max_delta = flat, max_delta
        n = len(flat.states)
        episode_of = np.repeat(np.arange(len(flat.episode_start)), flat.episode_last - flat.episode_start + 1)
        self.last_of = flat.episode_last[episode_of]  # [N] last state index of each state's episode
        self.sources = np.nonzero(np.arange(n) < self.last_of)[0]  # states that have an action
        if len(self.sources) == 0:
            raise DogError("the dataset has no transitions")

    def reach(self) -> np.ndarray:
        """Per state dim, the largest |s' - s| over every pair 1..T_a steps apart: how far the data
        ever moves in the time the executor is trained to cover ([D])."""
        f, out = self.flat, np.zeros(self.flat.states.shape[1], dtype=np.float64)
        for d in range(1, self.max_delta + 1):
            src = self.sources[self.sources + d <= self.last_of[self.sources]]
            if len(src):
                out = np.maximum(out, np.abs(f.states[src + d] - f.states[src]).max(axis=0))
        return out.astype(np.float32)

    def sample(self, batch: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Arrays s [B, D], a [B, A], s' [B, D], Δ [B]."""
        src = np.empty(batch, dtype=np.int64)
        delta = np.empty(batch, dtype=np.int64)
        todo = np.arange(batch)
        while len(todo):  # rejection: redraw pairs whose s' would fall past the episode end
            s = self.sources[rng.integers(len(self.sources), size=len(todo))]
            d = rng.integers(1, self.max_delta + 1, size=len(todo))
            ok = s + d <= self.last_of[s]
            src[todo[ok]], delta[todo[ok]] = s[ok], d[ok]
            todo = todo[~ok]
        f = self.flat
        return f.states[src], f.actions[src], f.states[src + delta], delta
