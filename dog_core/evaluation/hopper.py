"""The hopper's scenarios and reward metrics (the paper's "Robotic movement control" panels).

Every scenario starts from the same standing pose (gymnasium's Hopper-v5 reset, episode e with
reset seed `seed * 1000 + e`) and steers the same unconditional planner with one goal:
faster / slower (maximize / minimize vx), higher / lower (maximize / minimize the torso height z).
Faster also carries a stay-up guard (`above:z=1.225`): asked only for speed, the 8,000-step planner
traded its torso height for it until the torso collapsed (8 of 10 episodes fell; with the guard 3
of 20). The 16,000-step planner shipped now keeps its torso far above the guard at faster's scale.
Faster replans every 2 steps and hands the executor the hopper's own vx, not the plan's (its
`held_dims`): asked mid-flight for a speed-up no action can give, the executor folded the leg
and the hopper collapsed on landing (5 of 20 episodes at replan 2); held, none of 20 fell, at 1.24x unguided.
Higher also asks for speed: asked only for height, the planner braked (the data's high windows
are braking moments) and its torso ended lower; in this data the taller gaits are the faster ones.
An episode ends when the hopper falls (the env's own health test) or after `max_steps`.
Returns are D4RL-normalised with D4RL's Hopper references.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from dog_core.envs.episodes import HopperEpisodes
from dog_core.errors import DogError
from dog_core.goals import parse_goal
from dog_core.planning.agent import Agent, AgentConfig, Rollout
from dog_core.planning.guided import SamplerSettings
from dog_core.planning.planner import DiffusionPlanner
from dog_core.recording import RerunRecorder

D4RL_HOPPER_RANDOM = -20.272305
D4RL_HOPPER_EXPERT = 3234.3


def normalized_return(ret: np.ndarray | float) -> np.ndarray:
    """D4RL's score: 100 (R - random) / (expert - random)."""
    return 100.0 * (np.asarray(ret, dtype=np.float64) - D4RL_HOPPER_RANDOM) / (D4RL_HOPPER_EXPERT - D4RL_HOPPER_RANDOM)


@dataclass(frozen=True)
class HopperScenario:
    """A named goal for the hopper and how it is measured: the guidance scale, the replan interval
    and the dims the executor holds (each unless the CLI's `--scale`, `--replan-every` or
    `--held-dims` says otherwise for all)."""

    name: str
    goal: str
    scale: float
    description: str
    replan_every: int = 4
    """Env steps between replans."""
    held_dims: tuple[str, ...] = ()
    """State dims the executor is handed at the state's own value (`AgentConfig.held_dims`). Faster
    holds vx and replans every 2 steps: it then runs 1.97 m/s with no falls, where the plan's vx
    felled 5 of 20 episodes (`dog_core.planning.waypoints`). Held for slower or higher it hurt
    (replanning every 2 steps: slower fell in 15%, higher's torso ran lower than unguided)."""

    def agent_config(self, base: AgentConfig, dims: tuple[str, ...]) -> AgentConfig:
        """`base` with this scenario's replan interval and held dims (named in `dims`)."""
        held = tuple(dims.index(d) for d in self.held_dims)
        return replace(base, replan_every=self.replan_every, held_dims=held)


STAY_UP_Z = 1.225
"""The torso height (m) the stay-up guard keeps plans above; the env's fall line is 0.7."""
STAY_UP = f"above:z={STAY_UP_Z:g},w=100"

HOPPER_SCENARIOS: dict[str, HopperScenario] = {
    s.name: s
    for s in (
        HopperScenario("unguided", "", 0.0, "the planner's own distribution"),
        HopperScenario(
            "faster",
            f"maximize:vx ; {STAY_UP}",
            0.1,
            "raise the forward speed, torso kept up",
            replan_every=2,
            held_dims=("vx",),
        ),
        HopperScenario("slower", "minimize:vx", 0.4, "lower the forward speed"),
        HopperScenario("higher", "maximize:z ; maximize:vx", 0.1, "raise the torso, without braking"),
        HopperScenario("lower", "minimize:z", 0.1, "lower the torso"),
    )
}


def get_hopper_scenarios(name: str) -> list[HopperScenario]:
    """One hopper scenario by name, or all of them for 'all'."""
    if name == "all":
        return list(HOPPER_SCENARIOS.values())
    if name not in HOPPER_SCENARIOS:
        raise DogError(f"unknown hopper scenario {name!r}; known: all, {', '.join(HOPPER_SCENARIOS)}")
    return [HOPPER_SCENARIOS[name]]


@dataclass
class HopperResult:
    scenario: HopperScenario
    rollout: Rollout
    metrics: dict


def episode_metrics(rollout: Rollout, x_travel: np.ndarray, dt: float, z_dim: int = 0) -> dict[str, np.ndarray]:
    """Per episode: steps alive, forward speed (x travelled / time), mean torso height, return, fell."""
    steps = rollout.done_step.astype(np.float64)
    z = np.array([np.nanmean(s[: int(n) + 1, z_dim]) for s, n in zip(rollout.states, steps)])
    ret = rollout.rewards.sum(axis=1)
    return {
        "steps": steps,
        "speed": x_travel / np.maximum(steps * dt, dt),
        "height": z,
        "return": ret,
        "normalized_return": normalized_return(ret),
        "fell": rollout.terminated.astype(np.float64),
    }


def summarize(per_episode: dict[str, np.ndarray]) -> dict:
    """Means and standard deviations of each per-episode metric, plus the lists themselves."""
    out: dict = {}
    for k, v in per_episode.items():
        out[f"{k}_mean"] = float(v.mean())
        out[f"{k}_std"] = float(v.std())
    out["fall_rate"] = out.pop("fell_mean")
    out.pop("fell_std")
    out["per_episode"] = {k: v.tolist() for k, v in per_episode.items()}
    return out


def run_hopper(
    planner: DiffusionPlanner,
    executor,
    env,
    goal_spec: str,
    episodes: int,
    settings: SamplerSettings,
    agent_config: AgentConfig,
    seed: int = 0,
    recorder: RerunRecorder | None = None,
    names: list[str] | None = None,
) -> tuple[Rollout, np.ndarray]:
    """E closed-loop hopper episodes under one goal: the rollout and each episode's x travelled."""
    if episodes < 1:
        raise DogError(f"--episodes must be >= 1, got {episodes}")
    goal = parse_goal(goal_spec, planner.state_dims)
    world = HopperEpisodes(env, [seed * 1000 + e for e in range(episodes)])
    x0 = world.x()
    agent = Agent(planner, executor, None, goal, settings, agent_config)
    rollout = agent.run(world, seed=seed, recorder=recorder, episode_names=names)
    return rollout, world.x() - x0


def evaluate_hopper_scenario(
    planner: DiffusionPlanner,
    executor,
    env,
    scenario: HopperScenario,
    episodes: int,
    settings: SamplerSettings,
    agent_config: AgentConfig,
    seed: int = 0,
    recorder: RerunRecorder | None = None,
) -> HopperResult:
    """E episodes of one scenario; with a `recorder`, each is logged as `<scenario>/ep_NNN`."""
    names = [f"{scenario.name}/ep_{k:03d}" for k in range(episodes)] if recorder is not None else None
    rollout, travel = run_hopper(
        planner, executor, env, scenario.goal, episodes, settings, agent_config, seed, recorder, names
    )
    dt = float(env.unwrapped.dt)
    lat = np.array(rollout.plan_seconds) * 1000
    metrics = {
        "goal": scenario.goal,
        "episodes": episodes,
        "max_steps": agent_config.max_steps,
        "guidance_scale": settings.scale,
        "replan_every": agent_config.replan_every,
        "held_dims": [planner.state_dims[d] for d in agent_config.held_dims],
        "plan_latency_ms_p50": float(np.percentile(lat, 50)) if len(lat) else None,
        **summarize(episode_metrics(rollout, travel, dt, planner.state_dims.index("z"))),
    }
    z = rollout.states[..., planner.state_dims.index("z")]
    vx = rollout.states[..., planner.state_dims.index("vx")]
    metrics["height_step_std"] = float(np.nanstd(z))  # over every executed step of every episode
    metrics["vx_step_mean"] = float(np.nanmean(vx))
    return HopperResult(scenario, rollout, metrics)


def plot_hopper(results: list[HopperResult], path: str) -> None:
    """The paper's panels: per scenario, the distributions of speed, torso height and normalised return."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (
        ("speed", "forward speed (m/s)"),
        ("height", "mean torso height z (m)"),
        ("normalized_return", "D4RL-normalised return"),
    )
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    labels = [r.scenario.name for r in results]
    for ax, (key, title) in zip(axes, panels):
        data = [np.asarray(r.metrics["per_episode"][key]) for r in results]
        ax.boxplot(data, showmeans=True)
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=20)
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


LEVELS = ("medium", "medium-replay", "medium-expert")
LEVEL_CHECKPOINTS = {level: f"hopper-{level}" for level in LEVELS}
"""Checkpoint directory (under assets/checkpoints) trained on each level. The scene's own `hopper`
(the scenarios' and the playground's) is trained on `speeds`, whose behaviour stands and varies."""
PAPER_SCORES = {"medium": (52.9, 83.8), "medium-replay": (18.1, 94.2), "medium-expert": (52.5, 111.2)}
"""The paper's (BC, DOG) normalised returns on D4RL's Hopper datasets, for the README's table."""
TALL_Z = 1.5
"""The torso height (m) the reward table's guard asks plans to stay above: higher than the level
models' own gait (~1.2 m), so it is a steady pull up, not only a floor."""
REWARD_GOAL = HopperScenario(
    "rewards",
    f"maximize:vx ; above:z={TALL_Z:g},w=1000",
    0.1,
    "towards speed, standing tall, as the paper's reward rows",
)
"""The reward table's goal. Speed alone (`maximize:vx`) ran the level models' plans into a crouch
(mean z ~1.1 m) that collapsed sooner than BC (medium-replay: after ~138 steps against BC's ~216);
the guard keeps the plans' torso up and DOG stands longer than BC on every level (README)."""


def run_policy(policy, env, episodes: int, seed: int = 0, max_steps: int = 1000) -> dict[str, np.ndarray]:
    """E episodes of a state -> action policy (the BC baseline), from the same starts as the planner's."""
    world = HopperEpisodes(env, [seed * 1000 + e for e in range(episodes)])
    x0 = world.x()
    alive = np.ones(episodes, dtype=bool)
    rewards = np.zeros((episodes, max_steps))
    states = np.full((episodes, max_steps + 1, 11), np.nan, dtype=np.float32)
    done_step = np.full(episodes, max_steps)
    terminated = np.zeros(episodes, dtype=bool)
    states[:, 0] = world.observe()
    import torch

    for t in range(max_steps):
        act = policy.act(torch.from_numpy(world.observe())).numpy().astype(np.float64)
        for e in np.nonzero(alive)[0]:
            rewards[e, t], fell = world.step(e, act[e])
            if fell:
                terminated[e], done_step[e] = True, t + 1
        states[alive, t + 1] = world.observe()[alive]
        alive &= ~terminated
        if not alive.any():
            break
    rollout = Rollout(
        states, np.zeros((episodes, 0, 3)), done_step, np.zeros(episodes, bool), rewards=rewards, terminated=terminated
    )
    return episode_metrics(rollout, world.x() - x0, float(env.unwrapped.dt))
