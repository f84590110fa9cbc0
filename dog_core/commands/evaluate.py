"""`evaluate`: a world's named scenarios (or a goal typed on the command line) as closed-loop
episodes in MuJoCo, as a table, JSON, the executed states, a figure and a recording."""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, replace
from typing import Annotated, Literal

import numpy as np
import tyro

from dog_core.commands.common import (
    AgentFlags,
    DeviceFlags,
    LanguageFlags,
    SamplerFlags,
    SceneFlags,
    check_outputs,
    load_models,
    write_json,
)
from dog_core.errors import DogError
from dog_core.worlds.base import Scenario, pick_scenarios
from dog_core.worlds.registry import get_world, worlds


def _scenario_help() -> str:
    families: dict[str, list[str]] = {}
    for w in worlds().values():
        names = families.setdefault(w.scene.family, [])
        names.extend(n for n in w.scenarios() if n not in names)
    return "a scenario name or all; " + "; ".join(f"{f}: {', '.join(names)}" for f, names in families.items())


@dataclass
class Evaluate(SceneFlags, DeviceFlags, SamplerFlags, AgentFlags, LanguageFlags):
    """Run a world's scenarios (or --goal) as closed-loop episodes."""

    scenario: Annotated[str, tyro.conf.arg(help=_scenario_help())] = "all"
    episodes: int = 100
    start: tuple[float, float] | None = None
    """start position X Y (mazes; default: the world's start)"""
    goal: str | None = None
    """a custom goal spec (runs one 'custom' scenario)"""
    obstacle: Annotated[tuple[str, ...], tyro.conf.UseAppendAction] = ()
    """a solid obstacle spec (repeatable); the planner is told of it by an avoid term with the
    world's margin and weight"""
    avoid_obstacles: bool = True
    """add each solid obstacle's avoid term to the goal (--no-avoid-obstacles: physics only, for
    experiments)"""
    go_on: bool = False
    """run every episode to --max-steps, even after its goal's reach/partial terms hold (default:
    it ends on arrival)"""
    seed: int = 0
    method: Annotated[tuple[Literal["guided", "rank", "pd", "all"], ...], tyro.conf.UseAppendAction] = ()
    """guided (default), rank (unguided best-of-N), pd (the world's hand-written controller); repeatable"""
    scale: float | None = None
    """guidance scale for every scenario (default: each its own)"""
    suite: Literal["random"] | None = None
    """run a generated held-out suite instead of the scenarios: --cases per family, drawn from --seed"""
    cases: int = 20
    """with --suite: cases per family"""
    protocol: Literal["d4rl", "d4rl-multi"] | None = None
    """D4RL's maze2d protocol (U-Maze, Medium, Large): the layout's goal cell (d4rl) or a random one
    per episode (d4rl-multi), D4RL's starts and episode lengths, its normalised sparse return"""
    families: str = "reach,obstacles,partial,heading,mix"
    """with --suite: a comma list of the families to draw"""
    checkpoint: str | None = None
    json: str | None = None
    """write the metrics of every scenario here"""
    trajectories: str | None = None
    """write the executed states (with their dims) here (.npz)"""
    plot: str | None = None
    """draw the world's figure of the scenarios here (.png)"""
    record: str | None = None
    """log every episode to this rerun recording (.rrd)"""


def _ms(latency: float | None) -> str:
    """A latency for the summary lines: '-' where no episode needed a plan (each began satisfied)."""
    return "-" if latency is None else f"{latency:.0f} ms"


def run(args: Evaluate) -> int:
    from dog_core.evaluation.evaluate import METHODS, evaluate_scenario, scenario_agent_config

    world = get_world(args.scene)
    scene = world.scene
    check_outputs(json=(args.json, "json"), trajectories=(args.trajectories, "npz"), plot=(args.plot, "figure"))
    if args.suite is not None and args.protocol is not None:
        raise DogError("--suite and --protocol exclude each other")
    if args.suite is not None:
        return run_suite_command(args, world)
    if args.protocol is not None:
        return run_protocol_command(args, world)
    if args.text is not None and args.scenario != "all":
        raise DogError("--text and --scenario exclude each other: --text runs its own 'custom' goal")
    goal, said = args.text_goal(world, args.goal, tuple(args.obstacle), args.start)
    if goal is not None or args.obstacle:
        scenarios = [Scenario("custom", goal or "", tuple(args.obstacle), description="a custom goal")]
    else:
        scenarios = pick_scenarios(world.scenarios(), args.scenario)
    available = [m for m in METHODS if m != "pd" or world.pd_controller() is not None]
    methods = available if "all" in args.method else list(dict.fromkeys(args.method or ("guided",)))
    if "pd" in methods and world.pd_controller() is None:
        raise DogError(f"--method pd: scene {scene.name!r} has no hand-written controller to compare with")
    if args.start is not None:
        world.start_state(args.start)  # refused where the world has no --start
    for sc in scenarios:  # check every goal before running anything
        world.check_goal(sc.goal, sc.obstacles)
    settings = args.sampler(world.sampler_defaults())
    base, fixed = args.agent(world.agent_defaults(), scene.state_dims)
    directory, planner, executor = load_models(args.checkpoint, scene, args.torch_device())
    recorder = None
    if args.record:
        recorder = world.recorder(args.record, planner.checkpoint_id, f"evaluate {scene.name}", trail_every=10)
        print(f"recording every episode to {args.record}")
    results, report = [], {}
    try:
        for sc in scenarios:
            for method in methods:
                scaled = sc.sampler(settings) if args.scale is None else replace(settings, scale=args.scale)
                cfg = scenario_agent_config(sc, base, scene.state_dims, fixed)
                t0 = time.perf_counter()
                res = evaluate_scenario(
                    world,
                    planner,
                    executor,
                    sc,
                    args.episodes,
                    scaled,
                    cfg,
                    args.start,
                    method,
                    args.seed,
                    recorder,
                    avoid_obstacles=args.avoid_obstacles,
                    go_on=args.go_on,
                )
                m = res.metrics
                m["seconds"] = time.perf_counter() - t0
                print(
                    f"{sc.name:15s} {method:7s} {world.summary_line(m)}  plan p50 {_ms(m['plan_latency_ms_p50'])}  "
                    f"({m['seconds']:.0f} s)",
                    flush=True,
                )
                if res.rollout.recording_error:
                    print(
                        f"warning: {res.rollout.recording_error}; evaluation goes on without recording", file=sys.stderr
                    )
                results.append(res)
                report.setdefault(sc.name, {})[method] = m
    finally:
        if recorder is not None:
            recorder.close()
            print(f"recording: {recorder.failed or recorder.path}", file=sys.stderr if recorder.failed else sys.stdout)
    write_json(
        args.json,
        {
            "scene": scene.name,
            "checkpoint": str(directory),
            "settings": settings.__dict__,  # each scenario's "guidance_scale" is in its metrics
            "agent": base.__dict__,  # each scenario's own agent settings are in its metrics
            "seed": args.seed,
            "scenarios": report,
        }
        | ({"goal_from_text": said.to_json()} if said is not None else {}),
    )
    try:
        if args.trajectories:
            arrays = {f"{r.scenario.name}/{r.method}/states": r.rollout.states for r in results}
            np.savez(
                args.trajectories,
                dims=np.array(scene.state_dims),
                obstacles=json.dumps({r.scenario.name: list(r.scenario.obstacles) for r in results}),
                **arrays,
            )
        if args.plot:
            world.plot([r for r in results if r.method == methods[0]], args.plot)
    except OSError as e:
        raise DogError(f"cannot write results: {e}") from None
    return 0


def run_protocol_command(args: Evaluate, world) -> int:
    """`evaluate --protocol d4rl|d4rl-multi`: D4RL's maze2d protocol with the world's default settings."""
    from dog_core.evaluation.evaluate import latency_metrics

    protocol = getattr(world, "run_d4rl_protocol", None)
    if protocol is None:
        raise DogError(f"--protocol {args.protocol}: scene {world.scene.name!r} is not a D4RL maze2d layout")
    given = [
        flag
        for flag, v in (
            ("--goal", args.goal),
            ("--text", args.text),
            ("--obstacle", args.obstacle),
            ("--start", args.start),
            ("--method", args.method),
            ("--go-on", args.go_on),
            ("--record", args.record),
            ("--trajectories", args.trajectories),
        )
        if v
    ]
    if args.scenario != "all":
        given.append("--scenario")
    if given:
        raise DogError(f"{', '.join(given)}: not for --protocol, which fixes its own starts, goal and episode length")
    settings = args.sampler(world.sampler_defaults())
    if args.scale is not None:
        settings = replace(settings, scale=args.scale)
    config, _ = args.agent(world.agent_defaults(), world.scene.state_dims)
    directory, planner, executor = load_models(args.checkpoint, world.scene, args.torch_device())
    multi = args.protocol == "d4rl-multi"
    t0 = time.perf_counter()
    result = protocol(planner, executor, args.episodes, settings, config, args.seed, multi)
    seconds = time.perf_counter() - t0
    layout = world.scene.name.removeprefix("maze2d-")
    m = result.summary(layout, multi) | {
        "scene": world.scene.name,
        "checkpoint": str(directory),
        "seed": args.seed,
        "settings": settings.__dict__,
        "agent": config.__dict__,
        "seconds": seconds,
    }
    m.update(latency_metrics(result.rollout))
    pub = m["diffuser_published"]
    print(
        f"{world.scene.name} {args.protocol}: normalised score {m['score_mean']:.1f} +- {m['score_stderr']:.1f} "
        f"(return {m['return_mean']:.1f} over {world.scene.max_episode_steps} steps, {m['episodes']} episodes, "
        f"reached {100 * m['reached_rate']:.0f}%); Diffuser published {pub[0]:.1f} +- {pub[1]:.1f}; "
        f"replan p50 {_ms(m['plan_latency_ms_p50'])}; {seconds:.0f} s"
    )
    write_json(args.json, m)
    if args.plot:
        write_figure(world.plot_protocol, result, args.plot)
        print(f"figure of the lowest-scoring episodes: {args.plot}")
    return 0


def run_suite_command(args: Evaluate, world) -> int:
    """`evaluate --suite random`: every case one episode, with the world's default settings."""
    from dog_core.evaluation.suite import run_suite

    if (
        args.goal is not None
        or args.text is not None
        or args.obstacle
        or args.scenario != "all"
        or args.start is not None
    ):
        raise DogError(
            "--suite draws its own starts, goals and obstacles: give no --goal, --text, --obstacle, --start or --scenario"
        )
    unused = [f for f, v in (("--method", args.method), ("--go-on", args.go_on), ("--record", args.record)) if v]
    unused += ["--trajectories"] if args.trajectories else []
    if unused:
        raise DogError(f"{', '.join(unused)}: not for --suite, which runs every case once, guided, ending on arrival")
    if args.cases < 1:
        raise DogError(f"--cases must be >= 1, got {args.cases}")
    families = tuple(f.strip() for f in args.families.split(",") if f.strip())
    if not families:
        raise DogError("--families is empty: name at least one family")
    cases = world.suite_cases(families, args.cases, args.seed)
    settings = args.sampler(world.sampler_defaults())
    if args.scale is not None:
        settings = replace(settings, scale=args.scale)
    config, _ = args.agent(world.agent_defaults(), world.scene.state_dims)
    _, planner, executor = load_models(args.checkpoint, world.scene, args.torch_device())
    t0 = time.perf_counter()
    result = run_suite(world, planner, executor, cases, settings, config, args.seed, args.avoid_obstacles)
    seconds = time.perf_counter() - t0
    report = result.report()
    version = cases[0].version
    print(f"suite random v{version}, seed {args.seed}, {args.cases} cases per family, {seconds:.0f} s")
    print("| family | cases | success | contact |\n|---|---|---|---|")
    for fam, m in report["families"].items():
        print(f"| {fam} | {m['cases']} | {100 * m['success_rate']:.0f}% | {100 * m['contact_rate']:.0f}% |")
    report |= {
        "scene": world.scene.name,
        "suite": {"name": "random", "version": version, "seed": args.seed, "per_family": args.cases},
        "settings": settings.__dict__,
        "agent": config.__dict__,
        "seconds": seconds,
    }
    write_json(args.json, report)
    if args.plot:
        write_figure(world.plot_suite, result, args.plot)
    return 0


def write_figure(draw, result, path: str) -> None:
    """`draw(result, path)`, a disk error as one line naming the file."""
    try:
        draw(result, path)
    except OSError as e:
        raise DogError(f"cannot write {path}: {e.strerror}") from None
