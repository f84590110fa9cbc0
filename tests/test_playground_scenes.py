"""The playground's denoising scrubber, scene dropdown and replay, over viser's websocket (no browser).

What a user relies on: the scrubber steps from noise to exactly the plans the page shows, guided
beside unguided, and keeps nothing once closed; the Scene dropdown offers every world with a model
on disk, switches a tab (and only that tab) keeping the sampler settings it changed, loads each
model once and answers a bad switch with a notification; a finished rollout plays back in the scene
step by step, and gives the command that opens its file in rerun.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_playground_server import connect, settled
from viser_client import free_port

from playground.app import Playground, PlaygroundConfig, shipped_scenes
from playground.replay import LIVE


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    out = tmp_path_factory.mktemp("scenes")
    playground = Playground(PlaygroundConfig(port=free_port(), rollouts_dir=str(out / "rollouts")))
    yield playground
    playground.stop()


def ends(fan: np.ndarray, n: int) -> np.ndarray:
    """The plan endpoints of a drawn fan of n polylines, [n, 2]."""
    return fan.reshape(n, -1, 2, 3)[:, -1, 1, :2]


def test_the_scrubber_goes_from_noise_to_the_plans_and_keeps_nothing_closed(app):
    client, session = connect(app, set())
    try:
        assert session.denoising is None and client.latest("/session/denoise/guided") is None
        client.set_gui("Watch the denoising", True)
        assert client.wait(lambda: session.denoising is not None, 60), "the scrubber never recorded a replan"
        assert session.worker.wait_idle(60)
        settled(client)
        d, n = session.denoising, session.settings().samples
        assert d.steps == session.settings().steps  # the noise, then one state per reverse step
        # The last step is the fan the page shows (paused: the replan was cold, from the same seed).
        final = ends(client.line_segments("/session/denoise/guided")[-1], n)
        np.testing.assert_allclose(final, ends(client.line_segments("/session/plans")[-1], n), atol=1e-4)
        # The unguided sample from the same noise is drawn beside it, on the maze's copy.
        _, y0, _, y1 = session.view.layout.bounds
        assert ends(client.line_segments("/session/denoise/unguided")[-1], n)[:, 1].min() > y1
        # Step 0 is the noise: its endpoints are far from the plans'.
        client.set_gui("Reverse step", 0)
        assert client.wait(lambda: "step 0 of" in client.markdown_starting("**step"), 20)
        noise = ends(client.line_segments("/session/denoise/guided")[-1], n)
        assert np.linalg.norm(noise - final, axis=1).mean() > 0.3
        # Closed: nothing kept, nothing drawn, and a new replan records nothing.
        client.set_gui("Watch the denoising", False)
        assert client.wait(lambda: client.latest("/session/denoise/guided") is None, 20)
        assert session.denoising is None
        client.click_floor(2.0, 4.0)
        assert client.wait(lambda: session.goal_spec().startswith("reach:x=2"), 20) and session.worker.wait_idle(60)
        assert session.denoising is None and client.latest("/session/denoise/guided") is None
    finally:
        client.close()
    assert client.wait(lambda: len(app.sessions) == 0, 20)


def test_the_scene_dropdown_switches_one_tab_and_keeps_its_settings(app):
    a, sa = connect(app, set())
    b, sb = connect(app, {sa.client.client_id})
    try:
        cid = sa.client.client_id
        options = next(m for m in a.gui_elements().values() if m["props"].get("label") == "Scene")["props"]["options"]
        assert list(options) == shipped_scenes() and "hopper" in options  # what is on disk, nothing else
        a.set_gui("Samples", 12)
        assert a.wait(lambda: sa.samples.value == 12, 20) and sa.worker.wait_idle(60)
        a.set_gui("Scene", "hopper")
        assert a.wait(lambda: app.sessions[cid] is not sa, 120), "the tab never switched"
        hopper = app.sessions[cid]
        assert hopper.world.scene.name == "hopper" and hopper.worker.wait_idle(120)
        assert hopper.samples.value == 12  # the setting the user changed is kept
        assert hopper.scale.value == pytest.approx(hopper.view.sampler_defaults().scale)  # the rest: the world's
        assert a.wait(lambda: a.position("/hopper/torso_geom") is not None, 20)
        assert a.latest("/world/walls") is None and a.latest("/world/metres") is not None
        assert a.wait(lambda: len(a.line_segments("/session/ghosts")) >= 1, 60)
        # The other tab stays in the maze and never sees the hopper.
        assert app.sessions[sb.client.client_id] is sb and b.latest("/hopper/torso_geom") is None
        assert b.latest("/world/walls") is not None
        # A scene that cannot be served: one notification, the tab stays where it was.
        a.set_gui("Scene", "maze2d-spiral")
        assert a.wait(lambda: any(t == "Scene not switched" for t, _ in a.notifications()), 20)
        assert "maze2d-spiral" in a.notifications()[-1][1] and app.sessions[cid] is hopper
        # Back to the maze: its walls again, and each model was loaded once.
        a.set_gui("Scene", "maze2d-open")
        assert a.wait(lambda: app.sessions[cid].world.scene.name == "maze2d-open", 60)
        assert a.wait(lambda: a.latest("/world/walls") is not None, 20)
        assert app.sessions[cid].shared is app.shared and app.shared_for("hopper") is hopper.shared
        assert app.sessions[cid].worker.wait_idle(60) and app.sessions[cid].last_plan is not None
    finally:
        a.close()
        b.close()
    assert a.wait(lambda: len(app.sessions) == 0, 20)


def test_a_rollout_plays_back_in_the_page(app):
    client, session = connect(app, set())
    try:
        client.press("Run")
        assert client.wait(lambda: session.env_step >= 30, 60), "Run did not start a rollout"
        client.press("Pause")
        assert client.wait(lambda: not session.running and len(session.rollouts) == 1, 20)
        live = client.position("/session/agent")
        rollout = session.rollouts[0]
        options = next(m for m in client.gui_elements().values() if m["props"].get("label") == "Rollout")
        assert client.wait(lambda: len(client.gui_elements()[options["uuid"]]["props"]["options"]) == 2, 20)
        client.set_gui("Rollout", rollout.label)
        assert client.wait(lambda: session.replaying is rollout, 20)
        client.set_gui("Replay step", 10)
        want = tuple(np.float32(rollout.states[10][:2]))
        assert client.wait(lambda: np.allclose(client.position("/session/agent")[:2], want, atol=1e-5), 20)
        assert client.wait(lambda: len(client.line_segments("/session/trail")[-1]) == 10, 20)  # its trail so far
        assert rollout.plan_at(10) is not None  # the plan in force then is drawn
        client.press("Open in rerun")
        assert client.wait(lambda: any(t == "Open in rerun" for t, _ in client.notifications()), 20)
        command = client.notifications()[-1][1]
        assert command.startswith("rerun ") and command.split(" ", 1)[1] == str(rollout.path.resolve())
        assert rollout.path.is_file()
        client.set_gui("Rollout", LIVE)
        assert client.wait(lambda: session.replaying is None, 20)
        assert client.wait(lambda: np.allclose(client.position("/session/agent")[:2], live[:2]), 20)
    finally:
        client.close()
