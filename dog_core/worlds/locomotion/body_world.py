"""Planar locomotion bodies as worlds: HalfCheetah-v5 and Walker2d-v5 here, with D4RL-style datasets,
speed scenarios and normalised returns (the paper's locomotion table); the hopper
(`hopper_world.py`) is the same world with its own scenarios, levels and generator."""

from __future__ import annotations

import os
from pathlib import Path

import gymnasium as gym
import numpy as np

from dog_core.errors import DogError
from dog_core.goals import parse_goal
from dog_core.planning.agent import AgentConfig, Rollout
from dog_core.planning.episodes import EpisodeBatch
from dog_core.planning.guided import SamplerSettings
from dog_core.worlds.base import ASSETS, DimInfo, DrawSpec, LanguageSheet, NoSuite, Scenario, Scene, no_such
from dog_core.worlds.locomotion.bodies import BODIES, LEVELS, Body
from dog_core.worlds.locomotion.body_episodes import BodyEpisodes
from dog_core.worlds.locomotion.metrics import episode_metrics, plot_hopper, summarize


def body_scene(body: Body) -> Scene:
    """The hopper's recipe (stride 1, x0-predicting on 100 steps, the executor inverse dynamics over
    4 steps) at the body's horizon, trained half as long (each level has its own model, and six
    must fit here), on the body's medium-expert data by default; the playground plans with the
    body's fast planner where it has one (`Body.fast_planner`), as the hopper's does."""
    return Scene(
        name=body.name,
        family="locomotion",
        env_id=body.env_id,
        state_dims=body.state_dims,
        action_dims=body.action_dims,
        max_episode_steps=1000,
        default_dataset_id=f"dog/{body.name}-medium-expert-v0",
        dt=body.dt,
        plan_horizon=body.plan_horizon,
        plan_stride=1,
        executor_max_delta=4,
        kinematic_positions=("z", "pitch", *body.action_dims),
        predict="x0",
        diffusion_steps=100,
        train_steps=(8_000, 6_000),
        checkpoint=f"{body.name}-medium-expert",
        fast_checkpoint=f"{body.name}-fast" if body.fast_planner else None,
    )


def body_scenarios(body: Body) -> dict[str, Scenario]:
    """Unguided, faster (speed with the body's stay-up guard) and slower."""
    return {
        s.name: s
        for s in (
            Scenario("unguided", "", description="the planner's own distribution"),
            Scenario("faster", f"maximize:vx ; {body.stay_up}", description="raise the forward speed, kept upright"),
            Scenario("slower", "minimize:vx", description="lower the forward speed"),
        )
    }


class LocomotionWorld(NoSuite):
    """A planar body: every episode starts from the env's reset (episode e of seed s from reset
    seed 1000 s + e) and ends when the env says it fell (Walker2d; HalfCheetah never does) or
    after max_steps."""

    obstacle_avoid = ""
    """No obstacles on the floor, so no avoid term to add."""
    bench_scenarios = ("faster",)

    def __init__(self, body: Body, scene: Scene | None = None, reward_goal: Scenario | None = None) -> None:
        """`scene` and `reward_goal` default to the bodies' shared recipe (`body_scene`) and speed
        with the body's reward guard; the hopper passes its own."""
        from dog_core.worlds.locomotion.rewards import RewardTable

        self.body = body
        self.stay_up = body.stay_up
        """The guard its speed goals carry (the playground's stay-up slider weighs it)."""
        self.scene = body_scene(body) if scene is None else scene
        self.draw = DrawSpec(floor_dims=None, view="hopper")
        if reward_goal is None:
            reward_goal = Scenario(
                "rewards",
                f"maximize:vx ; {body.reward_guard or body.stay_up}",
                description="towards speed, kept upright",
            )
        self.reward_table = RewardTable(body.data, reward_goal, body.paper_scores, body.z)

    def make_env(self, **kwargs) -> gym.Env:
        return gym.make(self.body.env_id, **kwargs)

    def sampler_defaults(self) -> SamplerSettings:
        """The hopper's (8 plans, 5 DDIM steps, the flat guidance step) at the body's scale."""
        return SamplerSettings(samples=8, method="ddim", steps=5, scale=self.body.guide_scale)

    def agent_defaults(self) -> AgentConfig:
        """The hopper's: replan every 2 steps, cold, the waypoint 3 plan steps ahead."""
        return AgentConfig(replan_every=2, max_steps=1000, warm_start=False, path_velocity=0.0, lookahead=3)

    def _no_obstacles(self, obstacles: tuple[str, ...]) -> None:
        if obstacles:
            raise no_such(self.scene.name, "--obstacle", f"the {self.body.name}'s floor has nothing to place them on")

    def _batch(self, seeds: list[int]) -> EpisodeBatch:
        """Episodes from these reset seeds (the hopper's step MuJoCo directly)."""
        return BodyEpisodes(self.body.env_id, seeds)

    def start_state(self, start: tuple[float, ...] | None) -> np.ndarray:
        if start is not None:
            raise no_such(self.scene.name, "--start", f"every {self.body.name} episode starts from the env's reset")
        return self._batch([0]).observe()[0].astype(np.float64)

    def episodes(
        self, n: int, seed: int, start: tuple[float, ...] | None = None, obstacles: tuple[str, ...] = ()
    ) -> EpisodeBatch:
        if start is not None:
            self.start_state(start)
        self._no_obstacles(obstacles)
        return self._batch([seed * 1000 + e for e in range(n)])

    def scenarios(self) -> dict[str, Scenario]:
        return body_scenarios(self.body)

    def check_goal(self, goal_spec: str, obstacles: tuple[str, ...]) -> None:
        self._no_obstacles(obstacles)
        parse_goal(goal_spec, self.scene.state_dims).check_consistent()

    def metrics(self, scenario: Scenario, rollout: Rollout, batch) -> dict:
        b = self.body
        per_episode = episode_metrics(rollout, batch.x() - batch.x0, b.dt, b.z, b.refs)
        return {
            **summarize(per_episode),
            "height_step_std": float(np.nanstd(rollout.states[..., b.z])),  # over every executed step
            "vx_step_mean": float(np.nanmean(rollout.states[..., b.vx])),
        }

    def summary_line(self, m: dict) -> str:
        return (
            f"speed {m['speed_mean']:.2f} +- {m['speed_std']:.2f} m/s  height {m['height_mean']:.3f} "
            f"+- {m['height_std']:.3f} m  return {m['normalized_return_mean']:.1f}  falls {100 * m['fall_rate']:.0f}%"
        )

    def plot(self, results: list, path: str) -> None:
        plot_hopper(results, path)

    def recorder(
        self, path: str | Path, checkpoint: str, recording_name: str, trail_every: int = 1, obstacles=(), blueprint=True
    ):
        from dog_core.recording import scene_recorder
        from dog_core.worlds.locomotion.recording import HopperRecordingView

        view = HopperRecordingView(self.make_env().unwrapped.model, self.scene.dt, z=self.body.z, vx=self.body.vx)
        return scene_recorder(path, self.scene, view, checkpoint, recording_name, obstacles, blueprint)

    def language(self) -> LanguageSheet:
        b = self.body
        dims = tuple(
            DimInfo(n, _meaning(n), _unit(n), -10.0 if n.startswith("v") else -3.0, 10.0 if n.startswith("v") else 3.0)
            for n in b.state_dims
        )
        examples = (
            ("run faster without flipping or falling", f"maximize:vx ; {b.stay_up}", "speed up, kept upright"),
            ("go slowly", "minimize:vx", "pull forward speed down"),
        )
        return LanguageSheet(task=b.task, dims=dims, examples=examples)

    def pd_controller(self) -> None:
        return None

    def generate_command(self, dataset_id: str) -> str | None:
        from dog_core.worlds.locomotion.datasets import level_of

        level = level_of(dataset_id, self.body.data)
        return None if level is None else f"python -m dog_core generate --scene {self.body.name} --level {level}"

    def policy_dir(self) -> Path:
        return ASSETS / "policies" / self.body.name

    def generate(self, config, progress: bool) -> None:
        """Train (--policy-out) or load (--policy) the behaviour policy (ARS, or SAC where the body
        says so or --learner asks), then record the levels."""
        from dataclasses import replace

        from dog_core.data.minari_writer import check_dataset_id_free
        from dog_core.worlds.locomotion.behaviour import load_behaviour, train_behaviour, train_sac_behaviour
        from dog_core.worlds.locomotion.datasets import GenerateLevelsConfig, parse_levels
        from dog_core.worlds.locomotion.datasets import generate as generate_levels
        from dog_core.worlds.locomotion.sac import SACConfig

        b = self.body
        if config.episode_steps is not None:
            raise no_such(
                self.scene.name, "--episode-steps", "an episode ends when the env ends it or after 1000 steps"
            )
        if config.tall_iterations is not None:
            raise no_such(self.scene.name, "--tall-iterations", "the tall gait is the hopper's")
        if config.policy is not None and config.policy_out is not None:
            raise DogError("give --policy (use a trained policy) or --policy-out (train a new one), not both")
        workers = config.workers if config.workers is not None else max(1, min(os.cpu_count() or 1, 8))
        defaults = GenerateLevelsConfig()
        cfg = GenerateLevelsConfig(
            levels=parse_levels(config.level or "all", b.data),
            steps=defaults.steps if config.steps is None else config.steps,
            seed=config.seed,
            action_noise=defaults.action_noise if config.action_noise is None else config.action_noise,
            workers=workers,
            dataset_id=config.dataset_id,
            body=b.data,
        )
        for level in cfg.levels:
            check_dataset_id_free(cfg.dataset_id_for(level))
        premade = {}
        learner = config.learner or ("sac" if b.sac is not None else "ars")
        if learner not in ("ars", "sac"):
            raise DogError(f"--learner must be ars or sac, got {learner!r}")
        if config.policy_out is not None and learner == "sac":
            if config.ars_iterations is not None:
                raise DogError("--ars-iterations is ARS's; SAC takes --sac-steps")
            sac = replace(b.sac or SACConfig(env_id=b.env_id), seed=config.seed)
            if config.sac_steps is not None:
                sac = replace(
                    sac, total_steps=config.sac_steps, learning_starts=min(sac.learning_starts, config.sac_steps // 2)
                )
            behaviour, premade["medium-replay"] = train_sac_behaviour(sac, config.policy_out, progress=progress)
            t = behaviour.training
            print(
                f"trained SAC on {b.env_id} (seed {sac.seed}): {t['env_steps']:,} env steps in {t['wall_s']:.0f} s "
                f"({t['steps_per_s']:,.0f} steps/s); wrote {config.policy_out}"
            )
        elif config.policy_out is not None:
            if config.sac_steps is not None:
                raise DogError("--sac-steps is SAC's; ARS takes --ars-iterations")
            ars = replace(b.ars, seed=config.seed, workers=workers)
            if config.ars_iterations is not None:
                ars = replace(ars, iterations=config.ars_iterations)
            behaviour = train_behaviour(ars, config.policy_out, progress=progress)
            t = behaviour.training
            print(
                f"trained ARS on {b.env_id} (seed {ars.seed}): {t['env_steps']:,} env steps in {t['wall_s']:.0f} s "
                f"({t['steps_per_s']:,.0f} steps/s, {workers} workers); wrote {config.policy_out}"
            )
        else:
            behaviour = load_behaviour(config.policy or self.policy_dir(), scene=b.name)
        if behaviour.training["config"]["env_id"] != b.env_id:
            raise DogError(
                f"the behaviour policy was trained on {behaviour.training['config']['env_id']}, not {b.env_id}"
            )
        for role, meta in (("expert", behaviour.expert_meta), ("medium", behaviour.medium_meta)):
            ev = meta["evaluation"]
            print(
                f"  {role} policy: {'SAC step' if behaviour.is_sac else 'iteration'} {meta['iteration']}, return {ev['return_mean']:.0f} +- "
                f"{ev['return_std']:.0f} over {ev['episodes']} episodes"
            )
        generate_levels(
            cfg, behaviour, progress=progress, on_written=lambda r: print(f"wrote dataset {r.line()}"), premade=premade
        )


_MEANINGS = {
    "z": ("torso height (HalfCheetah: relative to its start)", "m"),
    "pitch": ("torso pitch angle", "rad"),
    "vx": ("forward speed of the torso", "m/s"),
    "vz": ("vertical speed of the torso", "m/s"),
    "vpitch": ("torso pitch rate", "rad/s"),
}


def _meaning(name: str) -> str:
    if name in _MEANINGS:
        return _MEANINGS[name][0]
    return f"{name[1:]} joint velocity" if name.startswith("v") else f"{name} joint angle"


def _unit(name: str) -> str:
    if name in _MEANINGS:
        return _MEANINGS[name][1]
    return "rad/s" if name.startswith("v") else "rad"


def worlds() -> list[LocomotionWorld]:
    return [LocomotionWorld(b) for b in BODIES.values()]


__all__ = ["LEVELS", "LocomotionWorld", "body_scenarios", "body_scene", "worlds"]
