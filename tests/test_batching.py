"""One planner for many callers: requests sampled together get the plans they get alone, a
bad request fails alone, and concurrent callers of a `PlanBatcher` share network calls."""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest
import torch

from dog_core.errors import DogError
from dog_core.goals import Goal, parse_goal
from dog_core.goals.terms import GoalTerm
from dog_core.planning import batching
from dog_core.planning.agent import warm_start_plans
from dog_core.planning.batching import PlanBatcher
from dog_core.planning.guided import PlanRequest, SamplerSettings, sample_batch, sample_plans
from dog_core.planning.planner import DiffusionPlanner
from dog_core.planning.waypoints import position_velocity_pairs
from dog_core.worlds.registry import get_scene

SCENE = get_scene("maze2d-open")
SETTINGS = SamplerSettings(samples=8, method="ddim", steps=6, scale=0.2, guide_schedule="sigma2")
DIMS = SCENE.state_dims


@pytest.fixture(scope="module")
def planner() -> DiffusionPlanner:
    return DiffusionPlanner.load(SCENE.playground_checkpoint_dir)


@dataclass
class AllNaN(GoalTerm):
    """A user's goal gone wrong: NaN for every plan."""

    kind: ClassVar[str] = "allnan"

    def energy(self, traj, history=None):
        return torch.full_like(traj[:, -1, 0], float("nan"))

    def params_spec(self) -> str:
        return ""


NAN_GOAL = Goal([AllNaN(dims=DIMS)])


def _requests():
    return [
        PlanRequest(parse_goal("reach:x=5,y=5", DIMS), np.array([[1.0, 1.0, 0.0, 0.0]]), seed=3),
        PlanRequest(parse_goal("partial:x=1", DIMS), np.array([[4.0, 2.0, 0.5, 0.0], [2.0, 4.0, 0.0, 0.0]]), seed=9),
        PlanRequest(Goal([]), np.array([[3.0, 3.0, 0.0, 0.0]]), seed=11),
    ]


def _same(a, b):
    np.testing.assert_allclose(a.plans, b.plans, atol=2e-4)
    np.testing.assert_allclose(a.energy, b.energy, rtol=1e-4, atol=1e-4)
    assert set(a.terms) == set(b.terms)
    np.testing.assert_array_equal(a.valid, b.valid)


@pytest.mark.parametrize("method", ["ddim", "ddpm"])
def test_batched_requests_get_the_plans_they_get_alone(planner, method):
    settings = SamplerSettings(**{**SETTINGS.__dict__, "method": method})
    requests = _requests()
    together = sample_batch(planner, requests, settings)
    for r, plan in zip(requests, together):
        alone = sample_plans(planner, r.goal, r.starts, settings, seed=r.seed)
        assert plan.plans.shape == alone.plans.shape
        _same(plan, alone)
    # The goals steered their own plans only: reach pulls its ends towards (5, 5), the others' do not move there.
    assert np.linalg.norm(together[0].plans[0, :, -1, :2] - 5, axis=1).mean() < 3.0
    assert "reach" in together[0].terms and "reach" not in together[1].terms


def test_warm_requests_batch_and_a_bad_goal_fails_alone(planner):
    pairs = position_velocity_pairs(planner)
    cold = sample_batch(planner, _requests()[:2], SETTINGS)
    warm = []
    for r, plan in zip(_requests()[:2], cold):
        init = warm_start_plans(plan.plans, 4, planner.stride, r.starts, *pairs)
        warm.append(PlanRequest(r.goal, r.starts, r.seed, None, init))
    bad = PlanRequest(NAN_GOAL, np.array([[2.0, 2.0, 0.0, 0.0]]), seed=1)
    out = sample_batch(planner, [warm[0], warm[1]], SETTINGS)
    for r, plan in zip(warm, out):
        _same(plan, sample_plans(planner, r.goal, r.starts, SETTINGS, seed=r.seed, init=r.init))
    mixed = sample_batch(planner, [_requests()[0], bad], SETTINGS)
    assert isinstance(mixed[1], DogError) and "not finite" in str(mixed[1])
    _same(mixed[0], sample_plans(planner, _requests()[0].goal, _requests()[0].starts, SETTINGS, seed=3))
    with pytest.raises(DogError, match="all warm or all cold"):
        sample_batch(planner, [warm[0], _requests()[0]], SETTINGS)


def test_concurrent_callers_share_network_calls(planner):
    lock = threading.Lock()
    batcher = PlanBatcher(lock=lock, gather_s=0.3)  # long enough that all four arrive together
    requests = _requests() + [PlanRequest(parse_goal("reach:x=1,y=5", DIMS), np.array([[5.0, 1.0, 0, 0]]), seed=5)]
    results: dict[int, object] = {}

    def call(k, r):
        try:
            results[k] = batcher.sample(planner, r.goal, r.starts, SETTINGS, seed=r.seed)
        except Exception as e:  # noqa: BLE001 - recorded for the assertion
            results[k] = e

    bad = PlanRequest(NAN_GOAL, np.array([[2.0, 2.0, 0.0, 0.0]]), seed=1)
    threads = [threading.Thread(target=call, args=(k, r)) for k, r in enumerate(requests + [bad])]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    batcher.close()
    assert batcher.requests == 5 and batcher.calls == 1, (batcher.requests, batcher.calls)
    for k, r in enumerate(requests):
        _same(results[k], sample_plans(planner, r.goal, r.starts, SETTINGS, seed=r.seed))
    assert isinstance(results[4], DogError)
    with pytest.raises(RuntimeError, match="closed"):
        batcher.sample(planner, Goal([]), np.zeros(4), SETTINGS)


def test_a_request_that_breaks_the_call_is_served_alone(planner):
    batcher = PlanBatcher(gather_s=0.3)
    wrong_shape = PlanRequest(Goal([]), np.array([[1.0, 2.0, 3.0]]), seed=0)  # 3 numbers for a 4-dim state
    good = _requests()[0]
    results = {}

    def call(k, r):
        try:
            results[k] = batcher.sample(planner, r.goal, r.starts, SETTINGS, seed=r.seed)
        except DogError as e:
            results[k] = e

    threads = [threading.Thread(target=call, args=(k, r)) for k, r in enumerate([good, wrong_shape])]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    batcher.close()
    assert isinstance(results[1], DogError) and "finite numbers" in str(results[1])
    _same(results[0], sample_plans(planner, good.goal, good.starts, SETTINGS, seed=good.seed))


def test_a_solo_caller_is_served_on_its_own_thread_with_the_same_plans(planner):
    """One tab: no gathering wait and no hand-off to the worker (the replan the robot waits for),
    and the plans those of `sample_plans`."""
    batcher = PlanBatcher(lock=threading.Lock(), gather_s=5.0)  # a gathering wait would show as 5 s
    batcher.solo = True
    served_on = []
    real = batching.sample_plans
    batching.sample_plans = lambda *a, **k: served_on.append(threading.current_thread()) or real(*a, **k)
    try:
        r = _requests()[0]
        got = batcher.sample(planner, r.goal, r.starts, SETTINGS, seed=r.seed)
        again = batcher.sample(planner, r.goal, r.starts, SETTINGS, seed=r.seed)
    finally:
        batching.sample_plans = real
        batcher.close()
    assert served_on == [threading.current_thread()] * 2
    _same(got, sample_plans(planner, r.goal, r.starts, SETTINGS, seed=r.seed))
    _same(again, got)
    assert (batcher.requests, batcher.calls) == (2, 2)
