"""`python -m dog_core <command>`: everything the playground does, headless.

Each subcommand is one function taking the parsed arguments. A `DogError` (bad user input) is
printed as one line `error: ...` with exit code 2, never a traceback; Ctrl-C and SIGTERM exit
with 130 after the command has cleaned up after itself.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from collections.abc import Sequence

from dog_core.errors import DogError


def _cmd_generate(args: argparse.Namespace) -> int:
    from dog_core.data.generate import (
        GenerateConfig,
        check_dataset_id_free,
        generate_stream,
        summarize,
        write_minari_dataset,
    )
    from dog_core.data.hopper import level_of
    from dog_core.data.loader import generate_command
    from dog_core.envs import get_layout
    from dog_core.scenes import get_scene

    scene = get_scene(args.scene)
    if scene.layout is None and scene.name == "hopper":
        return _generate_hopper(args)
    if scene.layout is None:
        raise DogError(f"scene {scene.name!r} has no maze data generator")
    hopper_only = (args.level, args.policy, args.policy_out, args.ars_iterations, args.workers)
    if any(v is not None for v in hopper_only):
        raise DogError("--level, --policy, --policy-out, --ars-iterations and --workers are for --scene hopper")
    config = GenerateConfig(
        steps=1_000_000 if args.steps is None else args.steps,
        seed=args.seed,
        action_noise=0.5 if args.action_noise is None else args.action_noise,
        episode_steps=1000 if args.episode_steps is None else args.episode_steps,
    )
    dataset_id = args.dataset_id or scene.default_dataset_id
    if level_of(dataset_id) is not None:
        raise DogError(f"{dataset_id!r} is the hopper's data, not a maze's: `{generate_command(dataset_id)}`")
    check_dataset_id_free(dataset_id)
    layout = get_layout(scene.layout)
    t0 = time.perf_counter()
    stream = generate_stream(layout, config, progress=not args.quiet)
    elapsed = time.perf_counter() - t0
    episodes = stream.episodes(config.episode_steps)
    write_minari_dataset(
        dataset_id,
        scene,
        episodes,
        description=(
            f"{scene.name}: D4RL maze2d generation policy (shortest grid paths + PD, action noise "
            f"{config.action_noise}), {config.steps} steps, seed {config.seed}, episodes of "
            f"{config.episode_steps} steps cut from one continuous stream; no goals stored."
        ),
        algorithm_name="d4rl-maze2d-waypoint-controller",
    )
    print(f"wrote dataset {dataset_id!r} ({scene.name}, seed {config.seed})")
    for line in summarize(layout, stream, config.episode_steps).lines():
        print("  " + line)
    print(f"  generation speed: {config.steps / elapsed:,.0f} env steps/s")
    return 0


def _generate_hopper(args: argparse.Namespace) -> int:
    """`generate --scene hopper`: train (--policy-out) or load (--policy) the ARS behaviour policy, then
    record the D4RL-style levels."""
    import os

    from dog_core.data.ars import ARSConfig
    from dog_core.data.generate import check_dataset_id_free
    from dog_core.data.hopper import (
        DEFAULT_POLICY_DIR,
        HopperGenerateConfig,
        load_behaviour,
        parse_levels,
        train_behaviour,
    )

    if args.episode_steps is not None:
        raise DogError("--episode-steps is for the maze scenes; hopper episodes end when it falls or after 1000 steps")
    if args.policy is not None and args.policy_out is not None:
        raise DogError("give --policy (use a trained policy) or --policy-out (train a new one), not both")
    workers = args.workers if args.workers is not None else max(1, min(os.cpu_count() or 1, 8))
    config = HopperGenerateConfig(
        levels=parse_levels(args.level or "all"),
        steps=200_000 if args.steps is None else args.steps,
        seed=args.seed,
        action_noise=0.0 if args.action_noise is None else args.action_noise,
        workers=workers,
        dataset_id=args.dataset_id,
    )
    for level in config.levels:
        check_dataset_id_free(config.dataset_id_for(level))
    if args.policy_out is not None:
        ars_kwargs = {} if args.ars_iterations is None else {"iterations": args.ars_iterations}
        ars = ARSConfig(seed=args.seed, workers=workers, **ars_kwargs)
        behaviour = train_behaviour(ars, args.policy_out, progress=not args.quiet)
        t = behaviour.training
        print(
            f"trained ARS on Hopper-v5 (seed {ars.seed}): {t['env_steps']:,} env steps in {t['wall_s']:.0f} s "
            f"({t['steps_per_s']:,.0f} steps/s, {workers} workers); wrote {args.policy_out}"
        )
    else:
        behaviour = load_behaviour(args.policy or DEFAULT_POLICY_DIR)
    for role, meta in (("expert", behaviour.expert_meta), ("medium", behaviour.medium_meta)):
        ev = meta["evaluation"]
        print(
            f"  {role} policy: iteration {meta['iteration']}, return {ev['return_mean']:.0f} +- "
            f"{ev['return_std']:.0f} over {ev['episodes']} episodes"
        )
    from dog_core.data.hopper import generate as generate_hopper

    generate_hopper(config, behaviour, progress=not args.quiet, on_written=lambda r: print(f"wrote dataset {r.line()}"))
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from dog_core.data.loader import load_offline_dataset, union_of
    from dog_core.scenes import get_scene
    from dog_core.training.train import scene_defaults, train_executor, train_planner

    if args.planner_only + args.executor_only + args.baseline > 1:
        raise DogError("--planner-only, --executor-only and --baseline exclude each other")
    scene = get_scene(args.scene)
    dataset_id = args.dataset_id or scene.default_dataset_id
    common = {k: v for k, v in (("seed", args.seed), ("threads", args.threads)) if v is not None}
    planner_cfg, executor_cfg = scene_defaults(scene)
    p_loop = {**common, **({"steps": args.planner_steps} if args.planner_steps is not None else {})}
    e_loop = {**common, **({"steps": args.executor_steps} if args.executor_steps is not None else {})}
    shape = {k: v for k, v in (("horizon", args.horizon), ("stride", args.stride)) if v is not None}
    net = {
        k: v
        for k, v in (("dim", args.dim), ("dim_mults", args.dim_mults), ("activation", args.activation))
        if v is not None
    }
    planner_cfg = replace(
        planner_cfg, loop=replace(planner_cfg.loop, **p_loop), unet=replace(planner_cfg.unet, **net), **shape
    )
    executor_cfg = replace(executor_cfg, loop=replace(executor_cfg.loop, **e_loop))
    dataset = union_of([load_offline_dataset(i.strip()) for i in dataset_id.split(",") if i.strip()])
    print(f"dataset {dataset.dataset_id!r}: {dataset.num_episodes} episodes, {dataset.num_steps} steps -> {args.out}")
    jobs = [("planner", train_planner, planner_cfg), ("executor", train_executor, executor_cfg)]
    if args.baseline:
        from dog_core.training.train import BCTrainConfig, train_bc

        bc_cfg = BCTrainConfig()
        jobs = [("bc", train_bc, replace(bc_cfg, loop=replace(bc_cfg.loop, **e_loop)))]
    for name, train, cfg in jobs:
        if (name == "planner" and args.executor_only) or (name == "executor" and args.planner_only):
            continue
        r = train(scene, dataset, cfg, args.out, progress=not args.quiet)
        tail = r.losses[-100:]
        print(
            f"{name}: {r.steps} steps (resumed from {r.resumed_from}), {r.seconds:.0f} s, "
            f"final loss {sum(tail) / max(len(tail), 1):.4f}"
        )
    return 0


def _checkpoint(args: argparse.Namespace, scene):
    """The checkpoint dir (--checkpoint or the scene's shipped one) and the command that makes it."""
    from dog_core.planning.planner import TRAIN_HINT

    directory = args.checkpoint or scene.checkpoint_dir
    return directory, TRAIN_HINT.format(scene=scene.name, dataset=scene.default_dataset_id, out=directory)


def _cmd_sample(args: argparse.Namespace) -> int:
    import numpy as np

    from dog_core.goals import parse_goal
    from dog_core.planning.guided import SamplerSettings, sample_plans
    from dog_core.planning.planner import DiffusionPlanner
    from dog_core.scenes import get_scene

    scene = get_scene(args.scene)
    if args.samples < 1:
        raise DogError(f"--samples must be >= 1, got {args.samples}")
    env = scene.make_env()
    try:
        env.reset(options={"start": args.start})  # validates the start against walls
    except DogError as e:
        raise DogError(f"--start {args.start[0]:g} {args.start[1]:g}: {e}") from None
    goal = parse_goal(args.goal or "", scene.state_dims)
    settings = SamplerSettings(
        samples=args.samples, method=args.method, steps=args.steps, scale=args.scale, grad_norm=args.grad_norm
    )
    directory, hint = _checkpoint(args, scene)
    planner = DiffusionPlanner.load(directory, hint=hint)
    plan = sample_plans(planner, goal, np.array(args.start), settings, seed=args.seed)
    plans = plan.plans[0]
    energies = {f"energy_{name}": values[0] for name, values in plan.terms.items()}
    try:
        np.savez(
            args.out,
            plans=plans,
            dims=np.array(planner.state_dims),
            stride=planner.stride,
            start=np.array(args.start),
            goal=goal.to_spec(),
            energy=plan.energy[0],
            valid=plan.valid[0],
            chosen=plan.chosen[0],
            **energies,
        )
    except OSError as e:
        raise DogError(f"cannot write {args.out}: {e.strerror}") from None
    print(
        f"wrote {args.out}: plans {plans.shape} ({', '.join(planner.state_dims)}), stride {planner.stride}, "
        f"goal {goal.to_spec() or '(none)'}, {plan.seconds:.2f} s ({args.method})"
    )
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    import json
    from dataclasses import replace

    import numpy as np

    from dog_core.envs import get_layout
    from dog_core.evaluation.evaluate import METHODS, plot_results
    from dog_core.evaluation.scenarios import PAPER_START, Scenario, get_scenarios
    from dog_core.goals import parse_goal
    from dog_core.goals.terms import Reach
    from dog_core.models.executor import load_executor
    from dog_core.planning.agent import AgentConfig
    from dog_core.planning.guided import SamplerSettings
    from dog_core.planning.planner import DiffusionPlanner
    from dog_core.scenes import get_scene
    from dog_core.shapes import parse_shape

    scene = get_scene(args.scene)
    if scene.name == "hopper":
        return _cmd_evaluate_hopper(args, scene)
    if scene.layout is None:
        raise DogError(f"scene {scene.name!r} has no scenarios")
    if args.held_dims is not None:
        raise DogError("--held-dims is for the hopper scene")
    layout = get_layout(scene.layout)
    args.max_steps = 400 if args.max_steps is None else args.max_steps
    args.replan_every = 12 if args.replan_every is None else args.replan_every
    start = tuple(args.start) if args.start else PAPER_START
    if args.goal is not None or args.obstacle:
        for spec in args.obstacle:
            parse_shape(spec)
        scenarios = [Scenario("custom", args.goal or "", tuple(args.obstacle), success="")]
    else:
        scenarios = get_scenarios(args.scenario)
    methods = list(METHODS) if "all" in args.method else list(dict.fromkeys(args.method))
    for sc in scenarios:  # check every goal before running anything
        for term in parse_goal(sc.goal, scene.state_dims).terms:
            if isinstance(term, Reach) and {"x", "y"} <= set(term.targets):
                tx, ty = term.targets["x"], term.targets["y"]
                if not layout.is_free_point(tx, ty):
                    raise DogError(f"target ({tx:g}, {ty:g}) of {term.to_spec()!r} is outside the maze's free space")
    directory, hint = _checkpoint(args, scene)
    planner = DiffusionPlanner.load(directory, hint=hint)
    executor = load_executor(directory, hint=hint)
    settings = SamplerSettings(
        samples=args.samples, method=args.sample_method, steps=args.steps, grad_norm=args.grad_norm
    )  # the scale is each scenario's own unless --scale gives one for all
    settings = _with_warm_fraction(settings, args)
    blend = {} if args.path_velocity is None else {"path_velocity": args.path_velocity}
    agent_cfg = AgentConfig(replan_every=args.replan_every, max_steps=args.max_steps, **blend)
    recorder = _open_recorder(args.record, scene, planner, layout) if args.record else None
    results, report = [], {}
    try:
        for sc in scenarios:
            for method in methods:
                scaled = replace(settings, scale=sc.scale if args.scale is None else args.scale)
                warm = sc.warm_start if args.warm_start is None else args.warm_start
                ahead = sc.lookahead if args.lookahead is None else args.lookahead
                cfg = replace(agent_cfg, warm_start=warm, lookahead=ahead)
                results.append(_evaluate_one(planner, executor, layout, sc, method, start, scaled, cfg, args, recorder))
                report.setdefault(sc.name, {})[method] = results[-1].metrics
    finally:
        if recorder is not None:
            recorder.close()
            print(f"recording: {recorder.failed or recorder.path}", file=sys.stderr if recorder.failed else sys.stdout)
    report_all = {
        "scene": scene.name,
        "checkpoint": str(directory),
        "settings": settings.__dict__,  # each scenario's "guidance_scale" is in its metrics
        "agent": agent_cfg.__dict__,  # each scenario's "warm_start" is in its metrics
        "seed": args.seed,
        "scenarios": report,
    }
    try:
        if args.json:
            with open(args.json, "w") as f:
                json.dump(report_all, f, indent=2)
        if args.trajectories:
            arrays = {f"{r.scenario.name}/{r.method}/states": r.rollout.states for r in results}
            np.savez(
                args.trajectories,
                dims=np.array(scene.state_dims),
                obstacles=json.dumps({r.scenario.name: list(r.scenario.obstacles) for r in results}),
                **arrays,
            )
        if args.plot:
            plot_results([r for r in results if r.method == methods[0]], layout, args.plot)
    except OSError as e:
        raise DogError(f"cannot write results: {e}") from None
    return 0


def _load_models(args: argparse.Namespace, scene):
    from dog_core.models.executor import load_executor
    from dog_core.planning.planner import DiffusionPlanner

    directory, hint = _checkpoint(args, scene)
    return directory, DiffusionPlanner.load(directory, hint=hint), load_executor(directory, hint=hint)


def _write_json(path: str | None, report: dict) -> None:
    import json

    if not path:
        return
    try:
        with open(path, "w") as f:
            json.dump(report, f, indent=2)
    except OSError as e:
        raise DogError(f"cannot write {path}: {e.strerror}") from None


def _with_warm_fraction(settings, args: argparse.Namespace):
    from dataclasses import replace

    fraction = getattr(args, "warm_fraction", None)
    if fraction is None:
        return settings
    if not 0.0 < fraction <= 1.0:
        raise DogError(f"--warm-fraction must be in (0, 1], got {fraction}")
    return replace(settings, warm_fraction=fraction)


def _held_dims(text: str, scene) -> tuple[int, ...]:
    """`--held-dims`: a comma list of the scene's state dim names, or `none`."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    if names == ["none"]:
        return ()
    bad = [n for n in names if n not in scene.state_dims]
    if bad or not names:
        raise DogError(
            f"--held-dims: unknown dim {', '.join(bad) or text!r}; dims: {', '.join(scene.state_dims)} or none"
        )
    return tuple(scene.state_dims.index(n) for n in names)


def _hopper_settings(args: argparse.Namespace):
    from dog_core.planning.agent import AgentConfig
    from dog_core.planning.guided import SamplerSettings
    from dog_core.scenes import get_scene

    settings = SamplerSettings(
        samples=args.samples, method=args.sample_method, steps=args.steps, grad_norm=args.grad_norm
    )
    settings = _with_warm_fraction(settings, args)
    scene = get_scene("hopper")
    held = args.held_dims  # evaluate and rewards both take --held-dims
    agent_cfg = AgentConfig(
        warm_start=bool(getattr(args, "warm_start", None)),  # the hopper replans cold unless asked
        replan_every=4 if args.replan_every is None else args.replan_every,
        held_dims=() if held is None else _held_dims(held, scene),
        max_steps=1000 if args.max_steps is None else args.max_steps,
        path_velocity=0.0 if args.path_velocity is None else args.path_velocity,
        lookahead=scene.waypoint_lookahead if getattr(args, "lookahead", None) is None else args.lookahead,
    )
    return settings, agent_cfg


def _scenario_agent(args: argparse.Namespace, scenario, base, scene):
    """`base` with the hopper scenario's own replan interval and held dims, unless the CLI gave them for all."""
    from dataclasses import replace

    cfg = scenario.agent_config(base, scene.state_dims)
    if args.replan_every is not None:
        cfg = replace(cfg, replan_every=base.replan_every)
    if args.held_dims is not None:
        cfg = replace(cfg, held_dims=base.held_dims)
    return cfg


def _cmd_evaluate_hopper(args: argparse.Namespace, scene) -> int:
    """The hopper's speed and height scenarios: distributions as JSON and a PNG."""
    from dataclasses import replace

    from dog_core.evaluation.hopper import HopperScenario, evaluate_hopper_scenario, get_hopper_scenarios, plot_hopper
    from dog_core.goals import parse_goal

    if args.obstacle or args.start:
        raise DogError("the hopper scene takes no --obstacle or --start (every episode starts standing)")
    if (args.method or ["guided"]) != ["guided"]:
        raise DogError("the hopper scene runs only --method guided")
    if args.record or args.trajectories:
        raise DogError("--record and --trajectories are maze-only for now; the hopper writes --json and --plot")
    if args.goal is not None:
        scenarios = [HopperScenario("custom", args.goal, 0.1, "a custom goal")]
    else:
        scenarios = get_hopper_scenarios("all" if args.scenario == "all" else args.scenario)
    for sc in scenarios:
        parse_goal(sc.goal, scene.state_dims)
    settings, agent_cfg = _hopper_settings(args)
    directory, planner, executor = _load_models(args, scene)
    env = scene.make_env()
    results, report = [], {}
    for sc in scenarios:
        scaled = replace(settings, scale=sc.scale if args.scale is None else args.scale)
        t0 = time.perf_counter()
        cfg = _scenario_agent(args, sc, agent_cfg, scene)
        res = evaluate_hopper_scenario(planner, executor, env, sc, args.episodes, scaled, cfg, seed=args.seed)
        m = res.metrics
        m["seconds"] = time.perf_counter() - t0
        results.append(res)
        report[sc.name] = m
        print(
            f"{sc.name:9s} speed {m['speed_mean']:.2f} +- {m['speed_std']:.2f} m/s  height {m['height_mean']:.3f} "
            f"+- {m['height_std']:.3f} m  return {m['normalized_return_mean']:.1f}  falls {100 * m['fall_rate']:.0f}%  "
            f"plan p50 {m['plan_latency_ms_p50']:.0f} ms  ({m['seconds']:.0f} s)",
            flush=True,
        )
    _write_json(
        args.json,
        {
            "scene": scene.name,
            "checkpoint": str(directory),
            "settings": settings.__dict__,
            "agent": agent_cfg.__dict__,  # each scenario's own replan_every and held_dims are in its metrics
            "seed": args.seed,
            "scenarios": report,
        },
    )
    if args.plot:
        try:
            plot_hopper(results, args.plot)
        except OSError as e:
            raise DogError(f"cannot write {args.plot}: {e.strerror}") from None
    return 0


def _cmd_rewards(args: argparse.Namespace) -> int:
    """The reward table: DOG guided towards speed vs BC vs the dataset, per hopper level."""
    from dataclasses import replace

    from dog_core.data.hopper import dataset_id_for
    from dog_core.data.loader import load_offline_dataset
    from dog_core.evaluation.hopper import (
        LEVEL_CHECKPOINTS,
        LEVELS,
        PAPER_SCORES,
        REWARD_GOAL,
        evaluate_hopper_scenario,
        normalized_return,
        run_policy,
        summarize,
    )
    from dog_core.goals import parse_goal
    from dog_core.models.bc import load_bc
    from dog_core.models.executor import load_executor
    from dog_core.planning.planner import DiffusionPlanner
    from dog_core.scenes import ASSETS, get_scene

    scene = get_scene("hopper")
    levels = [lv.strip() for lv in args.levels.split(",") if lv.strip()]
    for lv in levels:
        if lv not in LEVELS:
            raise DogError(f"unknown level {lv!r}; known: {', '.join(LEVELS)}")
    settings, agent_cfg = _hopper_settings(args)
    settings = replace(settings, scale=REWARD_GOAL.scale if args.scale is None else args.scale)
    goal = replace(REWARD_GOAL, goal=REWARD_GOAL.goal if args.goal is None else args.goal)
    parse_goal(goal.goal, scene.state_dims)  # a bad goal fails before anything loads
    env = scene.make_env()
    report, lines = {}, []
    for lv in levels:
        directory = ASSETS / "checkpoints" / LEVEL_CHECKPOINTS[lv]
        hint = (
            f"python -m dog_core train --scene hopper --dataset-id {dataset_id_for(lv)} --out {directory} [--baseline]"
        )
        dataset = load_offline_dataset(dataset_id_for(lv))
        if dataset.returns is None:
            raise DogError(f"dataset {dataset.dataset_id!r} records no rewards")
        data_score = float(normalized_return(dataset.returns).mean())
        t0 = time.perf_counter()
        planner, executor = DiffusionPlanner.load(directory, hint=hint), load_executor(directory, hint=hint)
        cfg = _scenario_agent(args, goal, agent_cfg, scene)
        dog = evaluate_hopper_scenario(planner, executor, env, goal, args.episodes, settings, cfg, args.seed)
        bc = summarize(run_policy(load_bc(directory, hint=hint), env, args.episodes, args.seed, agent_cfg.max_steps))
        row = {
            "dataset_id": dataset.dataset_id,
            "dataset_normalized_return": data_score,
            "bc": bc,
            "dog": dog.metrics,
            "paper": {"bc": PAPER_SCORES[lv][0], "dog": PAPER_SCORES[lv][1]},
            "seconds": time.perf_counter() - t0,
        }
        report[lv] = row
        line = (
            f"{lv:14s} dataset {data_score:6.1f}  BC {bc['normalized_return_mean']:6.1f} +- {bc['normalized_return_std']:4.1f} "
            f"(falls {100 * bc['fall_rate']:3.0f}%)  DOG {dog.metrics['normalized_return_mean']:6.1f} +- "
            f"{dog.metrics['normalized_return_std']:4.1f} (falls {100 * dog.metrics['fall_rate']:3.0f}%)  "
            f"paper BC {PAPER_SCORES[lv][0]:.1f} DOG {PAPER_SCORES[lv][1]:.1f}  ({row['seconds']:.0f} s)"
        )
        lines.append(line)
        print(line, flush=True)
    _write_json(
        args.json,
        {
            "episodes": args.episodes,
            "goal": goal.goal,
            "settings": settings.__dict__,
            "agent": agent_cfg.__dict__,
            "seed": args.seed,
            "levels": report,
        },
    )
    return 0


def _open_recorder(path: str, scene, planner, layout):
    """A recorder for `evaluate --record`, refusing a bad path before anything runs."""
    from dog_core.envs.point_maze import PointMazeEnv
    from dog_core.recording import RerunRecorder

    rec = RerunRecorder(
        path,
        scene=scene.name,
        checkpoint=planner.checkpoint_id,
        model=PointMazeEnv(layout).model,
        bounds=layout.bounds,
        recording_name=f"evaluate {scene.name}",
        trail_every=10,
    )
    print(f"recording every episode to {path}")
    return rec


def _evaluate_one(planner, executor, layout, sc, method, start, settings, agent_cfg, args, recorder):
    """One scenario x method, timed and printed as one line."""
    import numpy as np

    from dog_core.evaluation.evaluate import evaluate_scenario

    t0 = time.perf_counter()
    res = evaluate_scenario(
        planner,
        executor,
        layout,
        sc,
        args.episodes,
        start,
        settings,
        agent_cfg,
        method=method,
        seed=args.seed,
        recorder=recorder,
    )
    res.metrics["seconds"] = time.perf_counter() - t0
    m = res.metrics
    rate = f"{100 * m['success_rate']:.0f}%" if "success_rate" in m else "-"
    print(
        f"{sc.name:15s} {method:7s} success {rate:>5s}  path {m['path_length_mean']:.2f}  "
        f"end {np.round(m['endpoint_mean'], 2).tolist()} +- {np.round(m['endpoint_std'], 2).tolist()}  "
        f"contact {100 * m['obstacle_contact_rate']:.0f}%  plan p50 {m['plan_latency_ms_p50']:.0f} ms  "
        f"({m['seconds']:.0f} s)",
        flush=True,
    )
    if res.rollout.recording_error:
        print(f"warning: {res.rollout.recording_error}; evaluation goes on without recording", file=sys.stderr)
    return res


def _cmd_bench(args: argparse.Namespace) -> int:
    from dog_core.bench import format_tables, run_bench, write_json
    from dog_core.models.executor import load_executor
    from dog_core.planning.planner import DiffusionPlanner
    from dog_core.scenes import get_scene

    scene = get_scene(args.scene)
    directory, hint = _checkpoint(args, scene)
    planner = DiffusionPlanner.load(directory, hint=hint)
    executor = load_executor(directory, hint=hint)
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    sizes = (
        dict(
            episodes=2, reference_episodes=2, samples=4, replans=2, reference_replans=2, scaling_repeats=1, max_steps=24
        )
        if args.tiny
        else dict(episodes=args.episodes, reference_episodes=args.reference_episodes, replans=args.replans)
    )
    report = run_bench(planner, executor, **sizes, progress=lambda line: print(line, flush=True))
    print()
    print(format_tables(report))
    if args.json:
        try:
            write_json(report, args.json)
        except OSError as e:
            raise DogError(f"cannot write {args.json}: {e}") from None
    return 0


def build_parser() -> argparse.ArgumentParser:
    from dog_core.scenes import DEFAULT_SCENE

    parser = argparse.ArgumentParser(prog="python -m dog_core", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    gen = sub.add_parser("generate", help="write a scene's offline dataset (Minari)")
    gen.add_argument("--scene", default=DEFAULT_SCENE, help="scene name (default %(default)s)")
    gen.add_argument(
        "--steps", type=int, default=None, help="env steps (default 1000000 for mazes; hopper: 200000 per level)"
    )
    gen.add_argument("--seed", type=int, default=0, help="random seed (default %(default)s)")
    gen.add_argument(
        "--dataset-id", default=None, help="Minari dataset id (default: the scene's, e.g. dog/maze2d-open-v0)"
    )
    gen.add_argument(
        "--action-noise", type=float, default=None, help="action noise std (default 0.5 for mazes, 0 for hopper)"
    )
    gen.add_argument("--episode-steps", type=int, default=None, help="maze episode length (default 1000)")
    gen.add_argument(
        "--level",
        default=None,
        help="hopper: medium, medium-replay, expert, medium-expert, speeds, a comma list, or all (default all)",
    )
    gen.add_argument(
        "--policy", default=None, help="hopper: behaviour policy dir to record (default assets/policies/hopper)"
    )
    gen.add_argument(
        "--policy-out", default=None, help="hopper: train a new ARS behaviour policy (seeded by --seed) into this dir"
    )
    gen.add_argument("--ars-iterations", type=int, default=None, help="hopper: ARS updates with --policy-out")
    gen.add_argument("--workers", type=int, default=None, help="hopper: rollout processes (default: CPU count)")
    gen.add_argument("--quiet", action="store_true", help="no progress bar")
    gen.set_defaults(func=_cmd_generate)

    tr = sub.add_parser("train", help="train a scene's planner and executor")
    tr.add_argument("--scene", default=DEFAULT_SCENE)
    tr.add_argument(
        "--dataset-id",
        default=None,
        help="Minari dataset id, or ids joined by commas for their union (default: the scene's)",
    )
    tr.add_argument("--out", required=True, help="checkpoint directory (resumes if it holds a run)")
    tr.add_argument("--horizon", type=int, default=None, help="plan steps (default: the scene's)")
    tr.add_argument("--stride", type=int, default=None, help="env steps per plan step (default: the scene's)")
    tr.add_argument("--dim", type=int, default=None, help="planner U-Net channels at its first level (default 16)")
    tr.add_argument("--dim-mults", type=int, nargs="+", default=None, help="planner U-Net level widths (default 1 2 4)")
    tr.add_argument("--activation", choices=("mish", "silu"), default=None, help="planner U-Net activation (mish)")
    tr.add_argument("--planner-only", action="store_true")
    tr.add_argument("--executor-only", action="store_true")
    tr.add_argument(
        "--baseline",
        action="store_true",
        help="train only the behaviour-cloning baseline (bc.*; --executor-steps sets its steps)",
    )
    tr.add_argument("--planner-steps", type=int, default=None, help="override the planner's training steps")
    tr.add_argument("--executor-steps", type=int, default=None, help="override the executor's training steps")
    tr.add_argument("--seed", type=int, default=None)
    tr.add_argument("--threads", type=int, default=None, help="torch threads")
    tr.add_argument("--quiet", action="store_true")
    tr.set_defaults(func=_cmd_train)

    sa = sub.add_parser("sample", help="sample the planner's plan distribution from a start")
    sa.add_argument("--scene", default=DEFAULT_SCENE)
    sa.add_argument("--start", type=float, nargs=2, metavar=("X", "Y"), required=True)
    sa.add_argument("--samples", type=int, default=64)
    sa.add_argument("--seed", type=int, default=0)
    sa.add_argument("--method", choices=("ddpm", "ddim"), default="ddpm")
    sa.add_argument(
        "--steps", type=int, default=None, help="reverse steps, evenly spaced (default 100, or all if fewer)"
    )
    sa.add_argument("--goal", default=None, help="goal spec, e.g. 'reach:x=5,y=5 ; avoid:circle,cx=4,cy=4,r=0.6'")
    sa.add_argument("--scale", type=float, default=0.1, help="guidance scale (default %(default)s)")
    sa.add_argument("--grad-norm", choices=("raw", "unit", "clip"), default="unit")
    sa.add_argument("--checkpoint", default=None, help="checkpoint dir (default: the shipped one)")
    sa.add_argument("--out", required=True, help="output .npz")
    sa.set_defaults(func=_cmd_sample)

    ev = sub.add_parser("evaluate", help="run the paper's maze or hopper scenarios as closed-loop episodes")
    ev.add_argument("--scene", default=DEFAULT_SCENE)
    ev.add_argument("--scenario", default="all", help="a scenario name or 'all'")
    ev.add_argument("--episodes", type=int, default=100)
    ev.add_argument("--start", type=float, nargs=2, metavar=("X", "Y"), default=None)
    ev.add_argument("--goal", default=None, help="a custom goal spec (runs one 'custom' scenario)")
    ev.add_argument("--obstacle", action="append", default=[], help="a solid obstacle spec (repeatable)")
    ev.add_argument(
        "--max-steps", type=int, default=None, help="env steps per episode (default: maze 400, hopper 1000)"
    )
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument(
        "--method",
        action="append",
        choices=("guided", "rank", "pd", "all"),
        default=None,
        help="guided (default), rank (unguided best-of-N), pd (PD controller); repeatable",
    )
    ev.add_argument("--samples", type=int, default=8, help="plans per episode per replan (default %(default)s)")
    ev.add_argument("--sample-method", choices=("ddpm", "ddim"), default="ddim")
    ev.add_argument("--steps", type=int, default=10, help="DDIM steps")
    ev.add_argument(
        "--scale", type=float, default=None, help="guidance scale for every scenario (default: each its own)"
    )
    ev.add_argument("--grad-norm", choices=("raw", "unit", "clip"), default="unit")
    ev.add_argument(
        "--replan-every",
        type=int,
        default=None,
        help="env steps between replans (default: maze 12; hopper: each scenario's own, 4 but for faster's 2)",
    )
    ev.add_argument(
        "--held-dims",
        default=None,
        help="hopper: state dims handed to the executor at the state's own value, a comma list or none "
        "(default: each scenario's own, none but for faster's vx)",
    )
    ev.add_argument(
        "--path-velocity",
        type=float,
        default=None,
        help="share of each waypoint's velocity implied by the plan's positions, 0..1 (0: the plan's own; "
        "default: AgentConfig's)",
    )
    ev.add_argument(
        "--warm-start",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="replan from the last plans shifted, re-noised to --warm-fraction of the schedule (default: each "
        "maze scenario's own, on but for move-faraway; off for the hopper)",
    )
    ev.add_argument(
        "--lookahead",
        type=int,
        default=None,
        help="plan steps past the one due that each waypoint is taken from (default: the maze scenario's own, 0 "
        "but for move-faraway's 1; the hopper's scene value)",
    )
    ev.add_argument(
        "--warm-fraction", type=float, default=None, help="share of the schedule a warm start re-noises to (0.5)"
    )
    ev.add_argument("--checkpoint", default=None)
    ev.add_argument("--json", default=None)
    ev.add_argument("--trajectories", default=None)
    ev.add_argument("--plot", default=None)
    ev.add_argument("--record", default=None, metavar="OUT.rrd", help="log every episode to a rerun recording")
    ev.set_defaults(func=_cmd_evaluate)

    rw = sub.add_parser("rewards", help="hopper reward table: DOG towards speed vs BC vs the dataset, per level")
    rw.add_argument("--levels", default="medium,medium-replay,medium-expert", help="comma-separated hopper levels")
    rw.add_argument("--episodes", type=int, default=10)
    rw.add_argument("--max-steps", type=int, default=None, help="env steps per episode (default 1000, D4RL's)")
    rw.add_argument("--seed", type=int, default=0)
    rw.add_argument("--samples", type=int, default=8)
    rw.add_argument("--sample-method", choices=("ddpm", "ddim"), default="ddim")
    rw.add_argument("--steps", type=int, default=10)
    rw.add_argument("--goal", default=None, help="DOG's goal (default: speed with a stay-tall guard, REWARD_GOAL)")
    rw.add_argument("--scale", type=float, default=None, help="guidance scale (default: REWARD_GOAL's scale)")
    rw.add_argument("--grad-norm", choices=("raw", "unit", "clip"), default="unit")
    rw.add_argument("--replan-every", type=int, default=None, help="env steps between replans (default 4)")
    rw.add_argument("--held-dims", default=None, help="as evaluate's (default none)")
    rw.add_argument("--path-velocity", type=float, default=None)
    rw.add_argument("--json", default=None)
    rw.set_defaults(func=_cmd_rewards)

    be = sub.add_parser("bench", help="replan latency and success: the paper-faithful sampler vs the fast ones")
    be.add_argument("--scene", default=DEFAULT_SCENE)
    be.add_argument("--checkpoint", default=None)
    be.add_argument("--episodes", type=int, default=100, help="closed-loop episodes per fast configuration")
    be.add_argument("--reference-episodes", type=int, default=20, help="episodes for the (slow) reference")
    be.add_argument("--replans", type=int, default=30, help="replans timed per configuration")
    be.add_argument("--threads", type=int, default=0, help="torch threads (default: torch's)")
    be.add_argument("--json", default=None)
    be.add_argument("--tiny", action="store_true", help="a seconds-long smoke run (the test suite's)")
    be.set_defaults(func=_cmd_bench)
    return parser


def _raise_interrupt(signum, frame):  # SIGTERM behaves like Ctrl-C: clean up, then exit
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "method", None) is None and args.command == "evaluate":
        args.method = ["guided"]
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        return args.func(args)
    except DogError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        after = {
            "generate": "no dataset was written",
            "train": "rerun the same command to resume from the last periodic checkpoint",
            "evaluate": "no results were written; a --record file holds the episodes run so far",
        }.get(args.command, "nothing was written")
        print(f"\ninterrupted: {args.command} stopped; {after}", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
