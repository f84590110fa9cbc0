"""HalfCheetah and Walker2d: named dims that are the env's, the direct MuJoCo step the data generator
runs giving the env's own floats, the shipped behaviour policies running as their files say, and
their D4RL-style datasets (medium-replay replayed from the ARS seed) written and read back."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from dog_core.cli import main
from dog_core.data.loader import load_offline_dataset
from dog_core.worlds.locomotion.behaviour import load_behaviour
from dog_core.worlds.locomotion.bodies import BODIES
from dog_core.worlds.locomotion.datasets import write_episodes
from dog_core.worlds.locomotion.rollouts import EpisodeRunner
from dog_core.worlds.registry import get_world

BODY_NAMES = tuple(BODIES)


@pytest.mark.parametrize("name", BODY_NAMES)
def test_named_dims_are_the_envs_observation(name):
    """z is qpos[1] (the root's height), pitch qpos[2], vx qvel[0], each joint its own angle."""
    body = BODIES[name]
    env = gym.make(body.env_id)
    obs, _ = env.reset(seed=3)
    obs, *_ = env.step(env.action_space.sample())
    u = env.unwrapped
    assert len(body.state_dims) == len(obs) and len(body.action_dims) == env.action_space.shape[0]
    assert obs[body.z] == u.data.qpos[1] and obs[body.state_dims.index("pitch")] == u.data.qpos[2]
    assert obs[body.vx] == np.clip(u.data.qvel[0], -10, 10)
    import mujoco

    for joint in body.action_dims:
        jid = mujoco.mj_name2id(u.model, mujoco.mjtObj.mjOBJ_JOINT, joint)
        if jid < 0:  # Walker2d names its joints <dim>_joint
            jid = mujoco.mj_name2id(u.model, mujoco.mjtObj.mjOBJ_JOINT, f"{joint}_joint")
        assert jid >= 0, joint
        assert obs[body.state_dims.index(joint)] == u.data.qpos[u.model.jnt_qposadr[jid]]
    assert get_world(name).scene.state_dims == body.state_dims


@pytest.mark.parametrize("name", BODY_NAMES)
def test_direct_step_gives_the_envs_floats(name):
    """The data generator steps MuJoCo directly; observations, rewards and terminations must equal
    the env's `step` bit for bit (a fall included, for the walker)."""
    env_id = BODIES[name].env_id
    direct, through_gym = EpisodeRunner(env_id, 300), EpisodeRunner(env_id, 300, direct=False)
    assert direct.direct and not through_gym.direct
    rng = np.random.default_rng(1)
    w, b = rng.normal(0, 0.2, (direct.act_dim, direct.obs_dim)), rng.normal(0, 0.2, direct.act_dim)
    for seed in (0, 1):
        a, g = direct.run(w, b, seed, action_noise=0.3), through_gym.run(w, b, seed, action_noise=0.3)
        for field in ("observations", "actions", "rewards", "terminations", "truncations"):
            assert np.array_equal(getattr(a, field), getattr(g, field)), field


@pytest.mark.parametrize("name", BODY_NAMES)
def test_shipped_behaviour_policies_run_as_their_files_say(name):
    """The expert beats the medium policy by 4 standard errors of their evaluations, and one
    expert episode from a new reset seed scores within the recorded spread of its evaluation."""
    world = get_world(name)
    behaviour = load_behaviour(world.policy_dir(), scene=name)
    expert, medium = behaviour.expert_meta["evaluation"], behaviour.medium_meta["evaluation"]
    error = np.hypot(
        expert["return_std"] / np.sqrt(expert["episodes"]), medium["return_std"] / np.sqrt(medium["episodes"])
    )
    assert expert["return_mean"] > medium["return_mean"] + 4 * error, (expert, medium)
    episode = EpisodeRunner(BODIES[name].env_id, 1000).run_policy(behaviour.expert.act, seed=12345)
    low = expert["return_mean"] - 4 * expert["return_std"] - 0.1 * abs(expert["return_mean"])
    assert episode.ret > low, (episode.ret, expert)


def test_walker_levels_written_with_medium_replay_replayed(minari_root, tmp_path, capsys):
    """A tiny ARS run's policies, recorded by `generate --scene walker2d --policy DIR`: all four
    levels, medium-replay the training run replayed from its seed up to the saved medium weights
    (no warning), the datasets carrying D4RL's Walker2d reference returns."""
    from dog_core.worlds.locomotion.ars import ARSConfig
    from dog_core.worlds.locomotion.behaviour import train_behaviour

    policy = tmp_path / "policy"
    tiny = ARSConfig(
        env_id="Walker2d-v5", iterations=12, directions=4, top_directions=2, max_episode_steps=60, eval_every=4
    )
    behaviour = train_behaviour(tiny, policy, eval_episodes=2, progress=False)
    argv = ["generate", "--scene", "walker2d", "--policy", str(policy), "--steps", "400", "--workers", "1"]
    assert main([*argv, "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "wrote dataset dog/walker2d-medium-replay-v0" in out and "warning" not in out, out
    replay = load_offline_dataset("dog/walker2d-medium-replay-v0")
    assert replay.num_episodes == 2 * tiny.directions * behaviour.medium_iteration  # every perturbed rollout
    medium, expert = load_offline_dataset("dog/walker2d-medium-v0"), load_offline_dataset("dog/walker2d-expert-v0")
    union = load_offline_dataset("dog/walker2d-medium-expert-v0")
    assert medium.num_steps == expert.num_steps == 400 and union.num_steps == 800
    assert medium.state_dim == 17
    import minari

    meta = minari.load_dataset("dog/walker2d-medium-expert-v0").storage.metadata
    assert (meta["ref_min_score"], meta["ref_max_score"]) == (1.629008, 4592.3)


def test_sac_actor_runs_in_numpy_as_stable_baselines_predicts(tmp_path):
    """The exported actor gives SB3's deterministic action, survives its files, and a corrupt file
    is a one-line DogError."""
    import gymnasium as gym
    from stable_baselines3 import SAC

    from dog_core.errors import DogError
    from dog_core.worlds.locomotion.sac import MLPPolicy, _actor_policy

    env = gym.make("Walker2d-v5")
    model = SAC("MlpPolicy", env, seed=3, device="cpu")
    policy = _actor_policy(model)
    obs = np.stack([env.reset(seed=s)[0] for s in range(4)])
    expected = model.predict(obs, deterministic=True)[0]
    assert np.abs(policy.act(obs) - expected).max() < 1e-5
    policy.save(tmp_path / "expert", {"role": "expert"})
    again, meta = MLPPolicy.load(tmp_path / "expert")
    assert meta["role"] == "expert" and np.array_equal(again.act(obs), policy.act(obs))
    (tmp_path / "expert.safetensors").write_bytes(b"not a tensor file")
    with pytest.raises(DogError, match="could not be read"):
        MLPPolicy.load(tmp_path / "expert")


def test_walker_sac_levels_and_medium_replay_rerun(minari_root, tmp_path, capsys):
    """`generate --scene walker2d --policy-out DIR` trains SAC (a tiny run here) and writes the
    levels, medium-replay the replay buffer up to the medium snapshot; recording medium-replay again
    from the policy files re-runs SAC from its seed to the same weights and the same transitions."""
    policy = tmp_path / "policy"
    argv = ["generate", "--scene", "walker2d", "--policy-out", str(policy), "--sac-steps", "600", "--steps", "300"]
    assert main([*argv, "--level", "medium,medium-replay,expert", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "trained SAC on Walker2d-v5" in out and "warning" not in out, out
    behaviour = load_behaviour(policy, scene="walker2d")
    assert behaviour.is_sac and behaviour.medium_iteration <= behaviour.expert_meta["iteration"]
    replay = load_offline_dataset("dog/walker2d-medium-replay-v0")
    assert replay.num_steps == behaviour.medium_iteration  # every transition SAC saw until medium
    assert load_offline_dataset("dog/walker2d-expert-v0").num_steps == 300
    again = ["generate", "--scene", "walker2d", "--policy", str(policy), "--level", "medium-replay"]
    assert main([*again, "--dataset-id", "dog/walker2d-again-v0", "--quiet"]) == 0
    assert "warning" not in capsys.readouterr().out
    a, b = load_offline_dataset("dog/walker2d-medium-replay-v0"), load_offline_dataset("dog/walker2d-again-v0")
    assert a.num_steps == b.num_steps and np.array_equal(np.concatenate(a.actions), np.concatenate(b.actions))


def test_sac_stopped_by_ctrl_c_keeps_its_evaluated_snapshots():
    """A long SAC run stopped with Ctrl-C keeps every snapshot evaluated so far, says how far it
    trained, and cuts the replay buffer there."""
    from dog_core.worlds.locomotion.sac import SACConfig, train_sac

    config = SACConfig(total_steps=800, learning_starts=400, eval_every=200, eval_episodes=1, max_episode_steps=50)
    seen = []

    def stop_at_second(entry: dict) -> None:
        seen.append(entry["env_steps"])
        if len(seen) == 2:
            raise KeyboardInterrupt

    result = train_sac(config, [0], progress=False, on_eval=stop_at_second)
    assert [s.step for s in result.snapshots] == [200, 400] and result.env_steps == 400
    assert sum(e.steps for e in result.replay) == 400


def test_official_style_ids_load(minari_root):
    """Local copies of Minari's `mujoco/halfcheetah/*` and `mujoco/walker2d/*` read through the loader."""
    for name, official in (("halfcheetah", "mujoco/halfcheetah/medium-v0"), ("walker2d", "mujoco/walker2d/expert-v0")):
        body = BODIES[name]
        runner = EpisodeRunner(body.env_id, 20)
        episodes = [runner.run(np.zeros((6, 17)), np.zeros(6), seed=s) for s in (0, 1)]
        write_episodes(official, episodes, description="stand-in", algorithm_name="test", body=body.data)
        data = load_offline_dataset(official)
        assert data.num_episodes == 2 and data.state_dim == 17


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["generate", "--scene", "halfcheetah", "--level", "gaits"], "unknown halfcheetah level"),
        (["generate", "--scene", "walker2d", "--tall-iterations", "3"], "--tall-iterations"),
        (["generate", "--scene", "walker2d", "--policy-out", "x", "--ars-iterations", "3"], "--sac-steps"),
        (["generate", "--scene", "hopper", "--learner", "sac"], "--learner"),
        (["evaluate", "--scene", "walker2d", "--obstacle", "circle,x=1,y=1,r=0.5"], "--obstacle"),
    ],
)
def test_bad_input_is_one_line(argv, needle, capsys, minari_root):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and needle in err, err
