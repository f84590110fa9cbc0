"""The planar locomotion bodies: gymnasium's Hopper-v5, HalfCheetah-v5 and Walker2d-v5.

Each body's observation is qpos[1:] (the root's height and pitch, then the joint angles) followed
by qvel (the root's forward, vertical and pitch velocities, then the joints'), so one description,
`Body`, serves both: its named dims, its D4RL reference returns, the ARS settings its behaviour
policy is trained with (the ARS paper's V2-t settings for the body) and the stay-up guard of its
speed goals.
"""

from __future__ import annotations

from dataclasses import dataclass

from dog_core.worlds.locomotion.ars import ARSConfig
from dog_core.worlds.locomotion.datasets import DataBody
from dog_core.worlds.locomotion.sac import SACConfig

LEVELS = ("medium", "medium-replay", "expert", "medium-expert")
"""D4RL's locomotion levels (the hopper adds `speeds` and `gaits` of its own)."""


@dataclass(frozen=True)
class Body:
    """One planar body: its env, named dims and what its data and goals need."""

    name: str
    """The scene name, which also names its datasets (`dog/<name>-<level>-v0`)."""
    env_id: str
    state_dims: tuple[str, ...]
    action_dims: tuple[str, ...]
    dt: float
    """Seconds per env step (the env's frame skip times MuJoCo's timestep)."""
    d4rl_random: float
    """D4RL's reference returns (random, expert) for normalised scores (D4RL's `infos.py`)."""
    d4rl_expert: float
    ars: ARSConfig
    stay_up: str
    """The guard a speed goal carries so that the body does not trade its footing for speed."""
    task: str
    """What the body is, for a language model's sheet."""
    paper_scores: dict[str, tuple[float, float]]
    """The paper's (BC, DOG) normalised returns on D4RL's datasets of the body (its Table 1)."""
    plan_horizon: int
    """Env steps a plan looks ahead (at stride 1)."""
    guide_scale: float
    """The world's guidance scale (the flat step), for every goal and level."""
    sac: SACConfig | None = None
    """Where set, `generate --policy-out` trains SAC, not ARS (`ars` stays for `--learner ars`)."""
    levels: tuple[str, ...] = LEVELS
    """The dataset levels it records (the hopper adds `speeds` and `gaits`)."""
    reward_guard: str | None = None
    """The reward table's guard where it asks more than `stay_up`; None: `stay_up`."""
    fast_planner: bool = False
    """Whether the playground plans with `<name>-fast` (a two-level U-Net at 2 DDIM steps, as the
    hopper's) instead of the medium-expert planner at the world's 5 steps."""

    @property
    def z(self) -> int:
        return self.state_dims.index("z")

    @property
    def vx(self) -> int:
        """The index of the forward velocity; the pose dims (qpos[1:]) are the ones before it."""
        return self.state_dims.index("vx")

    @property
    def refs(self) -> tuple[float, float]:
        return (self.d4rl_random, self.d4rl_expert)

    @property
    def data(self) -> DataBody:
        return DataBody(self.name, self.env_id, self.d4rl_random, self.d4rl_expert, self.levels)


def _dims(joints: tuple[str, ...]) -> tuple[str, ...]:
    return ("z", "pitch", *joints, "vx", "vz", "vpitch", *(f"v{j}" for j in joints))


HALFCHEETAH = Body(
    name="halfcheetah",
    env_id="HalfCheetah-v5",
    state_dims=_dims(("bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot")),
    action_dims=("bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot"),
    dt=0.05,
    d4rl_random=-280.178953,
    d4rl_expert=12135.0,
    # ARS V2-t's HalfCheetah settings (the paper's Table 9); no alive bonus to shift out
    ars=ARSConfig(
        env_id="HalfCheetah-v5", directions=32, top_directions=4, step_size=0.02, noise=0.03, reward_shift=0.0
    ),
    stay_up="above:pitch=-0.5,w=100 ; below:pitch=0.5,w=100",
    task=(
        "A two-legged planar cheetah (MuJoCo's HalfCheetah) runs along a flat floor; it never falls, "
        "but it can flip onto its back (pitch beyond about +-1 rad), so fast running keeps the pitch "
        "within +-0.5 rad. z is the torso's height relative to where it started."
    ),
    paper_scores={"medium": (42.6, 41.0), "medium-replay": (36.6, 43.9), "medium-expert": (55.2, 98.7)},
    plan_horizon=16,  # 0.8 s: a HalfCheetah step is 0.05 s, six times the walker's
    # the hopper's 0.1 left maximize:vx at the unguided speed (1.45 against 1.54 m/s); with the
    # guard, 0.2 / 0.3 / 0.5 ran at 3.45 / 3.79 / 3.00 m/s, 0 / 1 / 3 of 8 flipping (medium-expert
    # model, reset seeds 0-7; docs/locomotion.md)
    guide_scale=0.3,
)
"""HalfCheetah-v5: 17 dims (z is rootz, the height relative to the start; velocities unclipped);
never terminates; reward = forward speed - 0.1 |a|^2."""

WALKER2D = Body(
    name="walker2d",
    env_id="Walker2d-v5",
    state_dims=_dims(("thigh", "leg", "foot", "thigh_left", "leg_left", "foot_left")),
    action_dims=("thigh", "leg", "foot", "thigh_left", "leg_left", "foot_left"),
    dt=0.008,
    d4rl_random=1.629008,
    d4rl_expert=4592.3,
    # ARS V2-t's Walker2d settings (the paper's Table 9), its alive bonus shifted out
    ars=ARSConfig(env_id="Walker2d-v5", directions=40, top_directions=30, step_size=0.03, noise=0.025),
    stay_up="above:z=1.0,w=100",
    # the reward table's: a steady pull up, as the hopper's; on reset seeds 7000-7019 (not the
    # table's) medium-expert ran 33.5 against 23.0 with stay_up, the other levels within noise
    reward_guard="above:z=1.1,w=1000",
    task=(
        "A two-legged planar walker (MuJoCo's Walker2d) walks along a flat floor. It falls, ending "
        "the episode, when its torso drops below z = 0.8 m or its pitch leaves -1..1 rad; faster "
        "walking keeps the torso above 1.0 m."
    ),
    paper_scores={"medium": (75.3, 80.6), "medium-replay": (26.0, 85.3), "medium-expert": (107.5, 106.3)},
    plan_horizon=32,  # 0.26 s, the hopper's
    guide_scale=0.1,  # the hopper's
    # ARS plateaued at a diving gait (510, normalised 11; docs/locomotion.md): SAC, as D4RL's data
    sac=SACConfig(env_id="Walker2d-v5"),
    # 125 steps a second, as the hopper's: the page's replans every 2 steps need its fast planner
    # (the cheetah's 20 a second leave the default's time; its fast planner's goals went astray at
    # 2 steps: docs/playground.md)
    fast_planner=True,
)
"""Walker2d-v5: 17 dims (z the torso's absolute height, velocities clipped to +-10); terminates
when unhealthy; reward = forward speed + 1 alive - 0.001 |a|^2."""

BODIES = {b.name: b for b in (HALFCHEETAH, WALKER2D)}
"""The bodies served by `LocomotionWorld` itself; the hopper (`hopper_world.HOPPER_BODY`) is a
`LocomotionWorld` with its own scenarios, data levels and generator."""
