"""Gymnasium's Hopper-v5 as a world: a `LocomotionWorld` with the hopper's own scene (trained on the
`speeds` data), its speed and height scenarios, its extra data levels and the ARS generator with
the tall gait."""

from __future__ import annotations

import os
from pathlib import Path

from dog_core.errors import DogError
from dog_core.planning.agent import AgentConfig
from dog_core.worlds.base import Scenario, Scene, no_such
from dog_core.worlds.locomotion.ars import ARSConfig
from dog_core.worlds.locomotion.bodies import Body
from dog_core.worlds.locomotion.body_world import LocomotionWorld
from dog_core.worlds.locomotion.datasets import D4RL_REF_MAX_SCORE, D4RL_REF_MIN_SCORE
from dog_core.worlds.locomotion.datasets import LEVELS as HOPPER_LEVELS
from dog_core.worlds.locomotion.env import ACTION_DIMS, STATE_DIMS, VX
from dog_core.worlds.locomotion.episodes import HopperEpisodes
from dog_core.worlds.locomotion.language import TASK
from dog_core.worlds.locomotion.rewards import PAPER_SCORES, REWARD_GOAL
from dog_core.worlds.locomotion.scenarios import HOPPER_SCENARIOS, STAY_UP

ENV_ID = "Hopper-v5"
HOPPER = Scene(
    name="hopper",
    family="locomotion",
    env_id=ENV_ID,
    state_dims=STATE_DIMS,
    action_dims=ACTION_DIMS,
    max_episode_steps=1000,
    default_dataset_id="dog/hopper-speeds-v0",
    dt=0.008,
    plan_horizon=32,
    plan_stride=1,
    executor_max_delta=4,
    kinematic_positions=("z", "pitch", "thigh", "leg"),
    predict="x0",
    diffusion_steps=100,
    train_steps=(16_000, 10_000),
    fast_checkpoint="hopper-fast",
)
"""Locomotion plans look 32 env steps (0.26 s, about one hop) ahead at every env step; the
executor is inverse dynamics over T_a = 4 steps and is handed the plan state 4 steps ahead
(lookahead 3, `HopperWorld.agent_defaults`): with T_a = 1 and the next plan state the plans'
step-to-step jitter swamped a one-step change and every episode fell. The planner predicts x0
on a 100-step schedule, as Diffuser does for locomotion: a v-predicting model left white noise
on the velocity channels, which the inverse-dynamics executor could not follow. The foot's pair
is left out of the kinematic residuals: its velocity often hits the env's +-10 clip, so the
data break p' - p = mean v dt there (docs/hopper.md)."""


HOPPER_BODY = Body(
    name="hopper",
    env_id=ENV_ID,
    state_dims=STATE_DIMS,
    action_dims=ACTION_DIMS,
    dt=HOPPER.dt,
    d4rl_random=D4RL_REF_MIN_SCORE,
    d4rl_expert=D4RL_REF_MAX_SCORE,
    ars=ARSConfig(),
    stay_up=STAY_UP,
    task=TASK,
    paper_scores=PAPER_SCORES,
    plan_horizon=HOPPER.plan_horizon,
    guide_scale=0.1,
    levels=HOPPER_LEVELS,
)
"""The hopper as a body: its dims, D4RL reference returns, ARS settings (`ARSConfig`'s defaults are
the hopper's) and stay-up guard."""


class HopperWorld(LocomotionWorld):
    """Hopper-v5: every episode starts standing (the env's reset, episode e of seed s from reset
    seed 1000 s + e) and ends when it falls (the env's own health test) or after max_steps."""

    def __init__(self) -> None:
        super().__init__(HOPPER_BODY, scene=HOPPER, reward_goal=REWARD_GOAL)

    def agent_defaults(self) -> AgentConfig:
        """Replan every 2 steps, cold, the waypoint 3 plan steps ahead with the plan's own
        velocities, the executor handed the hopper's own vx (`held_dims`): asked for a speed-up
        in flight no action can give, the executor folded the leg (docs/hopper.md)."""
        return AgentConfig(
            replan_every=2, max_steps=1000, warm_start=False, path_velocity=0.0, lookahead=3, held_dims=(VX,)
        )

    def _batch(self, seeds: list[int]) -> HopperEpisodes:
        return HopperEpisodes(self.make_env(), seeds)

    def scenarios(self) -> dict[str, Scenario]:
        return HOPPER_SCENARIOS

    def language(self):
        from dog_core.worlds.locomotion.language import hopper_sheet

        return hopper_sheet()

    def generate(self, config, progress: bool) -> None:
        """Train (--policy-out) or load (--policy) the ARS behaviour policy, then record the levels."""
        from dog_core.data.minari_writer import check_dataset_id_free
        from dog_core.worlds.locomotion.ars import ARSConfig
        from dog_core.worlds.locomotion.behaviour import load_behaviour, train_behaviour
        from dog_core.worlds.locomotion.datasets import GenerateLevelsConfig, parse_levels
        from dog_core.worlds.locomotion.datasets import generate as generate_levels
        from dog_core.worlds.locomotion.gaits import TallGaitConfig, train_tall_gait

        if config.episode_steps is not None:
            raise no_such(self.scene.name, "--episode-steps", "an episode ends when it falls or after 1000 steps")
        if config.policy is not None and config.policy_out is not None:
            raise DogError("give --policy (use a trained policy) or --policy-out (train a new one), not both")
        for flag in ("learner", "sac_steps"):
            if getattr(config, flag, None) is not None:
                raise no_such(self.scene.name, f"--{flag.replace('_', '-')}", "the hopper's behaviour policy is ARS's")
        if config.tall_iterations is not None and config.policy_out is None:
            raise DogError("--tall-iterations fine-tunes a new tall gait: give it with --policy-out")
        workers = config.workers if config.workers is not None else max(1, min(os.cpu_count() or 1, 8))
        defaults = GenerateLevelsConfig()
        cfg = GenerateLevelsConfig(
            levels=parse_levels(config.level or "all"),
            steps=defaults.steps if config.steps is None else config.steps,
            seed=config.seed,
            action_noise=defaults.action_noise if config.action_noise is None else config.action_noise,
            workers=workers,
            dataset_id=config.dataset_id,
        )
        for level in cfg.levels:
            check_dataset_id_free(cfg.dataset_id_for(level))
        if config.policy_out is not None:
            ars_kwargs = {} if config.ars_iterations is None else {"iterations": config.ars_iterations}
            ars = ARSConfig(seed=config.seed, workers=workers, **ars_kwargs)
            behaviour = train_behaviour(ars, config.policy_out, progress=progress)
            t = behaviour.training
            print(
                f"trained ARS on Hopper-v5 (seed {ars.seed}): {t['env_steps']:,} env steps in {t['wall_s']:.0f} s "
                f"({t['steps_per_s']:,.0f} steps/s, {workers} workers); wrote {config.policy_out}"
            )
            tall_kwargs = {} if config.tall_iterations is None else {"iterations": config.tall_iterations}
            tall_cfg = TallGaitConfig(workers=workers, **tall_kwargs)  # its own seed: the shipped one's
            tall = train_tall_gait(behaviour.expert, tall_cfg, Path(config.policy_out) / "tall", progress=progress)
            print(f"fine-tuned the expert into the tall gait in {tall['wall_s']:.0f} s: {tall['gaits']['tall']}")
            behaviour = load_behaviour(config.policy_out)
        else:
            behaviour = load_behaviour(config.policy or self.policy_dir())
        for role, meta in (("expert", behaviour.expert_meta), ("medium", behaviour.medium_meta)):
            ev = meta["evaluation"]
            print(
                f"  {role} policy: iteration {meta['iteration']}, return {ev['return_mean']:.0f} +- "
                f"{ev['return_std']:.0f} over {ev['episodes']} episodes"
            )
        generate_levels(cfg, behaviour, progress=progress, on_written=lambda r: print(f"wrote dataset {r.line()}"))


def worlds() -> list[HopperWorld]:
    return [HopperWorld()]
