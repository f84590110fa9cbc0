"""What the commands share: the flags every world's closed loop takes, and how they become the
typed configs (`SamplerSettings`, `AgentConfig`) on top of the world's defaults.

A flag left out (None) means "the world's default" (`World.sampler_defaults`,
`World.agent_defaults`), so each default is written once: in the config's dataclass, or in the
world where it differs.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Annotated, Literal

import tyro

from dog_core.errors import DogError
from dog_core.worlds.registry import DEFAULT_SCENE, SCENES

SceneName = Annotated[str, tyro.conf.arg(help=f"scene name: {', '.join(SCENES)}")]


@dataclass
class SceneFlags:
    scene: SceneName = DEFAULT_SCENE


@dataclass
class DeviceFlags:
    device: str = "auto"
    """where the networks run: auto (CUDA when there, else the CPU), cpu, cuda, cuda:N or mps;
    MuJoCo always steps on the CPU"""

    def torch_device(self):
        """The checked torch device (a one-line DogError if it is not there)."""
        from dog_core.devices import resolve_device

        return resolve_device(self.device)


@dataclass
class LanguageFlags:
    """Where the language model that turns --text into a goal is (`dog_core.language`)."""

    text: str | None = None
    """the goal in words, turned into a checked goal spec by a language model (in place of --goal)"""
    base_url: str | None = None
    """the chat-completions endpoint, e.g. http://127.0.0.1:8080/v1 (default: $OPENAI_BASE_URL)"""
    model: str | None = None
    """the model name the endpoint serves (default: $OPENAI_MODEL)"""
    api_key_env: str = "OPENAI_API_KEY"
    """the environment variable holding the API key (none needed for most local servers)"""
    timeout: float = 60.0
    """seconds to wait for the endpoint (connecting, and each read of an answer)"""

    def goal_from_text(self, world, obstacles: tuple[str, ...] = (), start=None):
        """The checked `TextGoal` for --text (a one-line error if the model cannot give one); the
        model is told the obstacles (a bad one is refused before it is asked) and the start state
        (`start`: --start, None: the world's)."""
        from dog_core.language import ChatClient, EndpointConfig, goal_from_text

        if obstacles:
            world.check_goal("", tuple(obstacles))
        state = dict(zip(world.scene.state_dims, (float(v) for v in world.start_state(start))))
        client = ChatClient(EndpointConfig(self.base_url, self.model, self.api_key_env, self.timeout))
        try:
            return goal_from_text(self.text or "", world, client, obstacles, state)
        finally:
            client.close()

    def text_goal(self, world, goal: str | None, obstacles: tuple[str, ...] = (), start=None):
        """(the goal spec to run, the `TextGoal` or None): --goal as given, or --text turned into one."""
        if self.text is None:
            return goal, None
        if goal is not None:
            raise DogError("--text and --goal exclude each other: give the goal in words or as a spec")
        said = self.goal_from_text(world, obstacles, start)
        print(f"goal from text ({said.model}, {said.answers}): {said.spec}  # {said.explanation}")
        return said.spec, said


@dataclass
class SamplerFlags:
    """Sampler flags (`SamplerSettings`); None: the world's default."""

    samples: int | None = None
    """plans per episode per replan (default: the world's, 8; 12 on maze2d-large)"""
    sample_method: Literal["ddpm", "ddim"] | None = None
    """reverse process (default: the world's, ddim)"""
    steps: int | None = None
    """reverse steps, evenly spaced (default: the world's; maze 10, hopper 5)"""
    grad_norm: Literal["raw", "unit", "clip"] | None = None
    """guidance gradient normalisation (default: the world's)"""
    guide_schedule: Literal["flat", "sigma", "sigma2"] | None = None
    """how the guidance step follows the noise level (default: the world's)"""
    warm_fraction: float | None = None
    """share of the schedule a warm start re-noises to (default 0.5)"""
    guide_fraction: float | None = None
    """share of the reverse steps, the last ones, that are guided (default: 1, all)"""

    def sampler(self, base):
        """`base` (a `SamplerSettings`) with the flags given."""
        given = {
            "samples": self.samples,
            "method": self.sample_method,
            "steps": self.steps,
            "grad_norm": self.grad_norm,
            "guide_schedule": self.guide_schedule,
            "warm_fraction": self.warm_fraction,
            "guide_fraction": self.guide_fraction,
        }
        if self.warm_fraction is not None and not 0.0 < self.warm_fraction <= 1.0:
            raise DogError(f"--warm-fraction must be in (0, 1], got {self.warm_fraction}")
        if self.guide_fraction is not None and not 0.0 <= self.guide_fraction <= 1.0:
            raise DogError(f"--guide-fraction must be in [0, 1], got {self.guide_fraction}")
        return replace(base, **{k: v for k, v in given.items() if v is not None})


@dataclass
class AgentFlags:
    """Closed-loop flags (`AgentConfig`); None: the world's default (or a scenario's own, where one carries any)."""

    max_steps: int | None = None
    """env steps per episode (default: the world's; maze 400, hopper 1000)"""
    replan_every: int | None = None
    """env steps between replans (default: the world's; maze 12, hopper 2)"""
    held_dims: str | None = None
    """state dims handed to the executor at the state's own value, a comma list or none (default:
    the world's; the hopper holds vx)"""
    path_velocity: float | None = None
    """share of each waypoint's velocity implied by the plan's positions, 0..1 (default: the world's)"""
    warm_start: bool | None = None
    """replan from the last plans shifted and re-noised (--warm-start / --no-warm-start; default:
    the world's: on in the mazes, off for the hopper)"""
    lookahead: int | None = None
    """plan steps past the one due that each waypoint is taken from (default: the world's; maze 0,
    hopper 3)"""
    retry_unfollowable: bool | None = None
    """where none of an episode's plans can be followed (torn, or through walls or an excluded
    region), sample its plans once more from other noise (--retry-unfollowable /
    --no-retry-unfollowable; default: the world's)"""
    context: int | None = None
    """executed states, one plan step apart, each replan inpaints before the current one, so a
    plan continues the motion it is in (default: the world's; 0 but for the door)"""

    def agent(self, base, dims: tuple[str, ...]):
        """`base` (an `AgentConfig`) with the flags given, and the names of the fields they set."""
        given = {f.name: getattr(self, f.name) for f in fields(AgentFlags) if getattr(self, f.name) is not None}
        if "held_dims" in given:
            given["held_dims"] = held_dims(given["held_dims"], dims)
        return replace(base, **given), set(given)


def held_dims(text: str, dims: tuple[str, ...]) -> tuple[int, ...]:
    """`--held-dims`: a comma list of the scene's state dim names, or `none`."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    if names == ["none"]:
        return ()
    bad = [n for n in names if n not in dims]
    if bad or not names:
        raise DogError(f"--held-dims: unknown dim {', '.join(bad) or text!r}; dims: {', '.join(dims)} or none")
    return tuple(dims.index(n) for n in names)


def checkpoint_dir(checkpoint: str | None, scene) -> tuple[Path, str]:
    """The checkpoint dir (--checkpoint or the scene's shipped one) and the command that makes it."""
    from dog_core.planning.planner import TRAIN_HINT

    directory = Path(checkpoint) if checkpoint else scene.checkpoint_dir
    return directory, TRAIN_HINT.format(scene=scene.name, dataset=scene.default_dataset_id, out=directory)


def load_models(checkpoint: str | None, scene, device=None):
    """(directory, planner, executor) from --checkpoint or the scene's shipped model, on `device`
    (a torch device; None: the CPU)."""
    from dog_core.models.executor import load_executor
    from dog_core.planning.planner import DiffusionPlanner

    directory, hint = checkpoint_dir(checkpoint, scene)
    planner = DiffusionPlanner.load(directory, hint=hint, device=device)
    executor = load_executor(directory, hint=hint, device=device)
    scene.check_model(directory, planner, executor)
    return directory, planner, executor


OUTPUT_SUFFIXES = {"json": (".json",), "npz": (".npz",)}
"""What each kind of output file must be called; figures take any format matplotlib writes."""


def check_outputs(**paths: tuple[str | None, str]) -> None:
    """Refuse, before any work is done, an output `--flag` whose folder does not exist or is not
    writable, or whose name is not of its kind (`kind`: json, npz or figure): results computed
    for minutes must not be lost at the end for want of a folder. `paths`: flag -> (path, kind)."""
    import os

    for flag, (path, kind) in paths.items():
        if not path:
            continue
        name = f"--{flag.replace('_', '-')} {path}"
        target = Path(path)
        if target.exists() and not target.is_file():  # /dev/stdout, a pipe: written as given
            continue
        if kind == "figure":
            from matplotlib.backend_bases import FigureCanvasBase

            if target.suffix.lower().lstrip(".") not in FigureCanvasBase.get_supported_filetypes():
                raise DogError(f"{name}: a figure must be an image file matplotlib writes (.png, .pdf, .svg, ...)")
        elif target.suffix not in OUTPUT_SUFFIXES[kind]:  # exact: np.savez adds .npz to x.NPZ
            raise DogError(f"{name}: the file must end in {' or '.join(OUTPUT_SUFFIXES[kind])}")
        if target.exists():
            if not os.access(target, os.W_OK):
                raise DogError(f"{name}: the file is not writable")
            continue
        folder = target.parent
        if not folder.is_dir():
            raise DogError(f"{name}: folder {folder} does not exist")
        if not os.access(folder, os.W_OK):
            raise DogError(f"{name}: folder {folder} is not writable")


def write_json(path: str | None, report: dict) -> None:
    if not path:
        return
    try:
        with open(path, "w") as f:
            json.dump(report, f, indent=2)
    except OSError as e:
        raise DogError(f"cannot write {path}: {e.strerror}") from None
