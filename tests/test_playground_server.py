"""The playground server driven over its websocket, with no browser: the messages a page sends
(camera, floor clicks, GUI edits, button presses) go in, and what the page would draw comes back.

Checks what a user relies on: a click moves the target and a new plan distribution reaches the
page; a slider re-plans with its value; two clients keep separate targets; bad input gets a
notification in that tab and the server keeps serving.
"""

from __future__ import annotations

import io
import time

import numpy as np
import pytest
from PIL import Image
from viser_client import CONTROL_TYPES, ViserTestClient, free_port

from dog_core.recording import energy_colors
from dog_core.worlds.maze.scenarios import SCENARIOS
from playground import goal_rows as gr
from playground.app import Playground, PlaygroundConfig
from playground.keys import KEYS
from playground.plan_fan import FAN_STYLE
from playground.views.maze import plan_fan_segments
from playground.views.meshes import FLOOR_RGB


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    out = tmp_path_factory.mktemp("server")
    playground = Playground(PlaygroundConfig(port=free_port(), rollouts_dir=str(out / "rollouts")))
    yield playground
    playground.stop()


def connect(app, known: set) -> tuple[ViserTestClient, object]:
    """A new client, and the session the server made for it once its first plan is drawn."""
    client = ViserTestClient(app.server.get_port())
    assert client.wait(lambda: len(set(app.sessions) - known) == 1, 60), "the server never made a session"
    (cid,) = set(app.sessions) - known
    session = app.sessions[cid]
    assert session.worker.wait_idle(120)
    assert client.wait(lambda: len(client.line_segments("/session/plans")) >= 1, 30), "no plan fan reached the page"
    return client, session


def settled(client, quiet: float = 0.5) -> int:
    """Wait until no message has arrived for `quiet` seconds (the last plan's drawing is in);
    returns how many messages the client holds then."""
    n, since = len(client.snapshot()), time.time()
    while time.time() - since < quiet:
        time.sleep(0.05)
        if len(client.snapshot()) != n:
            n, since = len(client.snapshot()), time.time()
    return n


def nearest(lines: np.ndarray, x: float, y: float) -> float:
    return float(np.hypot(lines[:, 1, 0] - x, lines[:, 1, 1] - y).min())


def test_a_click_and_a_slider_over_the_wire_replan(app):
    client, session = connect(app, set())
    try:
        horizon = session.shared.planner.horizon
        per_plan = len(plan_fan_segments(np.zeros((1, horizon, 2)))[0])  # the fan's thinned polyline
        assert per_plan < horizon - 1
        fans = client.line_segments("/session/plans")
        assert fans[-1].shape[0] == session.settings().samples * per_plan  # N plans, one polyline each
        x, y = 2.0, 4.0
        assert session.view.layout.is_free_point(x, y)
        client.click_floor(x, y)
        assert client.wait(lambda: gr.target_of(session.view.rows, session.dims) == (x, y), 20), (
            "the click never landed"
        )
        assert client.wait(lambda: (client.position("/session/target") or (0, 0))[:2] == (x, y), 20)

        def fan_bent_to_target() -> bool:  # the newest chosen plan the page got passes the target
            chosen = client.line_segments("/session/chosen")
            return len(client.line_segments("/session/plans")) > len(fans) and nearest(chosen[-1], x, y) < 0.5

        assert client.wait(fan_bent_to_target, 120), "no new plan towards the clicked target reached the page"
        assert client.wait(lambda: f"x={x:.3g}" in str(client.gui_value("Spec")), 20)  # the spec text follows
        assert session.worker.wait_idle(120)

        # A click is answered twice: a cheap preview fan at once, then the panel's own plan.
        heard = settled(client)
        x, y = 4.0, 2.0
        client.click_floor(x, y)
        assert session.worker.wait_idle(120)

        def said(text: str, after: int) -> int:  # index of the first message after `after` mentioning text
            msgs = client.snapshot()
            return next((i for i in range(after, len(msgs)) if text in str(msgs[i])), -1)

        def preview_then_final() -> tuple[int, int]:
            preview = said("preview: ", heard)
            return preview, (said("plan: ", preview) if preview >= 0 else -1)

        assert client.wait(lambda: min(preview_then_final()) >= 0, 20), "no preview, then plan, reached the page"
        preview, final = preview_then_final()
        msgs = client.snapshot()
        fans = [
            i
            for i in range(heard, final)
            if msgs[i]["type"] == "LineSegmentsMessage" and msgs[i]["name"] == "/session/chosen"
        ]
        assert fans and fans[0] < preview < fans[-1], "the preview's fan and the final fan both reach the page"
        preview_chosen = np.asarray(msgs[fans[0]]["props"]["points"], np.float32).reshape(-1, 2, 3)
        assert nearest(preview_chosen, x, y) < 0.5, "the preview already heads for the new target"

        # A row's parameter box edits that term: the target moves to the typed point.
        client.set_gui("params", "x=4,y=2.5,at=any", folder="reach")
        assert client.wait(lambda: gr.target_of(session.view.rows, session.dims) == (4.0, 2.5), 20)
        assert client.wait(lambda: (client.position("/session/target") or (0, 0))[:2] == (4.0, 2.5), 20)
        client.click_floor(2.0, 4.0)  # and a click writes the box back
        assert client.wait(lambda: client.gui_value("params", folder="reach") == "x=2,y=4,at=any", 20)

        # A slider typed on the page re-plans with its value (and the fan has that many plans).
        client.set_gui("Samples", 16)
        assert client.wait(lambda: session.samples.value == 16, 20)
        assert client.wait(lambda: client.line_segments("/session/plans")[-1].shape[0] == 16 * per_plan, 120)

        # Run over the wire: the agent moves in physics and its trail is drawn; Pause stops it.
        client.press("Run")
        assert client.wait(lambda: session.env_step > 10, 60), "Run did not start a rollout"
        client.press("Pause")
        assert client.wait(lambda: not session.running, 20)
        assert len(client.line_segments("/session/trail")) >= 1
        assert client.position("/session/agent")[:2] != tuple(session.start[:2])
        client.press("Reset")
        assert client.wait(lambda: session.env_step == 0, 20)
        # A preset sets the scenario's goal and nothing else: the page's sampler stays the world's.
        client.set_gui("Guidance scale", 0.5)
        assert client.wait(lambda: session.scale.value == pytest.approx(0.5), 20)
        client.set_gui("Preset", "direction")
        assert client.wait(lambda: session.view.spec_text.value == SCENARIOS["direction"].goal, 20)
        assert session.worker.wait_idle(60) and session.scale.value == pytest.approx(0.5)
    finally:
        client.close()
    assert client.wait(lambda: len(app.sessions) == 0, 20), "a closed tab's session was never dropped"


def test_two_clients_keep_separate_targets(app):
    a, sa = connect(app, set())
    solo_with_one = app.batcher is None or app.batcher.solo
    b, sb = connect(app, {sa.client.client_id})
    try:
        assert solo_with_one and (app.batcher is None or not app.batcher.solo)  # two tabs share network calls
        a.click_floor(2.0, 4.0)
        b.click_floor(4.0, 2.0)
        assert a.wait(lambda: gr.target_of(sa.view.rows, sa.dims) == (2.0, 4.0), 20)
        assert b.wait(lambda: gr.target_of(sb.view.rows, sb.dims) == (4.0, 2.0), 20)
        assert a.wait(lambda: (a.position("/session/target") or (0, 0))[:2] == (2.0, 4.0), 20)
        assert b.wait(lambda: (b.position("/session/target") or (0, 0))[:2] == (4.0, 2.0), 20)
        # Each page's newest fan heads for its own target, not the other's.
        assert a.wait(lambda: nearest(a.line_segments("/session/chosen")[-1], 2.0, 4.0) < 0.5, 120)
        assert b.wait(lambda: nearest(b.line_segments("/session/chosen")[-1], 4.0, 2.0) < 0.5, 120)
        assert "x=2" in a.gui_value("Spec") and "x=4" in b.gui_value("Spec")
    finally:
        a.close()
        b.close()
    assert a.wait(lambda: len(app.sessions) == 0, 20)


def test_bad_input_gets_a_notification_and_the_server_keeps_serving(app):
    client, session = connect(app, set())
    try:
        target = gr.target_of(session.view.rows, session.dims)

        def told(title: str, count: int) -> bool:
            return sum(t == title for t, _ in client.notifications()) >= count

        client.click_floor(20.0, 20.0)  # off the maze
        assert client.wait(lambda: told("Outside the maze", 1), 20)
        client.click_ray((3.0, 3.0, 10.0), (0.0, 0.0, 1.0))  # at the sky: never meets the floor
        assert client.wait(lambda: told("Outside the maze", 2), 20)
        assert gr.target_of(session.view.rows, session.dims) == target

        bad_specs = {
            "reach:x=oops": "oops",
            "expr:__import__('os')": "__import__",
            "expr:x.real": "real",
            "reach:q=3": "q",
        }
        for k, (spec, named) in enumerate(bad_specs.items(), start=1):
            client.set_gui("Spec", spec)
            assert client.wait(lambda k=k: told("Error", k), 20), f"no error for {spec!r}"
            assert named in client.notifications()[-1][1], client.notifications()[-1]
            assert gr.target_of(session.view.rows, session.dims) == target  # nothing lost
        # A bad edit of a row's parameters is refused, and its box shows the term in force again.
        client.set_gui("params", "x=nope", folder="reach")
        assert client.wait(lambda: told("Error", len(bad_specs) + 1), 20)
        assert "nope" in client.notifications()[-1][1]
        assert client.wait(lambda: client.gui_value("params", folder="reach") == gr.params_of(session.view.rows[0]), 20)
        assert gr.target_of(session.view.rows, session.dims) == target
        # A typed expression that overflows for every plan (e^50 squared is inf in float32): it
        # parses, the planner refuses it, in this tab.
        client.set_gui("Spec", "expr:mean(exp(100*x) * exp(100*y))")
        assert client.wait(lambda: told("Error", len(bad_specs) + 2), 60), client.notifications()
        assert "not finite for any plan" in client.notifications()[-1][1]
        # A circle over the agent is refused.
        client.set_gui("Click sets", "circle")
        assert client.wait(lambda: session.view.mode.value == "circle", 20)
        client.click_floor(float(session.state[0]), float(session.state[1]))
        assert client.wait(lambda: told("Not added", 1), 20)
        assert gr.obstacles_of(session.view.rows, session.dims) == []
        # A value the widget cannot hold (text into a number slider): viser drops it; nothing breaks.
        client.set_gui("Samples", "many")
        # ... and after all of that the same tab still plans from a good click.
        client.set_gui("Click sets", "target")
        assert client.wait(lambda: session.view.mode.value == "target", 20)
        client.click_floor(2.0, 4.0)
        assert client.wait(lambda: gr.target_of(session.view.rows, session.dims) == (2.0, 4.0), 20)
        assert session.worker.wait_idle(120) and session.last_plan is not None
        assert client.closed_reason is None
        # the server's own account (printed when it stops) counts every error this tab was shown
        assert client.wait(lambda: session.errors_shown == sum(t == "Error" for t, _ in client.notifications()), 20)
        served = dict(part.rsplit(" ", 1) for part in app.summary().split(", "))
        assert session.errors_shown >= len(bad_specs) + 2 and int(served["errors shown"]) >= session.errors_shown
    finally:
        client.close()


def newest_points(client, name: str) -> np.ndarray | None:
    fans = client.line_segments(name)
    return fans[-1] if fans else None


def test_the_fan_reads_at_a_glance_and_the_unguided_overlay_comes_only_when_asked(app):
    """Best plans bright and thicker, the chosen one thickest, endpoints as a density where the
    plans end, a legend; the grey unguided fan only while toggled, from the same noise."""
    client, session = connect(app, set())
    try:
        x, y = 4.0, 1.0
        client.click_floor(x, y)
        assert client.wait(lambda: gr.target_of(session.view.rows, session.dims) == (x, y), 60)
        assert session.worker.wait_idle(120)
        settled(client)
        n, horizon = session.settings().samples, session.shared.planner.horizon
        per_plan = len(plan_fan_segments(np.zeros((1, horizon, 2)))[0])
        fan, best, chosen = (client.latest(k) for k in ("/session/plans", "/session/plans_best", "/session/chosen"))
        assert fan["props"]["thickness"] < best["props"]["thickness"] < chosen["props"]["thickness"]
        assert newest_points(client, "/session/plans_best").shape[0] == FAN_STYLE.best * per_plan
        # Brightness by rank: the lowest-energy plan in its full energy colour, the highest faded
        # nearly into the floor (a line has no alpha: the fade is mixed into its colour).
        drawn = np.asarray(fan["props"]["colors"], np.float32).reshape(n, per_plan, 2, 3)[:, 0, 0]
        energy = session.last_plan.energy[0]
        full = energy_colors(energy).astype(np.float32)
        order = np.argsort(np.where(np.isfinite(energy), energy, np.inf), kind="stable")  # invalid plans last
        good, bad = order[0], order[-1]
        np.testing.assert_allclose(drawn[good], full[good], atol=1)
        floor = np.array(FLOOR_RGB, np.float32)
        assert np.abs(drawn[bad] - floor).max() <= FAN_STYLE.faint * np.abs(full[bad] - floor).max() + 1
        # The endpoints are a density image, not dots, and it is densest where plans end.
        ends_msg = client.latest("/session/ends")
        assert ends_msg["type"] == "ImageMessage"
        image = np.asarray(Image.open(io.BytesIO(bytes(ends_msg["props"]["_data"]))))
        x0, y0, x1, y1 = session.view.layout.bounds
        row, col = np.unravel_index(np.argmax(image[..., 3]), image.shape[:2])
        peak = (x0 + (col + 0.5) * (x1 - x0) / image.shape[1], y0 + (row + 0.5) * (y1 - y0) / image.shape[0])
        ends = newest_points(client, "/session/plans").reshape(n, per_plan, 2, 3)[:, -1, 1, :2]
        assert np.hypot(ends[:, 0] - peak[0], ends[:, 1] - peak[1]).min() < 0.2, (peak, ends)
        assert "white, thickest" in client.markdown_starting("**colour = energy**")
        assert client.latest("/session/unguided") is None  # off by default

        client.set_gui("Unguided overlay", True)
        assert client.wait(lambda: client.latest("/session/unguided") is not None, 60)
        assert session.worker.wait_idle(120)
        settled(client)
        grey = newest_points(client, "/session/unguided")
        assert grey.shape == newest_points(client, "/session/plans").shape
        assert "grey" in client.markdown_starting("**colour = energy**")
        # From the same noise: with the goal removed the guided fan is the unguided one.
        client.set_gui("Spec", "")
        assert client.wait(lambda: session.view.rows == [], 20) and session.worker.wait_idle(120)
        settled(client)
        guided, grey = newest_points(client, "/session/plans"), newest_points(client, "/session/unguided")
        np.testing.assert_allclose(guided[..., :2], grey[..., :2], atol=1e-4)
        client.set_gui("Unguided overlay", False)
        assert client.wait(lambda: client.latest("/session/unguided") is None, 20)
    finally:
        client.close()
    assert client.wait(lambda: len(app.sessions) == 0, 20)


def test_term_cards_keys_tooltips_and_the_status_line(app):
    client, session = connect(app, set())
    try:
        # Every control the page shows has a tooltip.
        controls = [m for m in client.gui_elements().values() if m["type"] in CONTROL_TYPES]
        assert len(controls) > 15
        assert [m["props"]["label"] for m in controls if not m["props"].get("hint")] == []
        # A term is a card: a folder named by the term with short labels inside.
        client.set_gui("Click sets", "circle")
        assert client.wait(lambda: session.view.mode.value == "circle", 20)
        client.click_floor(4.0, 4.0)
        assert client.wait(lambda: len(gr.obstacles_of(session.view.rows, session.dims)) == 1, 20)

        def has_card(card: str) -> bool:
            try:
                return all(client.gui_uuid(label, folder=card) for label in ("weight", "params", "on", "remove"))
            except KeyError:  # not on the wire yet
                return False

        assert client.wait(lambda: has_card("reach") and has_card("avoid"), 20)
        assert client.gui_value("params", folder="avoid").startswith("circle,cx=4,cy=4")
        # Delete removes the selected obstacle (the one drawn last); the card's remove icon the same.
        first_card = client.gui_uuid("remove", folder="avoid")
        client.trigger(KEYS["remove"].does.capitalize())
        assert client.wait(lambda: gr.obstacles_of(session.view.rows, session.dims) == [], 20)
        client.click_floor(4.0, 4.0)
        assert client.wait(lambda: len(gr.obstacles_of(session.view.rows, session.dims)) == 1, 20)
        assert client.wait(lambda: has_card("avoid") and client.gui_uuid("remove", folder="avoid") != first_card, 20)
        client.press("remove", folder="avoid")
        assert client.wait(lambda: gr.obstacles_of(session.view.rows, session.dims) == [], 20)
        client.set_gui("Click sets", "target")
        # The keys are commands bound to space, S, R and Delete.
        hotkeys = {m["props"]["hotkey"] for m in client.snapshot() if m["type"] == "RegisterCommandMessage"}
        assert {"space", "S", "R", "delete"} <= hotkeys
        assert session.worker.wait_idle(120)
        client.trigger(KEYS["step"].does.capitalize())
        assert client.wait(lambda: session.env_step == 1, 20)
        assert client.wait(lambda: "paused at step 1" in client.markdown_starting("**planner**"), 20)
        client.trigger(KEYS["run_pause"].does.capitalize())  # space: run
        assert client.wait(lambda: session.running, 20)
        run = next(
            m
            for m in client.gui_elements().values()
            if m["type"] == "GuiButtonMessage" and m["props"]["label"] == "Run"
        )
        assert client.wait(lambda: client.gui_elements()[run["uuid"]]["props"]["disabled"], 20)
        assert client.wait(lambda: "x real time" in client.markdown_starting("**planner**"), 30)
        assert "**robot** running" in client.markdown_starting("**planner**")
        client.trigger(KEYS["run_pause"].does.capitalize())  # space again: pause
        assert client.wait(lambda: not session.running, 20)
        assert client.wait(lambda: "paused at step" in client.markdown_starting("**planner**"), 20)
        client.trigger(KEYS["reset"].does.capitalize())
        assert client.wait(lambda: session.env_step == 0, 20)
        client.press("Help")
        assert client.wait(lambda: any(m["type"] == "GuiModalMessage" for m in client.snapshot()), 20)
        assert client.wait(lambda: any("**space**: run / pause" in m for m in client.markdowns()), 20)
    finally:
        client.close()
    assert client.wait(lambda: len(app.sessions) == 0, 20)
