"""Gymnasium-robotics' AdroitHandDoor-v1 as a world: the Adroit hand and the door, data from a
scripted behaviour policy, and the paper's door goals (keep closed, open, open to an angle)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dog_core.errors import DogError
from dog_core.goals import parse_goal
from dog_core.goals.terms import Bound
from dog_core.planning.agent import AgentConfig, Rollout
from dog_core.planning.guided import SamplerSettings
from dog_core.worlds.base import DrawSpec, NoSuite, Scenario, Scene, no_such
from dog_core.worlds.door.datasets import LEVELS
from dog_core.worlds.door.env import ACTION_DIMS, ENV_ID, HINGE_MAX, STATE_DIMS, make_door_env
from dog_core.worlds.door.episodes import DoorEpisodes
from dog_core.worlds.door.metrics import door_line, door_metrics, plot_door
from dog_core.worlds.door.scenarios import DOOR_SCENARIOS

DOOR = Scene(
    name="door",
    family="door",
    env_id=ENV_ID,
    state_dims=STATE_DIMS,
    action_dims=ACTION_DIMS,
    max_episode_steps=200,
    default_dataset_id=LEVELS["planner"][0],
    executor_dataset_id=LEVELS["executor"][0],
    dt=0.01,
    plan_horizon=32,
    plan_stride=4,
    executor_max_delta=4,
    kinematic_positions=None,
    predict="x0",
    diffusion_steps=100,
    train_steps=(12_000, 10_000),
    ends_on_arrival=False,
)
"""Plans look 124 env steps (1.24 s of the 2 s episode) ahead, 4 env steps per plan step: far
enough that a plan from the closed door reaches the door opened. The observation has no
velocities, so the planner gets no kinematic residuals; it predicts x0 on a 100-step schedule,
as the hopper's does. Episodes run all 200 steps (D4RL's door protocol): the door's goals are
states to reach and hold, so an arrival does not end one."""

GENERIC_FLAGS = ("steps", "seed", "dataset_id", "action_noise", "workers", "level")
"""The `generate` flags the door takes; the others belong to other worlds."""


class DoorWorld(NoSuite):
    """AdroitHandDoor-v1: episode e of seed s starts from the env's reset with seed 1000 s + e (the
    hand at rest, the door closed and placed at random) and runs 200 steps."""

    def __init__(self) -> None:
        self.scene = DOOR
        self.draw = DrawSpec(floor_dims=None, view="door")

    obstacle_avoid = ""
    """Nothing to place obstacles on: the door scene is the hand, the door and its frame."""
    bench_scenarios = ("open", "keep-closed")
    reward_table = None

    def make_env(self, **kwargs):
        return make_door_env(**kwargs)

    def sampler_defaults(self) -> SamplerSettings:
        return SamplerSettings(samples=8, method="ddim", steps=10, scale=0.1)

    def agent_defaults(self) -> AgentConfig:
        """Replan every 32 env steps, warm, each replan inpainting the 16 plan steps (64 env steps)
        the hand has just executed: the observation has no velocities, and from the current state
        alone the planner's plans from a half-open door began with it shut (docs/door.md, "Why
        the plans need the past")."""
        return AgentConfig(replan_every=32, max_steps=200, warm_start=True, path_velocity=0.0, context=16)

    def start_state(self, start: tuple[float, ...] | None) -> np.ndarray:
        if start is not None:
            raise no_such(self.scene.name, "--start", "every door episode starts from the env's reset")
        return DoorEpisodes(self.make_env(), [0]).observe()[0].astype(np.float64)

    def episodes(
        self, n: int, seed: int, start: tuple[float, ...] | None = None, obstacles: tuple[str, ...] = ()
    ) -> DoorEpisodes:
        if start is not None:
            self.start_state(start)
        if obstacles:
            raise no_such(self.scene.name, "--obstacle", "the door scene has nothing to place obstacles in")
        return DoorEpisodes(self.make_env(), [seed * 1000 + e for e in range(n)])

    def scenarios(self) -> dict[str, Scenario]:
        return DOOR_SCENARIOS

    def check_goal(self, goal_spec: str, obstacles: tuple[str, ...]) -> None:
        """Refuse obstacles, and a hinge angle the door cannot reach (outside 0-1.57 rad)."""
        if obstacles:
            raise no_such(self.scene.name, "--obstacle", "the door scene has nothing to place obstacles in")
        goal = parse_goal(goal_spec, self.scene.state_dims)
        goal.check_consistent()
        for term in goal.terms:
            angle = getattr(term, "targets", {}).get("hinge")
            if isinstance(term, Bound) and term.dim == "hinge":
                angle = term.level
            if angle is not None and not 0.0 <= angle <= HINGE_MAX:
                raise DogError(f"{term.to_spec()}: the door's hinge turns from 0 to {HINGE_MAX:g} rad, not {angle:g}")

    def metrics(self, scenario: Scenario, rollout: Rollout, batch: DoorEpisodes) -> dict:
        return door_metrics(scenario.goal, rollout)

    def summary_line(self, m: dict) -> str:
        return door_line(m)

    def plot(self, results: list, path: str) -> None:
        plot_door(results, path)

    def recorder(
        self, path: str | Path, checkpoint: str, recording_name: str, trail_every: int = 1, obstacles=(), blueprint=True
    ):
        from dog_core.recording import scene_recorder
        from dog_core.worlds.door.recording import DoorRecordingView

        view = DoorRecordingView(self.make_env().unwrapped)
        return scene_recorder(path, self.scene, view, checkpoint, recording_name, obstacles, blueprint)

    def language(self):
        from dog_core.worlds.door.language import door_sheet

        return door_sheet()

    def pd_controller(self) -> None:
        return None

    def generate_command(self, dataset_id: str) -> str | None:
        for level, (level_id, _) in LEVELS.items():
            if dataset_id == level_id:
                return f"python -m dog_core generate --scene door --level {level}"
        return None

    def generate(self, config, progress: bool) -> None:
        """Record the scripted behaviour policy's episodes (`dog_core/worlds/door/datasets.py`)."""
        from dog_core.worlds.door.datasets import DoorGenerateConfig, generate

        if config.episode_steps is not None:
            raise no_such(self.scene.name, "--episode-steps", "every door episode is the env's 200 steps")
        for flag, value in vars(config).items():
            if flag not in (*GENERIC_FLAGS, "scene", "quiet") and value not in (None, False):
                raise no_such(self.scene.name, f"--{flag.replace('_', '-')}", "it is another world's flag")
        level = config.level or ("planner" if config.dataset_id else "all")  # a named dataset: the planner's kind
        levels = list(LEVELS) if level == "all" else [x.strip() for x in level.split(",")]
        unknown = [x for x in levels if x not in LEVELS]
        if unknown:
            raise DogError(f"--level {', '.join(unknown)}: the door's levels are {', '.join(LEVELS)} or all")
        if config.dataset_id and len(levels) > 1:
            raise DogError("--dataset-id names one dataset: give it with one --level (planner or executor)")
        defaults = DoorGenerateConfig()
        for level in levels:
            level_id, noise = LEVELS[level]
            cfg = DoorGenerateConfig(
                steps=defaults.steps if config.steps is None else config.steps,
                seed=config.seed,
                action_noise=noise if config.action_noise is None else config.action_noise,
                workers=defaults.workers if config.workers is None else config.workers,
                dataset_id=config.dataset_id or level_id,
            )
            report = generate(cfg, progress=progress)
            print(f"wrote dataset {report}")


def worlds() -> list[DoorWorld]:
    return [DoorWorld()]
