"""What a world is: a `Scene` (the data every layer may read) and the `World` protocol a world's
folder implements (everything that differs between worlds).

The generic layers (models, goals, planning, data, recording, training) read only a `Scene`'s
fields; the commands and the playground reach a world through `dog_core.worlds.registry`, never
by branching on its name. A world folder (`dog_core/worlds/<family>/`) exposes one `World` per
scene it serves and registers them in the registry.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from dog_core.errors import DogError

if TYPE_CHECKING:
    import gymnasium as gym

    from dog_core.planning.agent import AgentConfig, Rollout
    from dog_core.planning.episodes import EpisodeBatch
    from dog_core.planning.guided import SamplerSettings
    from dog_core.recording import RerunRecorder

ASSETS = Path(__file__).resolve().parent.parent.parent / "assets"


@dataclass(frozen=True)
class Scene:
    """One scene's data: its env, named state layout, plan shape and where its model lives."""

    name: str
    family: str
    """The world folder that serves it (`maze`, `hopper`)."""
    env_id: str
    state_dims: tuple[str, ...]
    action_dims: tuple[str, ...]
    max_episode_steps: int
    default_dataset_id: str
    executor_dataset_id: str | None = None
    """The executor's own dataset, where the world records one; None: the planner's. An inverse
    dynamics model learns from data whose actions vary given the states, which a near-deterministic
    scripted policy's do not (the door's: the same behaviours recorded with more action noise)."""
    dt: float = 0.01
    """Seconds per env step (MuJoCo timestep x frame skip)."""
    plan_horizon: int = 64
    """The planner's default H for this scene (states per plan)."""
    plan_stride: int = 2
    """The planner's default k (env steps per plan step)."""
    executor_max_delta: int = 2
    """The executor's default T_a."""
    kinematic_positions: tuple[str, ...] | None = None
    """Position dims whose (q, vq) pair feeds the planner's kinematic residuals; None: every pair."""
    predict: str = "v"
    """What the planner's network predicts ('v', 'x0', 'epsilon'; see DiffusionConfig)."""
    diffusion_steps: int = 1000
    """N, the planner's noise schedule length."""
    known_prefix: int = 0
    """Past plan steps the planner learns to continue from (`DiffusionConfig.known_prefix`)."""
    train_steps: tuple[int, int] = (12_000, 20_000)
    """Default training steps of (planner, executor), sized for the time budget on 2 CPU cores."""
    ends_on_arrival: bool = True
    """Whether an episode ends once its goal's terminal terms hold (`evaluate --go-on` runs it on);
    False where the world's protocol fixes the episode's length (the door's goals are states to
    reach and hold)."""
    checkpoint: str | None = None
    """The shipped default checkpoint (under assets/checkpoints) where it is not named after the
    scene (a locomotion body's is its medium-expert level's)."""
    fast_checkpoint: str | None = None
    """A shipped checkpoint (under assets/checkpoints) with a planner made for interactive replanning,
    which the playground loads instead of the default; None: the playground uses the default too."""

    @property
    def state_dim(self) -> int:
        return len(self.state_dims)

    @property
    def checkpoint_dir(self) -> Path:
        """Where the shipped default model for this scene lives."""
        return ASSETS / "checkpoints" / (self.checkpoint or self.name)

    @property
    def playground_checkpoint_dir(self) -> Path:
        """The model the playground loads: the fast one where the scene ships one (docs/benchmarks.md)."""
        return ASSETS / "checkpoints" / self.fast_checkpoint if self.fast_checkpoint else self.checkpoint_dir

    def check_model(self, directory: str | Path, planner, executor=None) -> None:
        """Refuse a model trained on another scene's states or actions (a hopper checkpoint given to
        the door), in one line, before it is asked for a plan."""
        dims = tuple(planner.state_dims)
        if dims != self.state_dims:
            trained = f"trained for scene {planner.meta.get('scene', '?')!r}"
            if len(dims) != self.state_dim:
                shown = ", ".join(dims[:6]) + (", ..." if len(dims) > 6 else "")
                why = f"plans {len(dims)}-dim states ({shown}; {trained}), not the {self.state_dim} of"
            else:
                k = next(i for i, (a, b) in enumerate(zip(dims, self.state_dims)) if a != b)
                why = f"plans state dim {k} as {dims[k]!r} ({trained}), where it is {self.state_dims[k]!r} in"
            raise DogError(f"the planner in {directory} {why} scene {self.name!r}")
        if executor is not None and (executor.config.state_dim, executor.config.action_dim) != (
            self.state_dim,
            len(self.action_dims),
        ):
            raise DogError(
                f"the executor in {directory} maps {executor.config.state_dim}-dim states to "
                f"{executor.config.action_dim} actions, not the {self.state_dim} and {len(self.action_dims)} of "
                f"scene {self.name!r}"
            )

    def dim_index(self, name: str) -> int:
        """Index of a named state dim, with an error listing the valid names."""
        if name not in self.state_dims:
            raise DogError(f"scene {self.name!r} has no state dim {name!r}; dims: {', '.join(self.state_dims)}")
        return self.state_dims.index(name)

    def dim_indices(self, names: tuple[str, ...]) -> tuple[int, ...]:
        return tuple(self.dim_index(n) for n in names)


@dataclass(frozen=True)
class Scenario:
    """A named goal, the solid obstacles it is run with, and how it is measured.

    A scenario may carry sampler and agent settings of its own (`scale`, `agent`: replan_every,
    warm_start, lookahead, held_dims) for experiments; the shipped ones carry none, so each runs
    with the world's defaults like a goal a user types. The CLI's flags override them for all."""

    name: str
    goal: str
    obstacles: tuple[str, ...] = ()
    scale: float | None = None
    """A guidance scale of its own (an option for experiments; the shipped scenarios have none):
    None runs it at the world's default sampler's, as every typed goal runs."""
    description: str = ""
    """One line saying what it asks, for the tables and the JSON. Success is the goal's own test
    (`Goal.satisfied`): no scenario has a rule of its own."""
    target: tuple[float, ...] | None = None
    """The point whose final distance is reported, where there is one."""
    agent: dict[str, Any] = field(default_factory=dict, compare=False)
    """`AgentConfig` fields of its own (held dims by name); empty: the world's."""

    def sampler(self, base: SamplerSettings) -> SamplerSettings:
        """`base` (the world's defaults with the CLI's flags) at the scenario's own scale, if it has one."""
        return base if self.scale is None else replace(base, scale=self.scale)


@dataclass(frozen=True)
class DrawSpec:
    """What the playground needs to know to draw a world without knowing which one it is."""

    floor_dims: tuple[str, str] | None
    """The state dims a click on the floor sets (a target), or None where clicks set nothing."""
    view: str
    """The playground view (`playground/views/<view>.py`) that draws this world and adds its controls."""


@dataclass(frozen=True)
class DimInfo:
    """What one named state dim means, for a reader who has only its name: a language model
    turning a sentence into a goal (`dog_core.language`)."""

    name: str
    meaning: str
    unit: str
    low: float
    high: float
    """The range the world's data and physics keep it in (a goal outside it cannot be met)."""


@dataclass(frozen=True)
class LanguageSheet:
    """What a world tells a language model about itself, declared once in the world: the task in
    one paragraph, every state dim's meaning, and worked examples (sentence, spec, explanation)."""

    task: str
    dims: tuple[DimInfo, ...]
    examples: tuple[tuple[str, str, str], ...]


class World(Protocol):
    """Everything that differs between worlds, for one scene."""

    scene: Scene
    draw: DrawSpec
    obstacle_avoid: str
    """The avoid term's parameters (margin, weight) every solid obstacle adds to a goal."""
    bench_scenarios: tuple[str, ...]
    """The scenarios `bench` times (the first) and scores (those with a success test)."""
    reward_table: Any | None
    """What `rewards` runs for this world (levels, goal, baseline), or None where it has none."""

    def make_env(self, **kwargs) -> gym.Env: ...

    def sampler_defaults(self) -> SamplerSettings:
        """The sampler `evaluate`, `rewards` and the playground start from."""

    def agent_defaults(self) -> AgentConfig:
        """The closed loop's settings for this world (replan interval, warm start, episode length...)."""

    def start_state(self, start: tuple[float, ...] | None) -> np.ndarray:
        """The full start state for `--start` (None: the world's default start); one-line error if invalid."""

    def episodes(
        self, n: int, seed: int, start: tuple[float, ...] | None = None, obstacles: tuple[str, ...] = ()
    ) -> EpisodeBatch:
        """n episodes ready to step: from `start` (or the world's own start), with solid `obstacles`."""

    def scenarios(self) -> dict[str, Scenario]:
        """The named scenarios `evaluate` runs."""

    def check_goal(self, goal_spec: str, obstacles: tuple[str, ...]) -> None:
        """Refuse, in one line, a goal or obstacle that makes no sense in this world."""

    def metrics(self, scenario: Scenario, rollout: Rollout, batch: EpisodeBatch) -> dict:
        """The world's measures of a batch of executed episodes (JSON-ready)."""

    def summary_line(self, metrics: dict) -> str:
        """One line of a results table for `metrics`."""

    def plot(self, results: list, path: str) -> None:
        """The world's figure of evaluated scenarios (`EvaluationResult`s)."""

    def recorder(
        self, path: str | Path, checkpoint: str, recording_name: str, trail_every: int = 1, obstacles=(), blueprint=True
    ) -> RerunRecorder:
        """A recorder of this scene writing to `path` (solid `obstacles`: shapes, logged at the start;
        `blueprint`: the default viewer layout in the file, `RerunRecorder`)."""

    def generate(self, config: Any, progress: bool) -> None:
        """Write the scene's offline dataset(s) as the `generate` command's config asks, printing
        what it wrote; a flag the world does not take is refused in one line saying why."""

    def generate_command(self, dataset_id: str) -> str | None:
        """The command that makes `dataset_id`, if this world makes it."""

    def suite_cases(self, families: tuple[str, ...], per_family: int, seed: int) -> list:
        """A generated held-out suite (`evaluate --suite random`), or a one-line refusal saying why not."""

    def suite_episodes(self, cases: list) -> EpisodeBatch:
        """One episode per suite case, each with its own start and solid obstacles."""

    def plot_suite(self, result: Any, path: str) -> None:
        """The figure of a suite's failures."""

    def language(self) -> LanguageSheet:
        """The world described for a language model (`dog_core.language`)."""

    def pd_controller(self) -> Any | None:
        """A hand-written controller to compare the learned executor with (`--method pd`), or None."""


class NoSuite:
    """The suite members of a world without a floor plan (the hopper, the door): each a one-line
    refusal. Mixed into such a world's class (it needs `self.scene`)."""

    scene: Scene

    def suite_cases(self, families: tuple[str, ...], per_family: int, seed: int) -> list:
        raise no_such(
            self.scene.name, "--suite", "the generated suite places starts, targets and obstacles on a floor plan"
        )

    def suite_episodes(self, cases: list):
        raise no_such(self.scene.name, "--suite", "it has no generated suite")

    def plot_suite(self, result, path: str) -> None:
        raise no_such(self.scene.name, "--suite", "it has no generated suite")


def pick_scenarios(scenarios: dict[str, Scenario], name: str) -> list[Scenario]:
    """One scenario by name, or all of them for 'all'; a one-line error naming the known ones."""
    if name == "all":
        return list(scenarios.values())
    if name not in scenarios:
        raise DogError(f"unknown scenario {name!r}; known: all, {', '.join(scenarios)}")
    return [scenarios[name]]


def no_such(world: str, what: str, why: str) -> DogError:
    """The one-line error for a command or flag that means nothing for a world."""
    return DogError(f"{what} is not for {world}: {why}")
