"""The door scene of the playground over viser's websocket (no browser): the page gets the hand and
the door as posed meshes, the palm-path fan with ghost hands and the planned hinge angles; the
presets and the angle slider set the door's goals; a bad angle is refused with the server up; Run
steps the hand in physics for the env's episode and writes the rollout's .rrd."""

from __future__ import annotations

import os

import numpy as np
import pytest
from viser_client import ViserTestClient, free_port

from dog_core.worlds.door.scenarios import DOOR_SCENARIOS, open_to
from playground.app import Playground, PlaygroundConfig
from playground.views.door import preset_of, preset_spec


@pytest.fixture(scope="module")
def door_model(tmp_path_factory):
    """The shipped door model, or a tiny one trained here on a tiny dataset (what the page needs is
    a model of the door's states, not a good one)."""
    from dog_core.worlds.registry import get_scene

    shipped = get_scene("door").checkpoint_dir
    if (shipped / "planner.json").is_file() and (shipped / "executor.json").is_file():
        return str(shipped)
    from dog_core.commands.generate import Generate
    from dog_core.commands.generate import run as generate
    from dog_core.commands.train import Train
    from dog_core.commands.train import run as train

    root, out = tmp_path_factory.mktemp("door-minari"), tmp_path_factory.mktemp("door-model")
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        generate(Generate(scene="door", steps=1000, workers=1, dataset_id="test/door-v0", quiet=True))
        train(
            Train(
                scene="door", out=str(out), dataset_id="test/door-v0", planner_steps=30, executor_steps=30, quiet=True
            )
        )
    finally:
        os.environ.pop("MINARI_DATASETS_PATH") if old is None else os.environ.update(MINARI_DATASETS_PATH=old)
    return str(out)


@pytest.fixture(scope="module")
def app(door_model, tmp_path_factory):
    out = tmp_path_factory.mktemp("door_server")
    cfg = PlaygroundConfig(port=free_port(), scene="door", checkpoint=door_model, rollouts_dir=str(out / "rollouts"))
    playground = Playground(cfg)
    yield playground
    playground.stop()


def test_presets_are_the_door_scenarios():
    assert preset_spec("open", 0.3) == DOOR_SCENARIOS["open"].goal
    assert preset_spec("keep-closed", 0.3) == DOOR_SCENARIOS["keep-closed"].goal
    assert preset_spec("open to the angle", 0.6) == open_to(0.6)
    assert preset_of(open_to(0.6)) == ("open to the angle", 0.6)
    assert preset_of(DOOR_SCENARIOS["open"].goal) == ("open", None)
    assert preset_of("maximize:hinge") == ("(custom)", None)


def test_the_door_page_plans_runs_and_refuses_a_bad_angle(app):
    client = ViserTestClient(app.server.get_port())
    try:
        assert client.wait(lambda: len(app.sessions) == 1, 60)
        (session,) = app.sessions.values()
        assert session.worker.wait_idle(120)
        assert client.position("/door/palm") is not None and client.position("/door/door") is not None
        assert client.wait(lambda: client.latest("/session/ghosts") is not None, 30), "no ghost hands"
        assert client.wait(lambda: all(client.latest(k) is not None for k in ("/session/plans", "/session/chosen")), 30)
        assert session.goal_spec() == DOOR_SCENARIOS["open"].goal  # the page opens on open
        client.set_gui("Target angle", 0.6)
        assert client.wait(lambda: session.goal_spec() == open_to(0.6), 20)
        assert session.view.preset.value == "open to the angle"
        assert session.worker.wait_idle(60)
        hinge = session.last_plan.plans[0, :, :, session.dims.index("hinge")]
        assert hinge.shape[1] == session.shared.planner.horizon and np.isfinite(hinge).all()
        # a goal the door cannot meet is refused with a notification; the page keeps its goal
        client.set_gui("Spec", "partial:hinge=2.5")
        assert client.wait(lambda: any("hinge turns from 0" in body for _, body in client.notifications()), 20)
        client.set_gui("Spec", "partial:knob=1")
        assert client.wait(lambda: any("knob" in body for _, body in client.notifications()), 20)
        assert session.goal_spec() == open_to(0.6) and app.server is not None
        client.set_gui("Spec", "maximize:hinge")  # any goal the door can meet runs as typed
        assert client.wait(lambda: session.goal_spec() == "maximize:hinge", 20)
        assert session.view.preset.value == "(custom)"
        # Run: the hand moves in physics; the episode is the env's 200 steps
        client.set_gui("Preset", "open")
        assert client.wait(lambda: session.goal_spec() == DOOR_SCENARIOS["open"].goal, 20)
        assert session.worker.wait_idle(60)
        start = session.state.copy()
        client.press("Run")
        assert client.wait(lambda: session.env_step >= 40 or not session.running, 120)
        client.press("Pause")
        assert client.wait(lambda: not session.running and session.recording.last_rollout_path is not None, 30)
        assert np.abs(session.state - start).max() > 1e-3, "the hand did not move"
        assert session.recording.last_rollout_path.stat().st_size > 0
        client.press("Reset")
        assert client.wait(lambda: session.env_step == 0, 20)
        np.testing.assert_allclose(session.state, start, atol=1e-6)
    finally:
        client.close()
