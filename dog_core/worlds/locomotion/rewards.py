"""The reward table: DOG guided towards speed against behaviour cloning and the dataset, per D4RL-style
level of a locomotion body (the hopper, HalfCheetah, Walker2d), each level with its own planner,
executor and BC baseline (assets/checkpoints/<body>-<level>)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dog_core.errors import DogError
from dog_core.planning.agent import AgentConfig, Rollout
from dog_core.planning.guided import SamplerSettings
from dog_core.worlds.base import ASSETS, Scenario
from dog_core.worlds.locomotion.datasets import DataBody, dataset_id_for
from dog_core.worlds.locomotion.metrics import episode_metrics, normalized_return, summarize

LEVELS = ("medium", "medium-replay", "medium-expert")
LEVEL_CHECKPOINTS = {level: f"hopper-{level}" for level in LEVELS}
"""Checkpoint directory (under assets/checkpoints) trained on each hopper level. The scene's own
`hopper` (the scenarios' and the playground's) is trained on `speeds`, whose behaviour stands and varies."""
PAPER_SCORES = {"medium": (52.9, 83.8), "medium-replay": (18.1, 94.2), "medium-expert": (52.5, 111.2)}
"""The paper's (BC, DOG) normalised returns on D4RL's Hopper datasets, for the README's table."""
TALL_Z = 1.5
"""The torso height (m) the reward table's guard asks plans to stay above: higher than the level
models' own gait (~1.2 m), so it is a steady pull up, not only a floor."""
REWARD_GOAL = Scenario(
    "rewards",
    f"maximize:vx ; above:z={TALL_Z:g},w=1000",
    scale=0.1,
    description="towards speed, standing tall, as the paper's reward rows",
)
"""The hopper reward table's goal. Speed alone (`maximize:vx`) ran the level models' plans into a
crouch (mean z ~1.1 m) that collapsed sooner than BC (medium-replay: after ~138 steps against BC's
~216); the guard keeps the plans' torso up and DOG stands longer than BC on every level (docs/hopper.md)."""


def run_policy(policy, world, episodes: int, seed: int = 0, max_steps: int = 1000) -> dict[str, np.ndarray]:
    """E episodes of a state -> action policy (the BC baseline), from the same starts as the planner's."""
    import torch

    batch = world.episodes(episodes, seed)
    d, a = len(world.scene.state_dims), len(world.scene.action_dims)
    x0 = batch.x()
    alive = np.ones(episodes, dtype=bool)
    rewards = np.zeros((episodes, max_steps))
    states = np.full((episodes, max_steps + 1, d), np.nan, dtype=np.float32)
    done_step = np.full(episodes, max_steps)
    terminated = np.zeros(episodes, dtype=bool)
    states[:, 0] = batch.observe()
    for t in range(max_steps):
        act = policy.act(torch.from_numpy(batch.observe())).numpy().astype(np.float64)
        for e in np.nonzero(alive)[0]:
            rewards[e, t], fell = batch.step(e, act[e])
            if fell:
                terminated[e], done_step[e] = True, t + 1
        states[alive, t + 1] = batch.observe()[alive]
        alive &= ~terminated
        if not alive.any():
            break
    rollout = Rollout(
        states, np.zeros((episodes, 0, a)), done_step, np.zeros(episodes, bool), rewards=rewards, terminated=terminated
    )
    table = world.reward_table
    return episode_metrics(rollout, batch.x() - x0, world.scene.dt, table.z_dim, table.refs)


@dataclass(frozen=True)
class RewardTable:
    """A body's reward table, as the `rewards` command runs it: per level, the dataset's own
    normalised return, BC's and DOG's (with `goal`) from executed episodes."""

    data: DataBody
    goal: Scenario
    paper_scores: dict[str, tuple[float, float]]
    """The paper's (BC, DOG) normalised returns on D4RL's datasets of the body, per level."""
    z_dim: int
    levels: tuple[str, ...] = LEVELS

    @property
    def refs(self) -> tuple[float, float]:
        return (self.data.ref_min_score, self.data.ref_max_score)

    def checkpoint_dir(self, level: str):
        return ASSETS / "checkpoints" / f"{self.data.name}-{level}"

    def dataset_id(self, level: str) -> str:
        return dataset_id_for(level, body=self.data)

    def parse_levels(self, text: str) -> list[str]:
        """`--levels`: a comma list of the reward table's levels."""
        levels = [lv.strip() for lv in text.split(",") if lv.strip()]
        for lv in levels:
            if lv not in self.levels:
                raise DogError(f"unknown level {lv!r}; known: {', '.join(self.levels)}")
        return levels

    def run(
        self,
        world,
        levels: list[str],
        episodes: int,
        settings: SamplerSettings,
        agent_config: AgentConfig,
        goal: Scenario | None = None,
        seed: int = 0,
        on_line: Callable[[str], None] = print,
        device=None,
    ) -> dict:
        """Per level: the dataset's own normalised return, BC's and DOG's over `episodes` episodes,
        the networks on `device` (None: the CPU)."""
        from dog_core.data.loader import load_offline_dataset
        from dog_core.evaluation.evaluate import evaluate_scenario
        from dog_core.models.bc import load_bc
        from dog_core.models.executor import load_executor
        from dog_core.planning.planner import DiffusionPlanner

        goal = self.goal if goal is None else goal
        report = {}
        for lv in levels:
            directory, dataset_id = self.checkpoint_dir(lv), self.dataset_id(lv)
            hint = (
                f"python -m dog_core train --scene {world.scene.name} --dataset-id {dataset_id} --out {directory} "
                "[--baseline]"
            )
            dataset = load_offline_dataset(dataset_id, make_command=world.generate_command(dataset_id))
            if dataset.returns is None:
                raise DogError(f"dataset {dataset.dataset_id!r} records no rewards")
            data_score = float(normalized_return(dataset.returns, self.refs).mean())
            t0 = time.perf_counter()
            planner = DiffusionPlanner.load(directory, hint=hint, device=device)
            executor = load_executor(directory, hint=hint, device=device)
            world.scene.check_model(directory, planner, executor)
            dog = evaluate_scenario(world, planner, executor, goal, episodes, settings, agent_config, seed=seed)
            bc_policy = load_bc(directory, hint=hint, device=device)
            bc = summarize(run_policy(bc_policy, world, episodes, seed, agent_config.max_steps))
            paper_bc, paper_dog = self.paper_scores[lv]
            row = {
                "dataset_id": dataset.dataset_id,
                "dataset_normalized_return": data_score,
                "bc": bc,
                "dog": dog.metrics,
                "paper": {"bc": paper_bc, "dog": paper_dog},
                "seconds": time.perf_counter() - t0,
            }
            report[lv] = row
            m = dog.metrics
            on_line(
                f"{lv:14s} dataset {data_score:6.1f}  BC {bc['normalized_return_mean']:6.1f} +- "
                f"{bc['normalized_return_std']:4.1f} (falls {100 * bc['fall_rate']:3.0f}%)  DOG "
                f"{m['normalized_return_mean']:6.1f} +- {m['normalized_return_std']:4.1f} (falls "
                f"{100 * m['fall_rate']:3.0f}%)  paper BC {paper_bc:.1f} DOG {paper_dog:.1f}  ({row['seconds']:.0f} s)"
            )
        return report
