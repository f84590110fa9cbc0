"""Planner windows never cross episodes; executor pairs respect the Δ bounds."""

from __future__ import annotations

import numpy as np
import pytest

from dog_core.data.loader import OfflineDataset
from dog_core.data.windows import ExecutorSamples, FlatEpisodes, PlannerWindows
from dog_core.errors import DogError


def tagged_dataset(lengths):
    """Episodes whose states are (episode id, time step, 0, 0) and actions (episode id, time step)."""
    obs, act = [], []
    for e, n in enumerate(lengths):
        t = np.arange(n + 1, dtype=np.float32)
        obs.append(np.stack([np.full_like(t, e), t, 0 * t, 0 * t], axis=1))
        act.append(np.stack([np.full(n, e, np.float32), t[:-1]], axis=1))
    return OfflineDataset("test/tagged-v0", obs, act)


def test_windows_never_cross_episodes():
    lengths = [5, 40, 17, 64, 3]
    flat = FlatEpisodes.from_dataset(tagged_dataset(lengths))
    horizon, stride = 8, 2
    windows = PlannerWindows(flat, horizon, stride)
    span = (horizon - 1) * stride
    assert len(windows) == sum(max(n + 1 - span, 0) for n in lengths)
    batch = flat.states[windows.indices(np.arange(len(windows)))]
    assert (batch[:, :, 0] == batch[:, :1, 0]).all()  # one episode per window
    np.testing.assert_array_equal(np.diff(batch[:, :, 1], axis=1), stride)  # consecutive at stride
    sampled = windows.sample(256, np.random.default_rng(0))
    assert sampled.shape == (256, horizon, 4) and (sampled[:, :, 0] == sampled[:, :1, 0]).all()
    with pytest.raises(DogError, match="long enough"):
        PlannerWindows(flat, horizon=100, stride=1)


def test_executor_pairs_respect_delta_bounds():
    lengths = [5, 40, 2, 64]
    flat = FlatEpisodes.from_dataset(tagged_dataset(lengths))
    max_delta = 6
    s, a, s2, delta = ExecutorSamples(flat, max_delta).sample(5000, np.random.default_rng(1))
    assert (s[:, 0] == s2[:, 0]).all() and (a[:, 0] == s[:, 0]).all()  # same episode
    np.testing.assert_array_equal(s2[:, 1] - s[:, 1], delta)  # s' is Δ steps after s
    np.testing.assert_array_equal(a[:, 1], s[:, 1])  # the action recorded at s
    assert delta.min() == 1 and delta.max() == max_delta
    ends = np.array(lengths)[s[:, 0].astype(int)]
    assert (s2[:, 1] <= ends).all()  # never past the episode's last state
    counts = np.bincount(delta, minlength=max_delta + 1)[1:]
    assert counts.min() > 0.6 * counts.mean()  # roughly uniform over 1..T_a


def test_executor_reach_is_the_largest_change_within_t_a():
    lengths = [5, 40, 2]
    flat = FlatEpisodes.from_dataset(tagged_dataset(lengths))
    # States are (episode, t, 0, 0): within an episode t changes by at most T_a over T_a steps,
    # and never across episodes (the episode id would jump by 1 at every boundary).
    np.testing.assert_array_equal(ExecutorSamples(flat, 3).reach(), [0.0, 3.0, 0.0, 0.0])
    np.testing.assert_array_equal(ExecutorSamples(flat, 1).reach(), [0.0, 1.0, 0.0, 0.0])
