"""The hopper scene's data: ARS trains, its policies round-trip, and `generate --scene hopper` writes
Minari datasets the project's loader reads. One tiny training run (20 updates) is shared."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest

from dog_core.cli import main
from dog_core.data.loader import load_offline_dataset
from dog_core.errors import DogError
from dog_core.worlds.locomotion.ars import ARSConfig, LinearPolicy, train
from dog_core.worlds.locomotion.behaviour import load_behaviour
from dog_core.worlds.locomotion.datasets import (
    DEFAULT_POLICY_DIR,
    GAIT_SEGMENT,
    LEVELS,
    SPEEDS_MAX_BIAS,
    gait_share,
    parse_levels,
    speed_bias,
    write_episodes,
)
from dog_core.worlds.locomotion.env import VX
from dog_core.worlds.locomotion.rollouts import EpisodeRunner
from dog_core.worlds.registry import get_scene

TINY_ITERATIONS = 20
TINY_STEPS = 1500


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """Train a 20-update ARS policy and write every level into a private Minari root."""
    base = tmp_path_factory.mktemp("hopper")
    policy_dir = base / "policy"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MINARI_DATASETS_PATH", str(base / "minari"))
        argv = ["generate", "--scene", "hopper", "--policy-out", str(policy_dir), "--seed", "0"]
        argv += ["--ars-iterations", str(TINY_ITERATIONS), "--tall-iterations", "2"]
        argv += ["--steps", str(TINY_STEPS), "--workers", "1", "--quiet"]
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            rc = main(argv)
        assert rc == 0
        yield {"policy_dir": policy_dir, "stdout": out.getvalue(), "root": base / "minari"}


def test_scene_names_its_dims():
    scene = get_scene("hopper")
    assert scene.state_dim == 11 and scene.family == "locomotion"
    assert scene.dim_index("z") == 0 and scene.dim_index("vx") == 5
    assert len(scene.action_dims) == 3


def test_direct_hopper_step_matches_gymnasium():
    """The fast MuJoCo path gives gymnasium's Hopper-v5 observations, rewards and terminations exactly."""
    fast, gym_path = EpisodeRunner("Hopper-v5", 1000), EpisodeRunner("Hopper-v5", 1000, direct=False)
    assert fast.direct and not gym_path.direct
    w, b = np.zeros((3, 11)), np.zeros(3)
    a, c = fast.run(w, b, seed=3, action_noise=0.05), gym_path.run(w, b, seed=3, action_noise=0.05)
    assert a.steps == c.steps > 50
    for name in ("observations", "actions", "rewards", "terminations", "truncations"):
        assert np.array_equal(getattr(a, name), getattr(c, name)), name


def test_ars_improves_over_the_zero_policy(tiny):
    """20 updates lift the evaluated return well above the untrained policy's (~130); with the
    update's sign flipped the same run falls to ~10, far below the margin."""
    snaps = json.loads((tiny["policy_dir"] / "training.json").read_text())["snapshots"]
    first, last = snaps[0], snaps[-1]
    assert first["iteration"] == 0 and last["iteration"] == TINY_ITERATIONS
    assert last["eval_mean"] >= first["eval_mean"] + 60


def test_ars_result_does_not_depend_on_workers():
    cfg = dict(iterations=2, directions=4, top_directions=2, eval_every=2, eval_episodes=1, seed=5)
    one = train(ARSConfig(**cfg, workers=1), progress=False)
    two = train(ARSConfig(**cfg, workers=2), progress=False)
    assert np.array_equal(one.policy.weights, two.policy.weights)
    assert np.array_equal(one.policy.obs_std, two.policy.obs_std)


def test_speed_bias_ramps_from_zero_within_its_range():
    bias = speed_bias(3, 1000)
    assert bias[0] == 0.0 and bias.min() >= 0.0 and bias.max() <= SPEEDS_MAX_BIAS
    assert np.abs(np.diff(bias)).max() <= SPEEDS_MAX_BIAS / 200 + 1e-12  # ramps, no jumps
    assert bias.std() > 0.1 and not np.array_equal(bias, speed_bias(4, 1000))


def test_a_raised_speed_reading_slows_the_shipped_expert_and_it_stays_up():
    """The `speeds` level's premise: the expert told it runs faster than it does runs slower, and
    does not fall (measured: bias 0.5 -> 1.23 m/s against 2.24)."""
    policy, _ = LinearPolicy.load(DEFAULT_POLICY_DIR / "expert")
    w, b = policy.affine()
    runner = EpisodeRunner("Hopper-v5", 400)
    plain = runner.run(w, b, seed=1)
    biased = runner.run(w, b, seed=1, offsets=np.outer(np.full(400, 0.5), w[:, VX]))
    assert plain.steps == biased.steps == 400
    vx_plain, vx_biased = plain.observations[100:, VX].mean(), biased.observations[100:, VX].mean()
    assert vx_biased < 0.75 * vx_plain, (vx_plain, vx_biased)


def test_a_share_of_zero_or_one_runs_exactly_one_policy_and_switches_mid_episode():
    policy, _ = LinearPolicy.load(DEFAULT_POLICY_DIR / "expert")
    tall, _ = LinearPolicy.load(DEFAULT_POLICY_DIR / "tall")
    (w, b), (w2, b2) = policy.affine(), tall.affine()
    runner = EpisodeRunner("Hopper-v5", 300)
    plain, plain_tall = runner.run(w, b, seed=2), runner.run(w2, b2, seed=2)
    zeros, ones = np.zeros(300), np.ones(300)
    assert np.array_equal(runner.run(w, b, seed=2, other=(w2, b2, zeros)).observations, plain.observations)
    assert np.array_equal(runner.run(w, b, seed=2, other=(w2, b2, ones)).observations, plain_tall.observations)
    switch = np.r_[np.zeros(150), np.ones(150)]
    mixed = runner.run(w, b, seed=2, other=(w2, b2, switch))
    assert np.array_equal(mixed.observations[:151], plain.observations[:151])
    assert not np.array_equal(mixed.observations[152:], plain.observations[152:])
    with pytest.raises(DogError, match="policy share must be shaped"):
        runner.run(w, b, seed=2, other=(w2, b2, np.ones(10)))


def test_gait_share_switches_whole_segments_evenly():
    share = gait_share(5, 1000)
    assert set(np.unique(share)) <= {0.0, 1.0} and share.shape == (1000,)
    assert (np.diff(share) != 0).sum() <= 1000 // GAIT_SEGMENT
    assert np.all(np.diff(share)[np.arange(999) % GAIT_SEGMENT != GAIT_SEGMENT - 1] == 0)
    shares = np.array([gait_share(s, 1000).mean() for s in range(200)])
    assert 0.4 < shares.mean() < 0.6


def test_the_shipped_tall_gait_runs_taller_than_the_expert_at_the_same_speed():
    """The `gaits` level's premise: told the same raised speed, the tall fine-tuning keeps the
    expert's speed and runs with a taller torso, and both stand (the expert alone ties height to
    speed, docs/hopper.md)."""
    expert, _ = LinearPolicy.load(DEFAULT_POLICY_DIR / "expert")
    tall, meta = LinearPolicy.load(DEFAULT_POLICY_DIR / "tall")
    assert meta["role"] == "tall" and np.array_equal(tall.obs_mean, expert.obs_mean)
    runner = EpisodeRunner("Hopper-v5", 600)
    gaits = {}
    for name, p in (("expert", expert), ("tall", tall)):
        w, b = p.affine()
        ep = runner.run(w, b, seed=1, offsets=np.outer(np.full(600, 0.25), w[:, VX]))
        assert ep.steps == 600, name
        gaits[name] = (ep.observations[100:, VX].mean(), ep.observations[100:, 0].mean())
    (vx_e, z_e), (vx_t, z_t) = gaits["expert"], gaits["tall"]
    assert abs(vx_t - vx_e) < 0.2 and z_t > z_e + 0.03, gaits  # measured: 1.67 / 1.75 m/s, 1.428 / 1.480 m


def test_policy_round_trips_through_safetensors_and_json(tiny, tmp_path):
    policy, meta = LinearPolicy.load(tiny["policy_dir"] / "expert")
    assert meta["role"] == "expert" and meta["evaluation"]["episodes"] == 10
    policy.save(tmp_path / "copy", meta)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["copy.json", "copy.safetensors"]
    again, meta2 = LinearPolicy.load(tmp_path / "copy")
    assert meta2 == json.loads(json.dumps(meta))
    obs = np.random.default_rng(0).normal(size=(64, 11))
    assert np.array_equal(policy.act(obs), again.act(obs))
    runner = EpisodeRunner("Hopper-v5", 200)
    e1, e2 = runner.run(*policy.affine(), seed=1), runner.run(*again.affine(), seed=1)
    assert np.array_equal(e1.observations, e2.observations)
    assert (tiny["policy_dir"] / "expert.safetensors").stat().st_size < 10_000


def test_generate_writes_datasets_the_loader_reads(tiny, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tiny["root"]))
    sizes = {}
    for level in LEVELS:
        data = load_offline_dataset(f"dog/hopper-{level}-v0")
        assert data.state_dim == 11 and data.actions[0].shape[1] == 3
        sizes[level] = data.num_steps
    assert sizes["medium"] == sizes["expert"] == sizes["speeds"] == sizes["gaits"] == TINY_STEPS
    assert sizes["medium-expert"] == 2 * TINY_STEPS
    behaviour = load_behaviour(tiny["policy_dir"])
    assert 0 < behaviour.medium_iteration < TINY_ITERATIONS
    assert behaviour.tall is not None and behaviour.tall_meta["config"]["iterations"] == 2
    assert np.array_equal(behaviour.tall.obs_std, behaviour.expert.obs_std)  # the fine-tuning keeps it
    # medium-replay is every training episode before the medium snapshot, replayed bit for bit
    assert sizes["medium-replay"] == behaviour.training["curve"][behaviour.medium_iteration - 1]["env_steps"]
    assert "warning" not in tiny["stdout"]
    import minari

    ep = next(minari.load_dataset("dog/hopper-expert-v0").iterate_episodes())
    assert ep.rewards.shape == ep.terminations.shape == (len(ep.actions),)
    assert ep.terminations[-1] or ep.truncations[-1]


def test_official_style_hopper_ids_load(minari_root):
    """A local copy of `mujoco/hopper/medium-v0` (flat 11-dim observations) reads through the same loader."""
    runner = EpisodeRunner("Hopper-v5", 30)
    episodes = [runner.run(np.zeros((3, 11)), np.zeros(3), seed=s) for s in (0, 1)]
    write_episodes("mujoco/hopper/medium-v0", episodes, description="stand-in", algorithm_name="test")
    data = load_offline_dataset("mujoco/hopper/medium-v0")
    assert data.num_episodes == 2 and data.state_dim == 11


def _error_line(capsys, argv):
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.startswith("error: ") and "\n" not in err, err
    return err


def test_bad_input_is_one_line_error(tiny, tmp_path, minari_root, capsys):
    with pytest.raises(DogError, match="unknown hopper level"):
        parse_levels("medium,hard")
    err = _error_line(capsys, ["generate", "--scene", "hopper", "--level", "hard", "--policy", str(tiny["policy_dir"])])
    assert "unknown hopper level" in err
    bad = tmp_path / "bad"
    bad.mkdir()
    for p in tiny["policy_dir"].iterdir():
        (bad / p.name).write_bytes(p.read_bytes())
    (bad / "expert.safetensors").write_bytes(b"\x00garbage, not a safetensors file")
    base = ["generate", "--scene", "hopper", "--level", "expert", "--steps", "100", "--quiet"]
    argv = base + ["--policy", str(bad)]
    assert "expert.safetensors" in _error_line(capsys, argv)
    (bad / "expert.safetensors").write_bytes((tiny["policy_dir"] / "expert.safetensors").read_bytes())
    (bad / "medium.json").write_text("{not json")
    assert "medium.json" in _error_line(capsys, argv)
    assert "no behaviour policy" in _error_line(capsys, base + ["--policy", str(tmp_path / "none")])
    assert "--episode-steps" in _error_line(capsys, argv + ["--episode-steps", "10"])
    assert "--tall-iterations" in _error_line(capsys, argv + ["--tall-iterations", "3"])
    (bad / "medium.json").write_bytes((tiny["policy_dir"] / "medium.json").read_bytes())
    for p in bad.glob("tall.*"):
        p.unlink()
    gaits = ["generate", "--scene", "hopper", "--level", "gaits", "--steps", "100", "--quiet", "--policy", str(bad)]
    assert "lacks tall.safetensors" in _error_line(capsys, gaits)
    assert "--level is not for maze2d-open" in _error_line(
        capsys, ["generate", "--scene", "maze2d-open", "--level", "expert"]
    )
    assert not list(minari_root.glob("**/*.hdf5"))
