"""The playground in a real headless browser: a page connects, a click on the floor sets the target,
the plan fan is drawn, the spec text and a bad spec behave, and two tabs are separate sessions.

Needs Debian's chromium and the `playwright` package (installed by `.ci/run`); skipped otherwise.
"""

from __future__ import annotations

import shutil
import socket
import time
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import column_values, read_rrd
from viser import SceneClickEvent, SceneRectSelectEvent

from playground import goal_rows as gr
from playground.app import Playground, PlaygroundConfig
from playground.views.maze import plan_fan_segments
from playground.views.meshes import ray_floor_hit, screen_ray

CHROMIUM = shutil.which("chromium")
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(predicate, timeout=60.0, every=0.1):
    end = time.time() + timeout
    while time.time() < end:
        if predicate():
            return True
        time.sleep(every)
    return False


def test_the_plan_fan_is_each_plan_through_every_fourth_step_and_its_end():
    xy = np.random.default_rng(0).normal(size=(3, 64, 2))
    seg = plan_fan_segments(xy)
    assert seg.shape == (3, 16, 2, 3)
    np.testing.assert_allclose(seg[:, 0, 0, :2], xy[:, 0], rtol=1e-6)  # from the plan's start
    np.testing.assert_allclose(seg[:, -1, 1, :2], xy[:, -1], rtol=1e-6)  # to its end
    np.testing.assert_allclose(seg[:, 1:, 0], seg[:, :-1, 1])  # one unbroken polyline
    np.testing.assert_allclose(seg[:, 2, 0, :2], xy[:, 8], rtol=1e-6)
    assert plan_fan_segments(xy, every=1).shape == (3, 63, 2, 3)


def test_goal_rows_are_the_single_source_of_truth():
    dims = ("x", "y", "vx", "vy")
    rows = gr.rows_from_spec("reach:x=5,y=5 ; avoid:circle,cx=4,cy=4,r=0.6,w=20", dims)
    rows = gr.with_target(rows, 2.0, 4.0)
    rows = gr.with_obstacle(rows, gr.obstacles_of(rows, dims)[0].__class__(2.0, 2.0, 0.3))
    rows = gr.with_waypoint(gr.with_waypoint(rows, 1.0, 1.0), 3.0, 3.0)
    assert gr.target_of(rows, dims) == (2.0, 4.0)
    assert len(gr.obstacles_of(rows, dims)) == 2 and gr.path_of(rows, dims) == [(1.0, 1.0), (3.0, 3.0)]
    spec = gr.spec_of(rows, dims)
    assert gr.spec_of(gr.rows_from_spec(spec, dims), dims) == spec
    assert "w=20" in spec
    assert ray_floor_hit((3, 3, 10), (0, 0, -1)) == (3.0, 3.0)
    assert ray_floor_hit((3, 3, 10), (0, 0, 1)) is None  # pointing at the sky
    # A camera 10 m above (3, 3) looking straight down (OpenCV frame: +z forward, +y down).
    down = (0.0, 1.0, 0.0, 0.0)
    assert ray_floor_hit(*screen_ray((3, 3, 10), down, np.pi / 2, 2.0, 0.5, 0.5)) == pytest.approx((3.0, 3.0))
    x, y = ray_floor_hit(*screen_ray((3, 3, 10), down, np.pi / 2, 2.0, 1.0, 0.5))
    assert (x, y) == pytest.approx((3.0 + 10 * 1.0 * 2.0, 3.0))  # tan(45 deg) * aspect * height


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    out = tmp_path_factory.mktemp("recordings")
    playground = Playground(
        PlaygroundConfig(
            port=free_port(),
            record=str(out / "session.rrd"),
            rollouts_dir=str(out / "rollouts"),
            recordings_dir=str(out / "toggled"),
        )
    )
    yield playground
    playground.stop()


@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium")
def test_browser_click_sets_target_and_plans(app, tmp_path):
    playwright = pytest.importorskip("playwright.sync_api")
    with playwright.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)  # a fresh profile each launch
        page = browser.new_page(viewport={"width": 1200, "height": 800})
        page.goto(app.url)
        assert wait_for(lambda: len(app.sessions) == 1, 60), "the page never connected"
        session = next(iter(app.sessions.values()))
        view = session.view
        assert session.worker.wait_idle(120) and session.last_plan is not None  # the initial fan
        assert session.last_plan.plans.shape[1] == session.settings().samples
        # A slider typed in the real page re-plans with the new value (latest wins).
        row = page.get_by_text("Samples", exact=True).locator(
            "xpath=ancestor::div[contains(@class,'mantine-Flex-root')][1]"
        )
        number = row.locator("input.mantine-NumberInput-input").first
        number.fill("16")
        number.press("Enter")
        assert wait_for(lambda: session.samples.value == 16, 20), "the slider change never reached the server"
        assert wait_for(lambda: session.last_plan.plans.shape[1] == 16, 60), "no re-plan with the new sample count"
        # The keys, pressed in the real page (outside any input): ? opens the help, space runs and
        # pauses, s steps, r resets.
        page.evaluate("document.activeElement && document.activeElement.blur()")
        page.keyboard.press("?")
        page.get_by_text("space: run / pause the robot").wait_for(timeout=20_000)
        page.get_by_role("button", name="Close").click()
        page.keyboard.press("Space")
        assert wait_for(lambda: session.running, 20), "space did not run the robot"
        page.keyboard.press("Space")
        assert wait_for(lambda: not session.running, 20), "space did not pause the robot"
        page.keyboard.press("r")
        assert wait_for(lambda: session.env_step == 0, 20), "r did not reset"
        page.keyboard.press("s")
        assert wait_for(lambda: session.env_step == 1, 20), "s did not step"
        page.keyboard.press("r")
        assert wait_for(lambda: session.env_step == 0, 20) and session.worker.wait_idle(120)
        before = gr.target_of(view.rows, view.dims)
        canvas = page.locator("canvas").first
        box = canvas.bounding_box()
        page.mouse.click(box["x"] + box["width"] * 0.45, box["y"] + box["height"] * 0.5)
        assert wait_for(lambda: gr.target_of(view.rows, view.dims) != before, 20), "click did not set a target"
        x, y = gr.target_of(view.rows, view.dims)
        assert view.layout.is_free_point(x, y)

        def passes_target() -> bool:  # the click's replan may still be on its way: wait for it
            chosen = session.last_plan.best()[0, :, :2]
            return bool(np.hypot(chosen[:, 0] - x, chosen[:, 1] - y).min() < 0.5)

        assert wait_for(passes_target, 120), "the chosen plan never bent to the new target"
        assert session.worker.wait_idle(120)
        # The click handler sets the rows first and the Spec text after them (its relabels go over
        # the websocket in between), and the old plan from (3, 3) can pass a target near the start:
        # wait for the text rather than read it the moment the rows change.
        assert wait_for(lambda: f"x={x:.3g}" in view.spec_text.value, 30), view.spec_text.value
        # A bad spec typed into the text box is refused and nothing is lost.
        rows_before = list(view.rows)
        view.spec_text.value = "reach:x=oops"
        view._apply_spec_text()
        assert view.rows == rows_before and "error" in session.status.content
        view.spec_text.value = "reach:x=2,y=2 ; avoid:circle,cx=2,cy=2,r=0.7"  # a target it must avoid
        view._apply_spec_text()
        assert view.rows == rows_before and "can never both hold" in session.status.content

        # Draw: a circle, a box (two corners), waypoints; each becomes a goal term and a marker.
        def click(x_, y_):
            view.on_scene_click(
                SceneClickEvent(
                    client=session.client,
                    client_id=session.client.client_id,
                    ray_origin=(x_, y_, 10.0),
                    ray_direction=(0.0, 0.0, -1.0),
                    screen_pos=(0.5, 0.5),
                    modifier=None,
                )
            )

        view.mode.value = "circle"
        click(4.0, 2.0)
        view.mode.value = "box"
        click(1.5, 1.5)
        click(2.4, 2.2)
        view.mode.value = "waypoint"
        click(2.0, 5.0)
        click(4.0, 5.0)
        kinds = [r.kind for r in view.rows]
        assert kinds.count("avoid") == 2 and "follow" in kinds and "reach" in kinds
        assert len(gr.obstacles_of(view.rows, view.dims)) == 2
        assert gr.path_of(view.rows, view.dims) == [(2.0, 5.0), (4.0, 5.0)]
        assert "avoid:box" in view.spec_text.value and "follow:path=2 5|4 5" in view.spec_text.value
        click(9.0, 9.0)  # off the floor: refused, nothing changes
        assert gr.path_of(view.rows, view.dims) == [(2.0, 5.0), (4.0, 5.0)]
        view.mode.value = "circle"
        click(float(session.state[0]), float(session.state[1]))  # would cover the agent: refused
        assert len(gr.obstacles_of(view.rows, view.dims)) == 2
        # Drag handles: the target and each obstacle have one; dragging moves them (not onto the agent).
        assert {"target", "obstacle0", "obstacle1"} <= set(view._handles)
        view._on_drag("target", SimpleNamespace(position=(2.5, 4.5, 0.05)))
        assert gr.target_of(view.rows, view.dims) == (2.5, 4.5)
        view._on_drag("obstacle0", SimpleNamespace(position=(4.5, 1.5, 0.05)))
        moved = gr.obstacles_of(view.rows, view.dims)[0]
        assert (moved.cx, moved.cy) == (4.5, 1.5)
        view._on_drag("obstacle0", SimpleNamespace(position=tuple(session.state[:2]) + (0.05,)))
        assert gr.obstacles_of(view.rows, view.dims)[0] == moved  # would cover the agent: refused
        # Shift + drag a rectangle: a box obstacle where the rectangle meets the floor.
        view.on_rect_select(
            SceneRectSelectEvent(
                client=session.client,
                client_id=session.client.client_id,
                screen_min=(0.48, 0.3),
                screen_max=(0.52, 0.34),
                modifier="shift",
            )
        )
        assert len(gr.obstacles_of(view.rows, view.dims)) == 3
        view.remove_row(len(view.rows) - 1)  # its row's remove button
        assert len(gr.obstacles_of(view.rows, view.dims)) == 2 and len(view._remove_buttons) == len(view.rows)
        view._set_row(0, weight=3.0)
        assert "w=3" in view.spec_text.value
        assert session.worker.wait_idle(120) and session.last_plan is not None
        view._edit_rows(lambda rows: gr.without_kind(gr.without_kind(rows, "avoid"), "follow"))
        view.mode.value = "target"
        assert session.worker.wait_idle(120)
        # Step advances the physics by one env step.
        session.step_once()
        assert session.env_step == 1 and len(session.history) == 2
        session.reset()
        assert session.env_step == 0 and np.allclose(session.state, session.start)
        assert session.worker.wait_idle(120)
        # Record toggle on, then Run: the agent executes in MuJoCo with closed-loop replanning
        # until it reaches the target; the rollout gets its own file, the toggle another.
        session.record.value = True
        session._toggle_recording()
        assert session.recording.toggled is not None
        earlier = session.recording.last_rollout_path  # the keys' run/pause above saved a rollout too
        session.run()
        assert wait_for(lambda: not session.running, 120), "the rollout never finished"
        assert wait_for(lambda: session.recording.last_rollout_path not in (None, earlier), 10)
        # The target is where the drag above left it, not where the click put it.
        target = gr.target_of(view.rows, view.dims)
        assert target == (2.5, 4.5), session.status.content
        assert np.hypot(*(session.state[:2] - np.array(target))) < 0.5, session.status.content
        assert len(session.history) > 10 and session.sim_time > 0.1
        steps = session.env_step
        assert session._plotted_terms[0] == "total" and "reach" in session._plotted_terms  # per-term energies
        rows, static, chunks = read_rrd(session.recording.last_rollout_path)
        assert rows["/world/rollout/agent"] == steps + 1 and rows["/action/rollout"] == steps
        assert rows["/world/rollout/plans"] >= 1 and static["/world/walls"]  # the plan in force, and replans
        events = " ".join(column_values(chunks["/events/rollout"], "TextLog:text"))
        assert "target reached" in events and "goal: reach" in events
        session.record.value = False
        session._toggle_recording()
        toggled = sorted(app.shared.recordings_dir.glob("session_*.rrd"))
        assert len(toggled) == 1
        rows, _, _ = read_rrd(toggled[0])
        (episode,) = [
            k for k in rows if k.startswith("/world/episode_") and k.endswith("/agent")
        ]  # (numbered by resets)
        assert rows[episode] == steps + 1  # its start state, then every step
        # A second tab is its own session.
        page2 = browser.new_page()
        page2.goto(app.url)
        assert wait_for(lambda: len(app.sessions) == 2, 60)
        other = [s for s in app.sessions.values() if s is not session][0]
        assert other.worker.wait_idle(120)
        assert gr.target_of(other.view.rows, other.dims) == before
        page.screenshot(path=str(tmp_path / "playground.png"))
        browser.close()
    assert wait_for(lambda: len(app.sessions) == 0, 20)


def row_of(page, label: str):
    """The GUI row (label and input) of a control, found by its label text."""
    return page.get_by_text(label, exact=True).locator("xpath=ancestor::div[contains(@class,'mantine-Flex-root')][1]")


@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium")
def test_browser_scrubber_replay_and_scene_dropdown(app):
    """In the real page: open the denoising scrubber and move it to the noise, run and play the
    rollout back, then switch the tab to the hopper with the Scene dropdown."""
    playwright = pytest.importorskip("playwright.sync_api")
    with playwright.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        page = browser.new_page(viewport={"width": 1200, "height": 800})
        page.goto(app.url)
        assert wait_for(lambda: len(app.sessions) == 1, 60), "the page never connected"
        ((cid, session),) = app.sessions.items()
        assert session.worker.wait_idle(120)
        page.get_by_text("Denoising", exact=True).click()  # the folder opens
        page.get_by_text("Watch the denoising", exact=True).click()
        assert wait_for(lambda: session.denoising is not None, 60), "the scrubber never recorded"
        number = row_of(page, "Reverse step").locator("input.mantine-NumberInput-input").first
        number.fill("0")
        number.press("Enter")
        page.get_by_text("the noise", exact=False).first.wait_for(timeout=20_000)
        assert session.scrub.value == 0
        page.get_by_text("Watch the denoising", exact=True).click()
        assert wait_for(lambda: session.denoising is None, 20)
        page.evaluate("document.activeElement && document.activeElement.blur()")
        page.keyboard.press("Space")  # run
        assert wait_for(lambda: session.env_step >= 20, 60), "Run did not start"
        page.keyboard.press("Space")  # pause
        assert wait_for(lambda: not session.running and len(session.rollouts) == 1, 20)
        page.get_by_text("Rollouts", exact=True).click()
        row_of(page, "Rollout").locator("input").first.click()
        page.get_by_role("option", name=session.rollouts[0].label).click()
        assert wait_for(lambda: session.replaying is session.rollouts[0], 20), "choosing a rollout did not replay it"
        page.get_by_text("replaying", exact=False).first.wait_for(timeout=20_000)
        row_of(page, "Scene").locator("input").first.click()
        page.get_by_role("option", name="hopper").click()
        assert wait_for(lambda: app.sessions[cid].world.scene.name == "hopper", 120), "the tab never switched"
        assert app.sessions[cid].worker.wait_idle(120)
        page.get_by_text("Stay-up weight", exact=True).wait_for(timeout=20_000)  # the hopper's panel
        browser.close()
    assert wait_for(lambda: len(app.sessions) == 0, 20)


def test_the_session_recording_holds_every_tab_after_stop(app):
    """`--record`: after the server stops (as on Ctrl-C) the file holds the tabs' episodes."""
    app.stop()
    rows, static, _ = read_rrd(app.shared.recorder.path)
    agents = [k for k in rows if k.startswith("/world/tab") and k.endswith("/agent")]
    assert agents and static["/world/walls"]
    assert any(rows[k] > 10 for k in agents)  # the run
    assert any(k.startswith("/events/tab") for k in rows)


def test_launch_names_the_scenes_it_can_serve():
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "launch.py", "--scene", "maze2d-spiral"], capture_output=True, text=True, timeout=120
    )
    assert (
        r.returncode == 2
        and "unknown scene 'maze2d-spiral'" in r.stderr
        and "with a checkpoint: maze2d-open" in r.stderr
    )


def test_launch_refuses_another_scenes_checkpoint_before_serving():
    import subprocess
    import sys

    hopper = "assets/checkpoints/hopper"
    r = subprocess.run(
        [sys.executable, "launch.py", "--scene", "door", "--checkpoint", hopper, "--port", "0"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "not the 39 of scene 'door'" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert "playground on" not in r.stdout
