"""`python -m dog_core bench`: replan latency and closed-loop success of the paper-faithful sampler
against the fast ones, measured side by side in one process and one run.

- Latency: one closed-loop episode of the world's first bench scenario (the maze's to-destination)
  per configuration, replanning
  every `replan_every` env steps with `samples` plans of the model's horizon; each replan's wall
  time from request to distribution ready (the `sample_plans` call). Warm-started configurations
  are measured in the same loop, so their replans really start from the last plans.
- Success: `evaluate_scenario` on the world's bench scenarios that have a success test (the maze's
  to-destination and zero-shot) with the world's defaults (8 plans per episode, all episodes
  batched), per configuration.
- Memory: the peak resident set size while a configuration runs (sampled every 5 ms).
- Scaling: the fastest configuration's latency for N in {16, 64, 256} and H in {32, 64, 128}.
"""

from __future__ import annotations

import dataclasses
import json
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from dog_core.evaluation.evaluate import evaluate_scenario, scenario_agent_config
from dog_core.goals import parse_goal
from dog_core.planning.agent import Agent
from dog_core.planning.guided import SamplerSettings, sample_plans
from dog_core.planning.planner import DiffusionPlanner
from dog_core.worlds.base import World


@dataclass(frozen=True)
class BenchConfig:
    """One sampler configuration under test."""

    name: str
    settings: SamplerSettings
    warm_start: bool = False
    note: str = ""


def default_configs(samples: int) -> list[BenchConfig]:
    """The reference first, then the fast candidates."""
    s = SamplerSettings(samples=samples, grad_norm="unit")
    return [
        BenchConfig(
            "reference",
            replace(s, method="ddpm", steps=100, scale=0.01, through_model=True),
            note="paper-faithful: ancestral DDPM, 100 steps, gradient through the denoiser every step",
        ),
        BenchConfig("ddim10", replace(s, method="ddim", steps=10, scale=0.1), note="DDIM 10, gradient through model"),
        BenchConfig(
            "ddim5-x0", replace(s, method="ddim", steps=5, scale=0.1, through_model=False), note="DDIM 5, x0_hat grad"
        ),
        BenchConfig(
            "ddim3-x0", replace(s, method="ddim", steps=3, scale=0.15, through_model=False), note="DDIM 3, x0_hat grad"
        ),
        BenchConfig(
            "warm-ddim10",
            replace(s, method="ddim", steps=10, scale=0.1, warm_fraction=0.5),
            warm_start=True,
            note="warm start (evaluate's default): last plans shifted, re-noised to 50% of the schedule, "
            "5 DDIM steps through the model",
        ),
        BenchConfig(
            "warm-ddim10-s0.67",
            replace(s, method="ddim", steps=10, scale=0.0667, warm_fraction=0.5),
            warm_start=True,
            note="warm-ddim10 with guidance at 2/3 of each scenario's scale (zero-shot 0.2; the fast planner's "
            "best, docs/maze.md: 'The fast planner')",
        ),
        BenchConfig(
            "warm-ddim10-f0.2",
            replace(s, method="ddim", steps=10, scale=0.1, warm_fraction=0.2),
            warm_start=True,
            note="warm start re-noised to 20% of the schedule: 2 DDIM steps through the model",
        ),
        BenchConfig(
            "warm-ddim10-x0",
            replace(s, method="ddim", steps=10, scale=0.1, through_model=False, warm_fraction=0.3),
            warm_start=True,
            note="warm start: last plans shifted, re-noised to 30% of the schedule, 3 DDIM steps, x0_hat grad",
        ),
    ]


@dataclass
class BenchResult:
    name: str
    note: str
    latencies_ms: list[float]
    episodes: int = 0
    success: dict[str, float] = field(default_factory=dict)
    eval_seconds: dict[str, float] = field(default_factory=dict)
    peak_rss_mb: float = 0.0
    seconds: float = 0.0

    def summary(self, reference_p50: float | None) -> dict:
        lat = np.array(self.latencies_ms)
        p50 = float(np.percentile(lat, 50))
        return {
            "name": self.name,
            "note": self.note,
            "p50_ms": p50,
            "p95_ms": float(np.percentile(lat, 95)),
            "replans": len(lat),
            "speedup": (reference_p50 / p50) if reference_p50 else 1.0,
            "episodes": self.episodes,
            "success": self.success,
            "evaluate_seconds": self.eval_seconds,
            "peak_rss_mb": self.peak_rss_mb,
            "seconds": self.seconds,
        }


class PeakRss:
    """The highest resident set size seen while the block runs (Linux /proc)."""

    def __enter__(self) -> PeakRss:
        self.peak = _rss_mb()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True)
        self._thread.start()
        return self

    def _watch(self) -> None:
        while not self._stop.wait(0.005):
            self.peak = max(self.peak, _rss_mb())

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, _rss_mb())


def _rss_mb() -> float:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def replan_latencies(
    world: World,
    planner: DiffusionPlanner,
    executor,
    config: BenchConfig,
    replans: int,
    replan_every: int = 4,
    recorder=None,
    timing: dict | None = None,
) -> list[float]:
    """Per-replan wall times (ms) of a closed-loop episode of the world's first bench scenario, the first
    (cold) one dropped for warm configurations so that only warm replans count. `timing` receives the
    wall time per env step."""
    goal = parse_goal(world.scenarios()[world.bench_scenarios[0]].goal, planner.state_dims)
    agent_cfg = replace(
        world.agent_defaults(),
        replan_every=replan_every,
        max_steps=replan_every * (replans + 1),
        warm_start=config.warm_start,
    )
    agent = Agent(planner, executor, goal, config.settings, agent_cfg)
    t0 = time.perf_counter()
    rollout = agent.run(world.episodes(1, 0), seed=0, observer=recorder)
    if timing is not None:
        timing["ms_per_step"] = 1000 * (time.perf_counter() - t0) / agent_cfg.max_steps
    lat = [1000 * s for s in rollout.plan_seconds]
    return lat[1:] if config.warm_start and len(lat) > 1 else lat


def _bench_goal(world: World, planner: DiffusionPlanner):
    return parse_goal(world.scenarios()[world.bench_scenarios[0]].goal, planner.state_dims)


def full_chain_ms(world: World, planner: DiffusionPlanner, reference: BenchConfig, samples: int) -> dict:
    """One cold replan over every step of the training schedule (the literal full DDPM chain)."""
    settings = replace(reference.settings, samples=samples, steps=planner.diffusion.n_steps)
    plan = sample_plans(planner, _bench_goal(world, planner), world.start_state(None), settings, seed=0)
    return {"steps": planner.diffusion.n_steps, "ms": plan.seconds * 1000}


def recording_overhead(world: World, planner: DiffusionPlanner, executor, config: BenchConfig, replans: int) -> dict:
    """Replan latency and wall time per env step of the same rollout without and with a rerun recorder."""
    import tempfile

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label in ("off", "on"):
            rec = None
            if label == "on":
                rec = world.recorder(Path(tmp) / "bench.rrd", planner.checkpoint_id, "bench")
            timing: dict = {}
            lat = replan_latencies(world, planner, executor, config, replans, recorder=rec, timing=timing)
            if rec is not None:
                rec.close()
            out[label] = {"p50_ms": float(np.percentile(lat, 50)), "ms_per_env_step": timing["ms_per_step"]}
    return out


def scaling_table(world: World, planner: DiffusionPlanner, config: BenchConfig, repeats: int) -> list[dict]:
    """Cold-sample latency (ms, median of `repeats`) for N x H around the default 64 x 64."""
    goal, start = _bench_goal(world, planner), world.start_state(None)
    rows = []
    for n, h in [(16, 64), (64, 64), (256, 64), (64, 32), (64, 128)]:
        p = dataclasses.replace(planner, horizon=h)
        settings = replace(config.settings, samples=n)
        times = []
        for r in range(repeats):
            plan = sample_plans(p, goal, start, settings, seed=r)
            times.append(plan.seconds * 1000)
        rows.append({"samples": n, "horizon": h, "p50_ms": float(np.median(times))})
    return rows


def run_bench(
    world: World,
    planner: DiffusionPlanner,
    executor,
    episodes: int = 100,
    reference_episodes: int = 20,
    samples: int = 64,
    replans: int = 30,
    reference_replans: int = 8,
    scaling_repeats: int = 5,
    max_steps: int | None = None,
    full_chain: bool = True,
    configs: list[BenchConfig] | None = None,
    eval_samples: int | None = None,
    progress=print,
) -> dict:
    """Everything `python -m dog_core bench` prints, as one JSON-able dict.

    The reference costs ~10x per replan, so it runs `reference_episodes` / `reference_replans`
    (its success rate then has a wider error bar: both counts are in the report). Success is
    measured on the world's bench scenarios that have a success test, with the world's agent and
    its number of plans (`eval_samples` overrides it: the smoke run's).
    """
    configs = configs or default_configs(samples)
    scenarios = world.scenarios()
    dims = planner.state_dims
    measured = [n for n in world.bench_scenarios if parse_goal(scenarios[n].goal, dims).tested]
    base = world.agent_defaults()
    base = base if max_steps is None else replace(base, max_steps=max_steps)
    results = []
    for k, cfg in enumerate(configs):
        n_ep, n_replans = (reference_episodes, reference_replans) if k == 0 else (episodes, replans)
        with PeakRss() as mem:
            t0 = time.perf_counter()
            lat = replan_latencies(world, planner, executor, cfg, n_replans)
            res = BenchResult(cfg.name, cfg.note, lat, episodes=n_ep)
            for name in measured:
                sc = scenarios[name]
                settings = replace(sc.sampler(cfg.settings), samples=eval_samples or world.sampler_defaults().samples)
                agent_cfg = scenario_agent_config(sc, replace(base, warm_start=cfg.warm_start), dims, {"warm_start"})
                t1 = time.perf_counter()
                out = evaluate_scenario(world, planner, executor, sc, n_ep, settings, agent_cfg)
                res.success[name] = out.metrics["success_rate"]
                res.eval_seconds[name] = time.perf_counter() - t1
            res.seconds = time.perf_counter() - t0
        res.peak_rss_mb = mem.peak
        results.append(res)
        progress(
            f"{cfg.name:16s} p50 {np.percentile(lat, 50):7.1f} ms  p95 {np.percentile(lat, 95):7.1f} ms  "
            + "  ".join(f"{k} {100 * v:.0f}%" for k, v in res.success.items())
        )
    ref_p50 = float(np.percentile(results[0].latencies_ms, 50))
    full = full_chain_ms(world, planner, configs[0], samples) if full_chain else None
    summaries = [r.summary(ref_p50) for r in results]
    fastest = _fastest_keeping_quality(summaries)
    quickest = min(summaries, key=lambda s: s["p50_ms"])  # speed tables: the quickest, whatever its quality
    best = next(c for c in configs if c.name == quickest["name"])
    scaling = scaling_table(world, planner, best, scaling_repeats)
    recording = recording_overhead(world, planner, executor, best, replans)
    return {
        "scene": world.scene.name,
        "machine": _machine(),
        "device": _device_name(planner.device),
        "threads": torch.get_num_threads(),
        "samples": samples,
        "eval_samples": eval_samples or world.sampler_defaults().samples,
        "horizon": planner.horizon,
        "episodes": episodes,
        "configs": summaries,
        "fastest_keeping_quality": fastest["name"],
        "quickest": quickest["name"],
        "scaling": {"config": quickest["name"], "rows": scaling},
        "recording": {"config": quickest["name"], **recording},
        "full_chain": full,
    }


def _fastest_keeping_quality(summaries: list[dict], margin: float = 0.03) -> dict:
    """The lowest-p50 configuration whose success on each scenario is within `margin` of the reference."""
    ref = summaries[0]["success"]
    ok = [s for s in summaries if all(s["success"][k] >= ref[k] - margin for k in ref)]
    return min(ok, key=lambda s: s["p50_ms"])


def _machine() -> str:
    import os
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"{cpu}, {os.cpu_count()} cores, torch {torch.__version__}"


def _device_name(device: torch.device) -> str:
    """The device the networks ran on, with the GPU's name."""
    if device.type == "cuda":
        return f"{device} ({torch.cuda.get_device_name(device)})"
    return str(device)


def format_tables(report: dict) -> str:
    """The bench's markdown tables (docs/benchmarks.md)."""
    names = list(report["configs"][0]["success"])
    lines = [
        f"{report.get('scene', '?')}: {report['machine']}, {report['threads']} torch threads; {report['samples']} "
        f"plans x horizon {report['horizon']}; success in closed loop, "
        f"{report.get('eval_samples', 8)} plans per episode per replan",
        "",
        "| configuration | p50 ms | p95 ms | speedup | "
        + "".join(f"{n} | " for n in names)
        + "episodes | "
        + (f"evaluate 100 {names[0]} | " if names else "")
        + "peak RSS MB | what |",
        "|---|---|---|---|" + "---|" * len(names) + "---|" + ("---|" if names else "") + "---|---|",
    ]
    for s in report["configs"]:
        sc = s["success"]
        rates = "".join(f"{100 * sc[n]:.0f}% | " for n in names)
        per100 = f"~{s['evaluate_seconds'][names[0]] * 100 / s['episodes']:.0f} s | " if names else ""
        lines.append(
            f"| {s['name']} | {s['p50_ms']:.0f} | {s['p95_ms']:.0f} | {s['speedup']:.1f}x | {rates}"
            f"{s['episodes']} | {per100}{s['peak_rss_mb']:.0f} | {s['note']} |"
        )
    lines += ["", f"fastest within 3 points of the reference: **{report['fastest_keeping_quality']}**"]
    if report.get("full_chain"):
        fc = report["full_chain"]
        lines.append(
            f"(the literal full chain, all {fc['steps']} DDPM steps through the model, takes {fc['ms'] / 1000:.1f} s "
            "per replan: one replan timed)"
        )
    lines.append("")
    lines += [f"| N | H | p50 ms ({report['scaling']['config']}, cold) |", "|---|---|---|"]
    for r in report["scaling"]["rows"]:
        lines.append(f"| {r['samples']} | {r['horizon']} | {r['p50_ms']:.0f} |")
    rec = report["recording"]
    lines += [
        "",
        f"| recording ({rec['config']}, closed loop) | replan p50 ms | wall ms per env step |",
        "|---|---|---|",
        f"| off | {rec['off']['p50_ms']:.0f} | {rec['off']['ms_per_env_step']:.1f} |",
        f"| on | {rec['on']['p50_ms']:.0f} | {rec['on']['ms_per_env_step']:.1f} |",
    ]
    return "\n".join(lines)


def write_json(report: dict, path: str | Path) -> None:
    Path(path).write_text(json.dumps(report, indent=2))
