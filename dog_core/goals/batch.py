"""One goal per episode, for a batch of episodes planned in one sampler call (a generated suite).

`GoalBatch` looks like a `Goal` to the sampler and the agent: its energy of plans [E * N, H, D]
is episode e's goal on its N plans. Term energies are reported under each term's name, NaN for
the episodes whose goal lacks that term.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from dog_core.goals.goal import Goal


@dataclass
class GoalBatch:
    goals: list[Goal]

    @property
    def terms(self) -> list:
        return [t for g in self.goals for t in g.terms]

    @property
    def needs_history(self) -> bool:
        return any(g.needs_history for g in self.goals)

    def _chunks(self, traj: torch.Tensor, history: torch.Tensor | None):
        n = len(traj) // len(self.goals)
        for e, g in enumerate(self.goals):
            h = history[e * n : (e + 1) * n] if history is not None and history.dim() == 3 else history
            yield g, traj[e * n : (e + 1) * n], h

    def energy(self, traj: torch.Tensor, history: torch.Tensor | None = None) -> torch.Tensor:
        return torch.cat([g.energy(x, h) for g, x, h in self._chunks(traj, history)])

    def excludes(self, traj: torch.Tensor) -> torch.Tensor:
        return torch.cat([g.excludes(x) for g, x, _ in self._chunks(traj, None)])

    def term_energies(self, traj: torch.Tensor, history: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        names = list(dict.fromkeys(n for g in self.goals for n in g.names))
        n = len(traj) // len(self.goals)
        out = {name: torch.full((len(traj),), float("nan"), dtype=traj.dtype, device=traj.device) for name in names}
        for e, (g, x, h) in enumerate(self._chunks(traj, history)):
            for name, v in g.term_energies(x, h).items():
                out[name][e * n : (e + 1) * n] = v
        return out

    def to_spec(self) -> str:
        return " | ".join(g.to_spec() for g in self.goals)

    def satisfied(self, states: np.ndarray) -> np.ndarray:
        """Per episode: its own goal's test (True where a goal has none)."""
        out = [g.satisfied(states[e : e + 1]) for e, g in enumerate(self.goals)]
        return np.array([True if ok is None else bool(ok[0]) for ok in out])

    def arrival(self):
        """Per episode: its own goal's arrival test (never, where a goal has no terminal term)."""
        tests = [g.arrival() for g in self.goals]

        def arrived(now: np.ndarray) -> np.ndarray:
            return np.array([bool(t(now[e : e + 1])[0]) if t is not None else False for e, t in enumerate(tests)])

        return arrived
