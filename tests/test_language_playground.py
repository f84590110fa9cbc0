"""The page's "Describe the goal" box, over viser's websocket against a loopback chat-completions
server: the answer becomes the tab's goal (spec field, term rows, the plan), the sentence and spec
are recorded, and a refused answer or an HTTP error is a notification with the tab still planning."""

from __future__ import annotations

import pytest
from test_language import FakeModel, good
from test_playground_server import connect
from viser_client import free_port

from playground.app import Playground, PlaygroundConfig


@pytest.fixture(scope="module")
def fake():
    code = "def goal(traj):\n    return traj.sum()"
    server = FakeModel(
        [good("reach:x=4,y=1 ; avoid:circle,cx=3,cy=2,r=0.4,w=20", "bottom right, round the circle"), code, code, code]
        + [(401, {"error": "no"})]
        + [good("reach:x=1,y=1 ; avoid:circle,cx=3,cy=3,r=0.5", "over the robot"), good("reach:x=1,y=1", "bottom left")]
    )
    yield server
    server.close()


@pytest.fixture(scope="module")
def app(tmp_path_factory, fake):
    out = tmp_path_factory.mktemp("language")
    config = PlaygroundConfig(
        port=free_port(), rollouts_dir=str(out / "rollouts"), llm_base_url=fake.url, llm_model="m"
    )
    playground = Playground(config)
    yield playground
    playground.stop()


def test_a_sentence_becomes_the_tabs_goal_and_a_refusal_keeps_it(app, fake):
    client, session = connect(app, set())
    logged = []
    event = session.recording.event
    session.recording.event = lambda step, text, level="INFO": (logged.append(text), event(step, text, level))
    try:
        client.set_gui("Sentence", "go to the bottom right, around a small circle")
        client.press("Ask the model")
        spec = "reach:x=4,y=1 ; avoid:circle,cx=3,cy=2,r=0.4,w=20"
        assert client.wait(lambda: session.goal_spec() == spec, 60), session.goal_spec()
        assert client.wait(lambda: client.gui_value("Spec") == spec, 20)
        assert client.wait(
            lambda: ("Goal from text", f"{spec}: bottom right, round the circle") in client.notifications(), 20
        )
        assert any("go to the bottom right" in t and spec in t for t in logged)
        # The answer's avoid term is a drawn obstacle now, which the next question is told of.
        assert "circle,cx=3,cy=2,r=0.4" in str(session.view.obstacles()[0].to_spec())
        assert session.worker.wait_idle(60)
        # A Python function for an answer, three times: refused, nothing changes, the tab plans on.
        client.set_gui("Sentence", "write me a function")
        client.press("Ask the model")
        assert client.wait(lambda: any(t == "Error" and "not a goal for" in m for t, m in client.notifications()), 60)
        assert session.goal_spec() == spec
        # An HTTP error: one notification, and the box works again afterwards (not stuck busy).
        client.press("Ask the model")
        assert client.wait(lambda: any("HTTP 401" in m for _, m in client.notifications()), 60)
        assert client.wait(lambda: not session.ask_button.disabled, 10) and session.ask_button.label == "Ask the model"
        # With an obstacle drawn: the model is told of it, an answer with an obstacle over the robot
        # goes back, and the drawn obstacle stays in the goal the answer becomes.
        drawn = "avoid:circle,cx=3,cy=2,r=0.4,w=20"
        assert drawn in session.goal_spec()
        client.press("Ask the model")
        assert client.wait(lambda: session.goal_spec() == f"{drawn} ; reach:x=1,y=1", 60), session.goal_spec()
        assert "circle,cx=3,cy=2,r=0.4" in fake.requests[5]["body"]["messages"][0]["content"]
        assert "cover the robot" in fake.requests[6]["body"]["messages"][-1]["content"]
        assert session.worker.wait_idle(60)
        client.click_floor(2.0, 4.0)
        assert client.wait(lambda: "reach:x=2" in session.goal_spec(), 20) and session.worker.wait_idle(60)
        assert len(fake.requests) == 7 and all(r["path"] == "/v1/chat/completions" for r in fake.requests)
    finally:
        client.close()


def test_the_hopper_tab_runs_a_goal_its_sliders_cannot_show_until_a_slider_moves(tmp_path):
    server = FakeModel([good("expr:(mean(vx) - 1)**2", "about 1 m/s")])
    config = PlaygroundConfig(
        port=free_port(), scene="hopper", rollouts_dir=str(tmp_path), llm_base_url=server.url, llm_model="m"
    )
    playground = Playground(config)
    try:
        client, session = connect(playground, set())
        try:
            client.set_gui("Sentence", "hop at about one metre per second")
            client.press("Ask the model")
            assert client.wait(lambda: session.goal_spec() == "expr:(mean(vx) - 1)**2", 60), session.goal_spec()
            assert client.wait(lambda: "expr:(mean(vx) - 1)**2" in "".join(client.markdowns()), 20)
            assert session.worker.wait_idle(60)
            client.set_gui("Speed weight", -0.5)
            assert client.wait(lambda: session.goal_spec().startswith("minimize:vx,w=0.5"), 20), session.goal_spec()
        finally:
            client.close()
    finally:
        playground.stop()
        server.close()
