"""Many callers, one planner: replan requests that arrive together share one network call.

The playground serves every tab from one planner, each tab replanning on its own thread.
`PlanBatcher.sample` has `sample_plans`' signature: it queues the request and waits. One worker
thread takes every request queued while its last call ran (and those arriving within `gather_s`
of the first), groups the ones that can share a call (the same planner and settings, all warm or
all cold, with or without a history: `PlanRequest.batch_key`), and runs each group as one
`sample_batch`. Each request gets the plans its own seed gives it alone, so batching changes
what a replan costs, not what it returns. (`evaluate` needs none of this: its episodes are one
agent's batch already.)
"""

from __future__ import annotations

import threading
import time
from contextlib import nullcontext

import numpy as np
import torch

from dog_core.planning.guided import Plan, PlanRequest, SamplerSettings, sample_batch, sample_plans
from dog_core.planning.planner import DiffusionPlanner

GATHER_S = 0.005
"""How long the worker waits after the first request of a batch for others arriving with it."""


class _Pending:
    """A queued request and the caller waiting for its result."""

    def __init__(self, planner: DiffusionPlanner, request: PlanRequest, settings: SamplerSettings) -> None:
        self.planner, self.request, self.settings = planner, request, settings
        self.done = threading.Event()
        self.result: Plan | BaseException | None = None

    def key(self) -> tuple:
        return id(self.planner), self.settings, self.request.batch_key()

    def finish(self, result: Plan | BaseException) -> None:
        self.result = result
        self.done.set()


class PlanBatcher:
    """One worker that gathers concurrent `sample` calls into batched sampler calls."""

    def __init__(self, lock: threading.Lock | None = None, gather_s: float = GATHER_S) -> None:
        self._lock = lock
        """Held during every network call, shared with the callers' own direct model calls."""
        self.gather_s = gather_s
        self._queue: list[_Pending] = []
        self._cv = threading.Condition()
        self._closed = False
        self.calls = 0
        """Network calls made (one per group)."""
        self.requests = 0
        """Requests served."""
        self.solo = False
        """Serve each request at once on its caller's own thread: with one caller (one playground
        tab) there is nothing to share a call with, and the gathering wait and the two thread
        hand-offs are pure latency on a replan the robot waits for."""
        self._thread = threading.Thread(target=self._loop, name="plan-batcher", daemon=True)
        self._thread.start()

    def sample(
        self,
        planner: DiffusionPlanner,
        goal,
        starts: np.ndarray,
        settings: SamplerSettings,
        seed: int | None = 0,
        history: torch.Tensor | None = None,
        init: np.ndarray | None = None,
        past: np.ndarray | None = None,
    ) -> Plan:
        """`sample_plans(...)`, sharing a network call with whatever other requests come with it."""
        if self.solo:
            with self._lock or nullcontext():
                self.calls, self.requests = self.calls + 1, self.requests + 1
                return sample_plans(planner, goal, starts, settings, seed=seed, history=history, init=init, past=past)
        pending = _Pending(planner, PlanRequest(goal, starts, seed, history, init, past), settings)
        with self._cv:
            if self._closed:
                raise RuntimeError("the plan batcher is closed")
            self._queue.append(pending)
            self._cv.notify()
        pending.done.wait()
        if isinstance(pending.result, BaseException):
            raise pending.result
        return pending.result

    def close(self) -> None:
        """Serve what is queued, then stop the worker."""
        with self._cv:
            self._closed = True
            self._cv.notify()
        self._thread.join(timeout=30)

    def _loop(self) -> None:
        while True:
            with self._cv:
                while not self._queue and not self._closed:
                    self._cv.wait()
                if not self._queue:
                    return
            if self.gather_s > 0:
                time.sleep(self.gather_s)
            with self._cv:
                batch, self._queue = self._queue, []
            groups: dict[tuple, list[_Pending]] = {}
            for p in batch:
                groups.setdefault(p.key(), []).append(p)
            for group in groups.values():
                self._serve(group)

    def _serve(self, group: list[_Pending]) -> None:
        planner, settings = group[0].planner, group[0].settings
        with self._lock or nullcontext():
            try:
                results = sample_batch(planner, [p.request for p in group], settings)
                self.calls += 1
            except Exception:  # one bad request: serve each alone, so that only it fails
                results = [_alone(planner, p.request, settings) for p in group]
                self.calls += len(group)
        self.requests += len(group)
        for p, r in zip(group, results):
            p.finish(r)


def _alone(planner: DiffusionPlanner, r: PlanRequest, settings: SamplerSettings) -> Plan | BaseException:
    try:
        return sample_plans(
            planner, r.goal, r.starts, settings, seed=r.seed, history=r.history, init=r.init, past=r.past
        )
    except Exception as e:  # handed to the caller, raised on its thread
        return e
