"""Scenes: everything one world needs, in a registry keyed by name (`maze2d-open`, ...).

A scene names its state dims, so goals and plots say `x`, not `obs[0]`; it knows how to make its
env, its default dataset id and where its shipped checkpoint lives. Adding a world is adding one
scene here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym

from dog_core.envs import LAYOUT_TEXTS, MAZE_EPISODE_STEPS, maze_env_id
from dog_core.envs.point_maze import ACTION_DIMS, STATE_DIMS, PointMazeEnv
from dog_core.errors import DogError

ASSETS = Path(__file__).resolve().parent.parent / "assets"


@dataclass(frozen=True)
class Scene:
    """One world: its env, state layout, data and model locations."""

    name: str
    env_id: str
    state_dims: tuple[str, ...]
    action_dims: tuple[str, ...]
    max_episode_steps: int
    default_dataset_id: str
    make_env: Callable[..., gym.Env]
    layout: str | None = None
    dt: float = 0.01
    """Seconds per env step (MuJoCo timestep x frame skip)."""
    plan_horizon: int = 64
    """The planner's default H for this scene (states per plan)."""
    plan_stride: int = 2
    """The planner's default k (env steps per plan step)."""
    executor_max_delta: int = 2
    """The executor's default T_a."""
    waypoint_lookahead: int = 0
    """Plan steps past the one due that the agent hands the executor (`AgentConfig.lookahead`)."""
    kinematic_positions: tuple[str, ...] | None = None
    """Position dims whose (q, vq) pair feeds the planner's kinematic residuals; None: every pair."""
    predict: str = "v"
    """What the planner's network predicts ('v', 'x0', 'epsilon'; see DiffusionConfig)."""
    diffusion_steps: int = 1000
    """N, the planner's noise schedule length."""
    train_steps: tuple[int, int] = (12_000, 20_000)
    """Default training steps of (planner, executor), sized for the time budget on 2 CPU cores."""
    fast_checkpoint: str | None = None
    """A shipped checkpoint (under assets/checkpoints) with a planner made for interactive replanning,
    which the playground loads instead of the default; None: the playground uses the default too."""

    @property
    def state_dim(self) -> int:
        return len(self.state_dims)

    @property
    def checkpoint_dir(self) -> Path:
        """Where the shipped default model for this scene lives."""
        return ASSETS / "checkpoints" / self.name

    @property
    def playground_checkpoint_dir(self) -> Path:
        """The model the playground loads: the fast one where the scene ships one (README: "The fast planner")."""
        return ASSETS / "checkpoints" / self.fast_checkpoint if self.fast_checkpoint else self.checkpoint_dir

    def dim_index(self, name: str) -> int:
        """Index of a named state dim, with an error listing the valid names."""
        if name not in self.state_dims:
            raise DogError(f"scene {self.name!r} has no state dim {name!r}; dims: {', '.join(self.state_dims)}")
        return self.state_dims.index(name)


def _maze_scene(layout: str) -> Scene:
    def make_env(**kwargs) -> PointMazeEnv:
        return PointMazeEnv(layout=layout, **kwargs)

    return Scene(
        name=f"maze2d-{layout}",
        env_id=maze_env_id(layout),
        state_dims=STATE_DIMS,
        action_dims=ACTION_DIMS,
        max_episode_steps=MAZE_EPISODE_STEPS[layout],
        default_dataset_id=f"dog/maze2d-{layout}-v0",
        make_env=make_env,
        layout=layout,
        fast_checkpoint="maze2d-open-fast" if layout == "open" else None,
    )


HOPPER_STATE_DIMS = ("z", "pitch", "thigh", "leg", "foot", "vx", "vz", "vpitch", "vthigh", "vleg", "vfoot")
"""Hopper-v5's observation: torso height and pitch, the three joint angles, then the torso's forward,
vertical and pitch velocities and the joints' velocities (velocities clipped to +-10 by the env)."""
HOPPER_ACTION_DIMS = ("thigh", "leg", "foot")
"""Torques on the thigh, leg and foot joints, each in [-1, 1]."""


def _make_hopper(**kwargs) -> gym.Env:
    return gym.make("Hopper-v5", **kwargs)


HOPPER = Scene(
    name="hopper",
    env_id="Hopper-v5",
    state_dims=HOPPER_STATE_DIMS,
    action_dims=HOPPER_ACTION_DIMS,
    max_episode_steps=1000,
    default_dataset_id="dog/hopper-speeds-v0",
    make_env=_make_hopper,
    layout=None,
    dt=0.008,
    plan_horizon=32,
    plan_stride=1,
    executor_max_delta=4,
    waypoint_lookahead=3,
    kinematic_positions=("z", "pitch", "thigh", "leg"),
    predict="x0",
    diffusion_steps=100,
    train_steps=(16_000, 10_000),
)
"""Locomotion plans look 32 env steps (0.26 s, about one hop) ahead at every env step; the
executor is inverse dynamics over T_a = 4 steps and is handed the plan state 4 steps ahead
(lookahead 3): with T_a = 1 and the next plan state every closed-loop episode fell within ~200
steps, because the plans' step-to-step jitter swamps a one-step change; with T_a = 4 and the
state 4 steps ahead, 6 of 6 unguided episodes stood 300 steps (measured). The planner predicts x0 on a 100-step schedule, as
Diffuser does for locomotion: a v-predicting model of the same size (trained 10,000 steps) left
white noise on the velocity channels (planned vx jumped ~1.9 m/s per step against 0.035 in the
data) and the inverse-dynamics executor, handed such waypoints, felled the hopper in ~120 steps. The foot's pair is left out of the kinematic residuals:
its velocity often hits the env's +-10 clip, so the data break p' - p = mean v dt there (residual
std 0.022 against 0.0001 for the other joints)."""

SCENES: dict[str, Scene] = {s.name: s for s in (_maze_scene(name) for name in LAYOUT_TEXTS)}
SCENES[HOPPER.name] = HOPPER
DEFAULT_SCENE = "maze2d-open"


def get_scene(name: str) -> Scene:
    """The scene called `name`, or a DogError listing the known ones."""
    if name not in SCENES:
        raise DogError(f"unknown scene {name!r}; known scenes: {', '.join(SCENES)}")
    return SCENES[name]
