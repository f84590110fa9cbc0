"""The point-mass mazes as worlds: one `MazeWorld` per layout (`maze2d-open`, `maze2d-umaze`, ...)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from dog_core.errors import DogError
from dog_core.goals import parse_goal
from dog_core.goals.terms import Avoid, Reach
from dog_core.planning.agent import AgentConfig, Rollout
from dog_core.planning.guided import SamplerSettings
from dog_core.shapes import parse_shape
from dog_core.worlds.base import DrawSpec, Scenario, Scene, no_such
from dog_core.worlds.maze import MAZE_EPISODE_STEPS, maze_env_id
from dog_core.worlds.maze.controller import PDController
from dog_core.worlds.maze.env import ACTION_DIMS, STATE_DIMS, PointMazeEnv
from dog_core.worlds.maze.episodes import MazeEpisodes
from dog_core.worlds.maze.layouts import LAYOUT_TEXTS, get_layout
from dog_core.worlds.maze.metrics import maze_line, maze_metrics, plot_results
from dog_core.worlds.maze.scenarios import PAPER_START, SCENARIOS, layout_scenarios

HOPPER_ONLY = ("level", "policy", "policy_out", "learner", "ars_iterations", "sac_steps", "tall_iterations", "workers")

PLAN_SHAPES: dict[str, tuple[int, int]] = {"open": (64, 2), "umaze": (64, 2), "medium": (64, 4), "large": (96, 4)}
"""Per layout, (H, k): states per plan and env steps per plan step, so a plan reaches across the
maze (Diffuser plans 128 / 256 / 384 env steps on U-Maze / Medium / Large). A stride of 4 halves
the network's cost against H = 128 at stride 2; the executor's T_a is the stride, so the next plan
state is always in the range it was trained on."""

GUIDE_SCALES: dict[str, float] = {"open": 0.2, "umaze": 0.4, "medium": 0.4, "large": 0.2}
"""Per layout, the guidance scale of the world's sampler (the sigma^2 schedule's step at the run's
start), one for every goal on that layout's model. The open maze's was chosen on its held-out
suite's obstacle family (docs/goals.md); the D4RL layouts' on D4RL's protocol over seeds 100-199,
which the published table (seeds 0-99) does not use: at 0.2 the U-Maze and Medium plans circled
the goal instead of holding it, and Large, whose misses are arrivals, did best at 0.2
(docs/d4rl.md)."""


LAYOUT_SAMPLES: dict[str, int] = {"large": 12}
"""Plans per replan where a layout needs more than the world's 8: on Large, where the ball holds a
goal beside walls, 12 plans (with `RETRY_STUCK`) moved D4RL's multi-goal score on seeds 100-199
from 122.1 to 136.0 for 1.37x the replan's cost (16 plans alone: 136.7 for 1.69x; docs/d4rl.md)."""
RETRY_STUCK = frozenset({"large"})
"""Layouts whose episodes are sampled once more where none of their plans is clear of the walls
(`AgentConfig.retry_unfollowable`): Large's corners, where a stuck ball's plans all cut through a
wall (alone: reached 94% -> 100% on seeds 100-199, score 122.1 -> 127.0)."""


class MazeWorld:
    """A maze layout: the point mass, its walls, the D4RL-style data and the paper's nine scenarios."""

    reward_table = None
    """The maze datasets record no rewards (D4RL's maze2d protocol is another issue's)."""

    def __init__(self, layout: str) -> None:
        self.layout = get_layout(layout)
        self.scene = Scene(
            name=f"maze2d-{layout}",
            family="maze",
            env_id=maze_env_id(layout),
            state_dims=STATE_DIMS,
            action_dims=ACTION_DIMS,
            max_episode_steps=MAZE_EPISODE_STEPS[layout],
            default_dataset_id=f"dog/maze2d-{layout}-v0",
            fast_checkpoint=f"maze2d-{layout}-fast",
            plan_horizon=PLAN_SHAPES[layout][0],
            plan_stride=PLAN_SHAPES[layout][1],
            executor_max_delta=PLAN_SHAPES[layout][1],
        )
        self.draw = DrawSpec(floor_dims=("x", "y"), view="maze")
        free = self.layout.free_cells
        if self.layout.is_free_point(*PAPER_START, 0.3):
            self.default_start = PAPER_START
        else:  # the free cell nearest the grid's centre
            rows, cols = self.layout.shape
            c = min(free, key=lambda f: (f[0] - (rows - 1) / 2) ** 2 + (f[1] - (cols - 1) / 2) ** 2)
            self.default_start = (float(c[0]), float(c[1]))
        self._scenarios = SCENARIOS if layout == "open" else layout_scenarios(free, self.default_start)
        self.bench_scenarios = tuple(n for n in ("to-destination", "zero-shot") if n in self._scenarios)

    obstacle_avoid = "margin=0.25,w=20"
    """The avoid term every solid obstacle adds to a goal (the zero-shot and hybrid scenarios' own)."""

    def make_env(self, **kwargs) -> PointMazeEnv:
        return PointMazeEnv(layout=self.layout, **kwargs)

    def sampler_defaults(self) -> SamplerSettings:
        return SamplerSettings(
            samples=LAYOUT_SAMPLES.get(self.layout.name, 8),
            method="ddim",
            steps=10,
            scale=GUIDE_SCALES[self.layout.name],
            guide_schedule="sigma2",
        )

    def agent_defaults(self) -> AgentConfig:
        """Replan every 12 env steps; episodes of 400 steps, or the layout's D4RL length where longer;
        every solid obstacle an episode's env holds is avoided with `obstacle_avoid`; stuck episodes
        sampled again on the layouts in `RETRY_STUCK`."""
        return AgentConfig(
            replan_every=12,
            max_steps=max(400, self.scene.max_episode_steps),
            obstacle_avoid=self.obstacle_avoid,
            retry_unfollowable=self.layout.name in RETRY_STUCK,
        )

    def start_state(self, start: tuple[float, ...] | None) -> np.ndarray:
        xy = tuple(self.default_start if start is None else start)
        if len(xy) not in (2, 4):
            raise DogError(f"--start takes X Y for {self.scene.name}, got {len(xy)} numbers")
        state = np.zeros(4, np.float64)
        state[: len(xy)] = xy
        try:
            self.make_env().reset(options={"start": state})  # validates the start against walls
        except DogError as e:
            raise DogError(f"--start {xy[0]:g} {xy[1]:g}: {e}") from None
        return state

    def episodes(
        self, n: int, seed: int, start: tuple[float, ...] | None = None, obstacles: tuple[str, ...] = ()
    ) -> MazeEpisodes:
        env = PointMazeEnv(self.layout, obstacles=list(obstacles))
        return MazeEpisodes(env, np.tile(self.start_state(start), (n, 1)))

    def scenarios(self) -> dict[str, Scenario]:
        return self._scenarios

    def check_goal(self, goal_spec: str, obstacles: tuple[str, ...]) -> None:
        """Refuse a target off the free floor or inside a solid obstacle, and a partial goal no free
        cell can meet: goals whose terms can never hold together, named in one line."""
        shapes = [(f"the solid obstacle {spec!r}", parse_shape(spec), False) for spec in obstacles]
        goal = parse_goal(goal_spec, self.scene.state_dims)
        goal.check_consistent()
        shapes += [
            (f"{t.to_spec()!r}", t.shape, True)  # avoided, not solid: within the tolerance of its edge passes
            for t in goal.terms
            if isinstance(t, Avoid) and t.weight > 0 and (t.x, t.y) == ("x", "y")
        ]
        free = np.array(self.layout.free_cells, dtype=np.float64)
        for term in goal.terms:
            if not isinstance(term, Reach):
                continue
            if {"x", "y"} <= set(term.targets):
                tx, ty = term.targets["x"], term.targets["y"]
                if not self.layout.is_free_point(tx, ty):
                    raise DogError(f"target ({tx:g}, {ty:g}) of {term.to_spec()!r} is outside the maze's free space")
                for what, shape, avoided in shapes:
                    if shape.distance(tx, ty) < (-term.tolerance if avoided else 0.0):
                        deep = f", more than {term.tolerance:g} from its edge" if avoided else ""
                        raise DogError(
                            f"{term.to_spec()!r} and {what} can never both hold: the target ({tx:g}, {ty:g}) is "
                            f"inside it{deep}"
                        )
            for dim in ("x", "y"):
                if dim in term.targets:
                    lo, hi = free[:, "xy".index(dim)].min() - 0.5, free[:, "xy".index(dim)].max() + 0.5
                    if not lo <= term.targets[dim] <= hi:
                        raise DogError(
                            f"{term.to_spec()!r} asks {dim} = {term.targets[dim]:g}, outside the maze's free "
                            f"floor ({dim} in {lo:g}..{hi:g})"
                        )

    def metrics(self, scenario: Scenario, rollout: Rollout, batch) -> dict:
        return maze_metrics(scenario, rollout)

    def summary_line(self, metrics: dict) -> str:
        return maze_line(metrics)

    def plot(self, results: list, path: str) -> None:
        plot_results(results, self.layout, path)

    def recorder(
        self, path: str | Path, checkpoint: str, recording_name: str, trail_every: int = 1, obstacles=(), blueprint=True
    ):
        from dog_core.recording import scene_recorder
        from dog_core.worlds.maze.recording import MazeRecordingView

        view = MazeRecordingView(PointMazeEnv(self.layout).model, self.layout.bounds, trail_every)
        return scene_recorder(path, self.scene, view, checkpoint, recording_name, obstacles, blueprint)

    def suite_cases(self, families: tuple[str, ...], per_family: int, seed: int) -> list:
        """The generated held-out suite (`dog_core/worlds/maze/suite.py`) on this layout."""
        from dog_core.worlds.maze.suite import random_cases

        return random_cases(self.layout, families, per_family, seed)

    def suite_episodes(self, cases: list) -> MazeEpisodes:
        """One episode per case, each with its own solid obstacles."""
        envs = [PointMazeEnv(self.layout, obstacles=list(c.obstacles)) for c in cases]
        return MazeEpisodes(envs, np.array([[*c.start, 0.0, 0.0] for c in cases]))

    def plot_suite(self, result, path: str) -> None:
        from dog_core.worlds.maze.metrics import plot_suite_failures

        plot_suite_failures(result, self.layout, path)

    def run_d4rl_protocol(self, planner, executor, n: int, settings, agent_config, seed: int, multi: bool):
        """D4RL's maze2d protocol on this layout (`dog_core/worlds/maze/d4rl.py`)."""
        from dog_core.worlds.maze.d4rl import run_protocol

        return run_protocol(
            self.layout, self.scene.max_episode_steps, planner, executor, n, settings, agent_config, seed, multi
        )

    def plot_protocol(self, result, path: str) -> None:
        from dog_core.worlds.maze.metrics import plot_protocol_failures

        plot_protocol_failures(result, self.layout, path)

    def language(self):
        from dog_core.worlds.maze.language import maze_sheet

        return maze_sheet(self.layout)

    def pd_controller(self) -> PDController:
        return PDController()

    def generate_command(self, dataset_id: str) -> str | None:
        if dataset_id == self.scene.default_dataset_id:
            return f"python -m dog_core generate --scene {self.scene.name}"
        return None

    def generate(self, config, progress: bool) -> None:
        """D4RL's maze2d generation policy as one long stream, cut into episodes."""
        from dog_core.data.minari_writer import check_dataset_id_free, write_minari_dataset
        from dog_core.worlds.maze.datasets import GenerateConfig, generate_stream, summarize

        given = [f"--{k.replace('_', '-')}" for k in HOPPER_ONLY if getattr(config, k, None) is not None]
        if given:
            raise no_such(self.scene.name, ", ".join(given), "they set the hopper's behaviour policy and levels")
        defaults = GenerateConfig()
        cfg = GenerateConfig(
            steps=defaults.steps if config.steps is None else config.steps,
            seed=config.seed,
            action_noise=defaults.action_noise if config.action_noise is None else config.action_noise,
            episode_steps=defaults.episode_steps if config.episode_steps is None else config.episode_steps,
        )
        dataset_id = config.dataset_id or self.scene.default_dataset_id
        check_dataset_id_free(dataset_id)
        t0 = time.perf_counter()
        stream = generate_stream(self.layout, cfg, progress=progress)
        elapsed = time.perf_counter() - t0
        write_minari_dataset(
            dataset_id,
            self.scene.env_id,
            stream.episodes(cfg.episode_steps),
            description=(
                f"{self.scene.name}: D4RL maze2d generation policy (shortest grid paths + PD, action noise "
                f"{cfg.action_noise}), {cfg.steps} steps, seed {cfg.seed}, episodes of "
                f"{cfg.episode_steps} steps cut from one continuous stream; no goals stored."
            ),
            algorithm_name="d4rl-maze2d-waypoint-controller",
            code_permalink="dog_core/worlds/maze/datasets.py",
        )
        print(f"wrote dataset {dataset_id!r} ({self.scene.name}, seed {cfg.seed})")
        for line in summarize(self.layout, stream, cfg.episode_steps).lines():
            print("  " + line)
        print(f"  generation speed: {cfg.steps / elapsed:,.0f} env steps/s")


def worlds() -> list[MazeWorld]:
    return [MazeWorld(name) for name in LAYOUT_TEXTS]
