"""The Adroit door world: its physics as the env's, its poses, rewards, goals, data and refusals."""

from __future__ import annotations

import numpy as np
import pytest

from dog_core.cli import main, parse
from dog_core.errors import DogError
from dog_core.planning.agent import Rollout
from dog_core.worlds.door.env import GAP, HINGE, STATE_DIMS, door_reward, make_door_env
from dog_core.worlds.door.episodes import DoorEpisodes
from dog_core.worlds.door.metrics import door_metrics
from dog_core.worlds.door.pose import DoorPoser
from dog_core.worlds.registry import get_world


def test_stepping_the_physics_directly_gives_the_envs_observations():
    env, twin = make_door_env(), make_door_env()
    batch = DoorEpisodes(twin, [7])
    obs, _ = env.reset(seed=7)
    np.testing.assert_array_equal(batch.obs[0], obs)
    rng = np.random.default_rng(0)
    for _ in range(25):
        a = rng.uniform(-1.2, 1.2, 28)  # out-of-range actions are clipped as the env clips them
        obs, *_ = env.step(a)
        batch.step(0, a)
        np.testing.assert_array_equal(batch.obs[0], obs)
    assert len(STATE_DIMS) == len(obs) == 39 and len(set(STATE_DIMS)) == 39


def test_each_episode_keeps_its_own_door():
    env = make_door_env()
    both = DoorEpisodes(env, [1, 2])
    alone = DoorEpisodes(make_door_env(), [2])
    assert not np.allclose(both.door_pos[0], both.door_pos[1])
    rng = np.random.default_rng(1)
    for _ in range(10):
        a, b = rng.uniform(-1, 1, 28), rng.uniform(-1, 1, 28)
        both.step(0, a)
        both.step(1, b)
        alone.step(0, b)
    np.testing.assert_array_equal(both.obs[1], alone.obs[0])


def test_a_pose_from_the_observation_puts_every_body_where_the_physics_has_it():
    env = make_door_env()
    batch = DoorEpisodes(env, [3])
    rng = np.random.default_rng(2)
    for _ in range(20):
        batch.step(0, rng.uniform(-1, 1, 28))
    poser = DoorPoser(env.unwrapped)
    qpos, door = poser.qpos(batch.obs[0])
    np.testing.assert_allclose(door, batch.door_pos[0], atol=1e-4)
    np.testing.assert_allclose(qpos[1:], batch.datas[0].qpos[1:], atol=1e-9)  # in the observation
    assert abs(qpos[0] - batch.datas[0].qpos[0]) < 0.01  # the slide, solved from the palm
    xpos, _ = poser.body_poses(batch.obs[0])
    import mujoco

    batch.place(0)
    mujoco.mj_kinematics(batch.model, batch.datas[0])
    assert np.abs(xpos - batch.datas[0].xpos).max() < 0.02


def test_the_reward_is_d4rls_not_the_envs_flipped_one():
    obs = np.zeros(39)
    obs[GAP : GAP + 3] = (0.3, 0.4, 0.0)  # palm 0.5 m from the handle
    far = door_reward(obs, np.zeros(30))
    obs[GAP : GAP + 3] = 0.0
    near = door_reward(obs, np.zeros(30))
    assert near - far == pytest.approx(0.05)  # closer is better, as in D4RL (the env rewards moving away)
    obs[HINGE] = 1.4
    assert door_reward(obs, np.zeros(30)) == pytest.approx(-0.1 * 0.17**2 + 20.0)


def _rollout(hinge: np.ndarray) -> Rollout:
    e, t = hinge.shape
    states = np.zeros((e, t, 39))
    states[..., HINGE] = hinge
    return Rollout(
        states=states,
        actions=np.zeros((e, t - 1, 28)),
        done_step=np.full(e, t - 1),
        obstacle_contact=np.zeros(e, bool),
        rewards=np.zeros((e, t - 1)),
        terminated=np.zeros(e, bool),
    )


def test_door_measures_opened_kept_closed_and_held():
    t = np.linspace(0, 1, 201)
    hinge = np.stack([1.5 * t, 0.05 * t, np.minimum(t * 2, 0.8), np.minimum(t * 2, 0.8) + 0.15 * (t > 0.95)])
    m = door_metrics("partial:hinge=0.8,tol=0.1", _rollout(hinge))
    assert m["per_episode"]["opened"] == [True, False, False, False]
    assert m["per_episode"]["kept_closed"] == [False, True, False, False]
    assert m["per_episode"]["held"] == [False, False, True, False]  # the last left 0.8 in its last steps
    assert m["asked_angle"] == 0.8 and m["held_rate"] == 0.25
    assert "held_rate" not in door_metrics("below:hinge=0.05", _rollout(hinge))


def test_goals_the_door_cannot_meet_are_refused():
    world = get_world("door")
    world.check_goal("partial:hinge=0.8,tol=0.1", ())
    for never in ("partial:hinge=2", "reach:hinge=-0.2", "above:hinge=1.7", "below:hinge=-0.1 ; maximize:latch"):
        with pytest.raises(DogError, match="hinge turns from 0 to 1.57"):
            world.check_goal(never, ())
    with pytest.raises(DogError, match="names state dim 'knob'"):
        world.check_goal("partial:knob=1", ())
    with pytest.raises(DogError, match="--obstacle is not for door"):
        world.check_goal("", ("circle,cx=0,cy=0,r=0.1",))


@pytest.mark.parametrize(
    "argv, says",
    [
        (["evaluate", "--scene", "door", "--goal", "partial:hinge=1.8", "--episodes", "1"], "hinge turns from 0"),
        (["evaluate", "--scene", "door", "--goal", "maximize:knob", "--episodes", "1"], "names state dim 'knob'"),
        (["evaluate", "--scene", "door", "--start", "1", "2", "--episodes", "1"], "--start is not for door"),
        (
            ["generate", "--scene", "door", "--level", "medium"],
            "--level medium: the door's levels are planner, executor",
        ),
        (
            ["generate", "--scene", "door", "--level", "all", "--dataset-id", "x/door-v0"],
            "--dataset-id names one dataset",
        ),
    ],
)
def test_bad_door_input_is_one_line_exit_2(argv, says, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert says in err and "\n" not in err, err


def test_another_scenes_checkpoint_is_refused_in_one_line(capsys, tmp_path):
    from dog_core.worlds.base import ASSETS

    hopper, door = str(ASSETS / "checkpoints" / "hopper"), str(ASSETS / "checkpoints" / "door")
    assert main(["evaluate", "--scene", "door", "--checkpoint", hopper, "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "plans 11-dim states" in err and "not the 39 of scene 'door'" in err and "\n" not in err, err
    assert main(["sample", "--scene", "hopper", "--checkpoint", door, "--out", str(tmp_path / "x.npz")]) == 2
    assert "not the 11 of scene 'hopper'" in capsys.readouterr().err


def test_a_missing_door_dataset_names_the_command_that_makes_it(minari_root, capsys, tmp_path):
    assert main(["train", "--scene", "door", "--out", str(tmp_path / "m"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "python -m dog_core generate --scene door --level planner" in err and "\n" not in err.strip()
    assert main(["train", "--scene", "door", "--executor-only", "--out", str(tmp_path / "m"), "--quiet"]) == 2
    assert "python -m dog_core generate --scene door --level executor" in capsys.readouterr().err


def test_the_door_executor_trains_on_its_own_noisier_data_unless_told_otherwise():
    from dog_core.commands.train import executor_dataset_id
    from dog_core.worlds.door.datasets import LEVELS

    def resolved(*flags):
        args = parse(["train", "--scene", "door", "--out", "x", *flags])
        return executor_dataset_id(
            args, get_world("door").scene, args.dataset_id or get_world("door").scene.default_dataset_id
        )

    assert LEVELS["executor"][1] > LEVELS["planner"][1]
    assert resolved() == LEVELS["executor"][0] != get_world("door").scene.default_dataset_id
    assert resolved("--dataset-id", "D4RL/door/human-v2") == "D4RL/door/human-v2"  # other data: both nets on it
    assert resolved("--executor-dataset-id", "a/b-v0") == "a/b-v0"
    maze = parse(["train", "--out", "x"])
    assert executor_dataset_id(maze, get_world("maze2d-open").scene, "dog/maze2d-open-v0") == "dog/maze2d-open-v0"


def test_official_layout_door_datasets_load(minari_root):
    """A local dataset in the layout of Minari's `D4RL/door/*` (flat 39-dim observations of
    AdroitHandDoor-v1, 28 actions) reads through the same loader."""
    import minari
    from minari.data_collector import EpisodeBuffer

    env = make_door_env()
    obs = [env.reset(seed=0)[0]]
    acts = []
    for _ in range(5):
        a = env.action_space.sample()
        acts.append(a)
        obs.append(env.step(a)[0])
    buf = EpisodeBuffer(
        id=0,
        observations=np.array(obs),
        actions=np.array(acts),
        rewards=np.zeros(5),
        terminations=np.zeros(5, bool),
        truncations=np.r_[np.zeros(4, bool), True],
    )
    minari.create_dataset_from_buffers("D4RL/door/tiny-v2", [buf], env=env, algorithm_name="test")
    from dog_core.data.loader import load_offline_dataset

    data = load_offline_dataset("D4RL/door/tiny-v2")
    assert data.num_episodes == 1 and data.state_dim == 39 and data.actions[0].shape == (5, 28)


def _scripted(plan: str, seeds: range) -> np.ndarray:
    """Hinge angle [E, 200] of the scripted controller's episodes from reset seeds `seeds`."""
    from dog_core.worlds.door.expert import DoorExpert

    env = make_door_env()
    out = []
    for s in seeds:
        obs, _ = env.reset(seed=s)
        expert = DoorExpert(env.unwrapped)
        expert.reset(obs, np.random.default_rng(s), plan)
        hinge = []
        for _ in range(200):
            obs = env.step(expert.act(obs))[0]
            hinge.append(obs[HINGE])
        out.append(hinge)
    return np.array(out)


def test_the_scripted_controller_opens_holds_and_closes_the_door():
    """The behaviour policy the data comes from does what each plan says, within the env's 200 steps
    (measured over 30 seeds: open 97%, open to 0.8 held 90%, open then close 100%)."""
    seeds = range(9000, 9010)
    assert (_scripted("open", seeds)[:, -1] >= 1.35).sum() >= 8
    held = np.abs(_scripted("open_to:0.8", seeds)[:, -20:] - 0.8) <= 0.1
    assert held.all(axis=1).sum() >= 7
    closed = _scripted("open_then_close:0.5", seeds)
    assert (closed.max(axis=1) >= 0.4).sum() >= 8 and (closed[:, -1] <= 0.1).sum() >= 8
    assert (_scripted("idle", range(2)).max(axis=1) <= 0.05).all()  # left alone, it stays shut


def test_generate_writes_scripted_episodes_with_d4rls_reward(minari_root):
    from dog_core.data.loader import load_offline_dataset
    from dog_core.worlds.door.datasets import DoorGenerateConfig, generate

    line = generate(DoorGenerateConfig(steps=600, seed=4, workers=1, dataset_id="test/door-v0"), progress=False)
    assert "3 episodes, 600 steps" in line
    data = load_offline_dataset("test/door-v0")
    assert data.num_episodes == 3 and data.state_dim == 39 and data.actions[0].shape == (200, 28)
    assert np.abs(np.concatenate(data.actions)).max() <= 1.0 and np.isfinite(data.returns).all()
    again = generate(DoorGenerateConfig(steps=600, seed=4, workers=1, dataset_id="test/door-again-v0"), progress=False)
    assert again.split(";")[0].replace("door-again", "door") == line.split(";")[0]  # the seed names the data
    np.testing.assert_array_equal(load_offline_dataset("test/door-again-v0").observations[2], data.observations[2])
