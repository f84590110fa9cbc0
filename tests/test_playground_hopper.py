"""The hopper scene of the playground over viser's websocket (no browser): the page gets the robot
and a row of ghost poses; a preset re-plans the distribution the way its goal asks; Run hops the
robot forward in physics and writes the rollout's .rrd; Reset puts it back at the start."""

from __future__ import annotations

import numpy as np
import pytest
from viser_client import CONTROL_TYPES, ViserTestClient, free_port

from dog_core.errors import DogError
from dog_core.worlds.locomotion.scenarios import HOPPER_SCENARIOS
from playground.app import Playground, PlaygroundConfig
from playground.views.hopper import HOPPER_PRESETS, HopperWeights, hopper_goal_spec, slider_weights


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    out = tmp_path_factory.mktemp("hopper_server")
    playground = Playground(PlaygroundConfig(port=free_port(), scene="hopper", rollouts_dir=str(out / "rollouts")))
    yield playground
    playground.stop()


def test_goal_spec_from_the_sliders():
    assert hopper_goal_spec(HopperWeights(1.0, 0.0)) == "maximize:vx"
    assert hopper_goal_spec(HopperWeights(-0.5, 0.25)) == "minimize:vx,w=0.5 ; maximize:z,w=0.25"
    assert hopper_goal_spec(HopperWeights(1.0, 0.0, 100.0)) == "maximize:vx ; above:z=1.225,w=100"
    assert hopper_goal_spec(HopperWeights()) == ""
    w = HopperWeights(-0.5, 0.25, 30.0)
    assert slider_weights(hopper_goal_spec(w)) == w  # and back


def test_presets_are_the_evaluated_scenarios():
    assert HOPPER_PRESETS == {
        "unguided": (0.0, 0.0, 0.0),
        "faster": (1.0, 0.0, 100.0),  # with the stay-up guard: asked for speed alone, 8 of 10 fell
        "slower": (-1.0, 0.0, 0.0),
        "higher": (1.0, 1.0, 0.0),  # with speed: asked for height alone, it braked and ended lower
        "lower": (0.0, -1.0, 0.0),
    }
    for spec in ("reach:z=1", "above:z=1.4", "below:z=1.225", "above:vx=1.225"):
        with pytest.raises(DogError, match="sliders"):
            slider_weights(spec)


from dog_core.worlds.locomotion.env import VX as SCENE_VX  # noqa: E402


def test_presets_replan_and_run_hops_forward(app, tmp_path):
    client = ViserTestClient(app.server.get_port())
    try:
        assert client.wait(lambda: len(app.sessions) == 1, 60)
        (session,) = app.sessions.values()
        assert session.worker.wait_idle(120)
        assert client.wait(lambda: len(client.line_segments("/session/ghosts")) >= 1, 30), "no ghost poses drawn"
        ghosts = client.line_segments("/session/ghosts")[-1]
        assert ghosts.shape[0] % 4 == 0 and ghosts.shape[0] >= 4 * 4  # 4 capsules per ghost pose, several poses
        assert client.position("/hopper/torso_geom") is not None
        # The torso paths read like the maze's fan: the best few thicker, the chosen one thickest;
        # every control has a tooltip; the grey unguided paths come only when asked.
        fan = ("/session/plans", "/session/plans_best", "/session/chosen")
        assert client.wait(lambda: all(client.latest(k) is not None for k in fan), 30)  # drawn after the ghosts
        widths = [client.latest(k)["props"]["thickness"] for k in fan]
        assert widths == sorted(widths) and len(set(widths)) == 3
        controls = [m for m in client.gui_elements().values() if m["type"] in CONTROL_TYPES]
        assert controls and [m["props"]["label"] for m in controls if not m["props"].get("hint")] == []
        assert client.latest("/session/unguided") is None
        client.set_gui("Unguided overlay", True)
        assert client.wait(lambda: client.latest("/session/unguided") is not None, 60)
        assert "grey" in client.markdown_starting("**colour = energy**")
        client.set_gui("Unguided overlay", False)
        assert client.wait(lambda: client.latest("/session/unguided") is None, 20)
        # the page opens on faster, with the world's default sampler and agent like every goal
        world = app.shared.world
        defaults, agent = session.view.sampler_defaults(), world.agent_defaults()
        assert session.view.preset.value == "faster" and session.scale.value == pytest.approx(defaults.scale)
        assert session.replan.value == agent.replan_every and session.agent.config.held_dims == agent.held_dims
        assert session.view.hold_vx.value == (SCENE_VX in agent.held_dims)

        planned = {}
        faster_spec = HOPPER_SCENARIOS["faster"].goal
        client.set_gui("Samples", 64)  # the mean of a wider fan: 8 plans from unseeded noise wobble by ~0.03 m/s
        assert client.wait(lambda: session.samples.value == 64, 20)
        for preset, spec in (("slower", "minimize:vx"), ("faster", faster_spec)):  # the page opens on faster
            n = len(client.line_segments("/session/plans"))
            client.set_gui("Preset", preset)
            assert client.wait(lambda s=spec: session.goal_spec() == s, 20)
            # a new goal re-plans (wait for its drawing: the worker can look idle before the replan is queued)
            assert client.wait(lambda n=n: len(client.line_segments("/session/plans")) > n, 60)
            # a preset sets the goal only: the scale, replan interval and held vx stay where they were
            assert session.scale.value == pytest.approx(defaults.scale) and session.replan.value == agent.replan_every
            assert session.view.hold_vx.value == (SCENE_VX in agent.held_dims)
            assert session.worker.wait_idle(60)
            planned[preset] = float(session.last_plan.plans[0, :, :, 5].mean())
        # measured on the page's fast planner (2 DDIM steps, 64 plans): 0.653 against 0.624 m/s from the
        # standing start (a flipped sign gives the reverse; closed loop it compounds: 1.81 against 0.98 m/s)
        assert planned["faster"] > planned["slower"] + 0.015, planned
        client.set_gui("Samples", defaults.samples)
        assert client.wait(lambda: session.samples.value == defaults.samples, 20)

        client.set_gui("Preset", "faster")
        assert client.wait(lambda: session.goal_spec() == faster_spec, 20) and session.worker.wait_idle(60)
        client.press("Run")
        assert client.wait(lambda: session.running or session.env_step > 0, 30), "Run did not start"
        assert client.wait(lambda: session.env_step >= 150 or not session.running, 120)
        client.press("Pause")
        assert client.wait(lambda: not session.running and session.recording.last_rollout_path is not None, 30)
        assert session.view.x > 0.2, f"the hopper moved only {session.view.x:.2f} m in {session.env_step} steps"
        # lockstep, as evaluate: a replan every replan_every steps, each followed from the step it was
        # planned at, whatever the planner's speed (before, the page ran on plans 60-200 steps old)
        steps = session.rollouts[-1].plan_steps
        assert len(steps) >= 140 // agent.replan_every, steps
        # (steps[0] is the plan in force when Run was pressed; a replan at step 0 may follow it)
        assert set(np.diff(steps[1:])) == {agent.replan_every}, steps
        assert client.wait(lambda: (client.position("/hopper/torso_geom") or (0,))[0] > 0.1, 10)
        assert session.recording.last_rollout_path.stat().st_size > 0

        client.press("Reset")
        assert client.wait(lambda: session.env_step == 0 and abs(session.view.x) < 0.01, 20)
        assert np.isfinite(session.state).all()
    finally:
        client.close()


@pytest.mark.parametrize("name", ["halfcheetah", "walker2d"])
def test_other_planar_bodies_get_their_scenarios_as_presets_and_their_guard(name):
    """The view serves HalfCheetah and Walker2d too: their scenarios are its presets, and the
    stay-up slider weighs the body's own guard (the cheetah's two pitch bounds)."""
    from dog_core.worlds.registry import get_world
    from playground.views.hopper import presets_for

    world = get_world(name)
    presets = presets_for(world)
    assert presets == {"unguided": (0.0, 0.0, 0.0), "faster": (1.0, 0.0, 100.0), "slower": (-1.0, 0.0, 0.0)}
    dims = world.scene.state_dims
    spec = hopper_goal_spec(HopperWeights(0.5, 0.0, 30.0), dims, world.stay_up)
    assert spec.count(",w=30") == world.stay_up.count(";") + 1
    assert slider_weights(spec, dims, world.stay_up) == (0.5, 0.0, 30.0)


def test_the_cheetah_page_plans_and_runs(tmp_path):
    """`launch.py --scene halfcheetah` serves the cheetah through the same view: its body from its
    geoms, ghost poses of the chosen plan, Run in MuJoCo and a recorded rollout."""
    playground = Playground(PlaygroundConfig(port=free_port(), scene="halfcheetah", rollouts_dir=str(tmp_path)))
    client = ViserTestClient(playground.server.get_port())
    try:
        assert client.wait(lambda: len(playground.sessions) == 1, 60)
        (session,) = playground.sessions.values()
        assert session.worker.wait_idle(120) and session.view.preset.value == "faster"
        assert client.wait(lambda: len(client.line_segments("/session/ghosts")) >= 1, 30), "no ghost poses drawn"
        assert client.position("/halfcheetah/torso") is not None and client.position("/halfcheetah/head") is not None
        client.press("Run")
        assert client.wait(lambda: session.running or session.env_step > 0, 30), "Run did not start"
        assert client.wait(lambda: session.env_step >= 12 or not session.running, 120)
        client.press("Pause")
        assert client.wait(lambda: not session.running and session.recording.last_rollout_path is not None, 30)
        assert session.view.x > 0.1 and session.recording.last_rollout_path.stat().st_size > 0
    finally:
        client.close()
        playground.stop()
