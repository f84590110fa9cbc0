"""Goals from words (`dog_core.language`), against a real HTTP server on loopback that speaks the
chat-completions API: what the prompt carries, how answers are read, repaired and refused, and the
one-line errors a user gets. Nothing a model answers is ever run."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from dog_core.errors import DogError
from dog_core.goals import parse_goal
from dog_core.goals.goal import KINDS
from dog_core.language import ChatClient, EndpointConfig, goal_from_text
from dog_core.language import client as client_module
from dog_core.language.grammar import TERMS
from dog_core.worlds.registry import get_world, worlds

MAZE = get_world("maze2d-open")
SECRET = "sk-test-not-a-real-key-0123456789"


class FakeModel:
    """A chat-completions server on 127.0.0.1: each POST pops the next scripted reply, which is an
    answer text, an (HTTP status, body) pair, or ("hang", seconds); every request is kept."""

    def __init__(self, replies):
        self.replies, self.requests = list(replies), []
        owner = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *a):
                pass

            def do_POST(self):
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                owner.requests.append({"path": self.path, "headers": dict(self.headers), "body": body})
                reply = owner.replies.pop(0) if owner.replies else "no more replies"
                if isinstance(reply, tuple) and reply[0] == "hang":
                    time.sleep(reply[1])
                    reply = "too late"
                status, payload = reply if isinstance(reply, tuple) else (200, _completion(reply))
                data = json.dumps(payload).encode()
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                if status == 429:
                    self.send_header("Retry-After", "0")
                self.end_headers()
                self.wfile.write(data)

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/v1"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self):
        self.server.shutdown()
        self.server.server_close()


def _completion(text: str) -> dict:
    return {
        "id": "x",
        "object": "chat.completion",
        "choices": [{"index": 0, "message": {"role": "assistant", "content": text}}],
    }


@pytest.fixture
def fake(monkeypatch):
    made = []
    monkeypatch.setenv("TEST_LLM_KEY", SECRET)
    monkeypatch.setattr(client_module, "BACKOFF_S", 0.01)

    def make(*replies):
        made.append(FakeModel(replies))
        return made[-1]

    yield make
    for f in made:
        f.close()


def ask(server, sentence, world=MAZE, obstacles=(), timeout=10.0):
    client = ChatClient(EndpointConfig(server.url, "test-model", "TEST_LLM_KEY", timeout))
    try:
        return goal_from_text(sentence, world, client, obstacles)
    finally:
        client.close()


def good(spec, why="does it"):
    return json.dumps({"spec": spec, "explanation": why})


def test_a_good_answer_becomes_the_checked_spec_and_the_prompt_carries_the_world(fake):
    server = fake(good("reach:x=5,y=5 ; avoid:circle,cx=3,cy=3,r=0.8,w=20", "top right, round the middle"))
    said = ask(
        server, "go to the top right corner but stay away from the middle", obstacles=("circle,cx=2,cy=4,r=0.4",)
    )
    assert said.spec == "reach:x=5,y=5 ; avoid:circle,cx=3,cy=3,r=0.8,w=20"
    assert (said.explanation, said.rounds, said.model) == ("top right, round the middle", 1, "test-model")
    (req,) = server.requests
    assert req["path"] == "/v1/chat/completions" and req["body"]["model"] == "test-model"
    assert req["headers"]["Authorization"] == f"Bearer {SECRET}"
    system = req["body"]["messages"][0]["content"]
    for dim in MAZE.scene.state_dims:
        assert f"- {dim}:" in system
    for kind in KINDS:
        assert f"- {kind}:" in system or f"- {kind} " in system  # every term kind of the grammar
    assert "circle,cx=2,cy=4,r=0.4" in system  # the obstacles in force
    assert req["body"]["messages"][-1] == {
        "role": "user",
        "content": "go to the top right corner but stay away from the middle",
    }


@pytest.mark.parametrize(
    "answer",
    [
        "Sure! Here is the goal:\n```json\n" + good("partial:x=1") + "\n```\nIt lines the ball up with x = 1.",
        "I would use " + good("partial:x=1") + " for that.",
        "```\npartial:x=1\n```",
        "```partial:x=1```",
        "spec: partial:x=1",
    ],
)
def test_an_answer_in_prose_or_a_code_fence_is_read(fake, answer):
    assert ask(fake(answer), "line up with x = 1").spec == "partial:x=1"


def test_a_python_function_is_refused_and_never_runs(fake, tmp_path):
    marker = tmp_path / "ran"
    code = f"def goal(traj):\n    open({str(marker)!r}, 'w').write('ran')\n    return traj[:, -1, 0].sum()"
    server = fake(code, "```python\n" + code + "\n```", good(f"expr:__import__('os').system('touch {marker}')"))
    with pytest.raises(DogError) as e:
        ask(server, "go right")
    assert "not a goal for maze2d-open after 3 answers" in str(e.value) and "\n" not in str(e.value)
    assert len(server.requests) == 3 and not marker.exists()


def test_a_bad_spec_is_repaired_on_the_second_round_with_the_parsers_error(fake):
    server = fake(good("reach:x=5,q=3"), good("reach:x=5,y=3"))
    said = ask(server, "go to (5, 3)")
    assert (said.spec, said.rounds) == ("reach:x=5,y=3", 2)
    repair = server.requests[1]["body"]["messages"][-1]["content"]
    assert "refused" in repair and "'q'" in repair  # the parser's own error names the unknown dim


def test_a_dim_the_world_lacks_is_a_one_line_error_naming_it(fake):
    server = fake(*[good("maximize:vx ; minimize:altitude")] * 3)
    with pytest.raises(DogError, match="altitude"):
        ask(server, "fly high", world=get_world("hopper"))


def test_the_callers_own_check_and_the_robots_state_reach_the_model(fake):
    def check(spec):
        if "avoid" in spec:
            raise DogError("the obstacle would cover the robot")

    server = fake(good("reach:x=5,y=5 ; avoid:circle,cx=3,cy=3,r=1"), good("reach:x=5,y=5"))
    client = ChatClient(EndpointConfig(server.url, "m", "TEST_LLM_KEY", 10))
    said = goal_from_text("top right", MAZE, client, state={"x": 3.0, "y": 3.0, "vx": 0.0, "vy": 0.0}, check=check)
    client.close()
    assert said.spec == "reach:x=5,y=5" and "cover the robot" in server.requests[1]["body"]["messages"][-1]["content"]
    assert "state now: x=3.00, y=3.00" in server.requests[0]["body"]["messages"][0]["content"]


def test_credentials_in_the_url_never_show(fake):
    server = fake(good("partial:x=1"))
    url = server.url.replace("http://", "http://user:hunter2@")
    client = ChatClient(EndpointConfig(url, "m", timeout_s=5))
    assert "hunter2" not in client.base_url
    client.close()
    with pytest.raises(DogError) as e:
        ChatClient(EndpointConfig("http://user:hunter2@127.0.0.1:9/v1", "m", timeout_s=2)).complete([])
    assert "hunter2" not in str(e.value)


def test_a_target_inside_an_obstacle_goes_back_to_the_model(fake):
    server = fake(good("reach:x=2,y=4"), good("reach:x=1,y=4"))
    said = ask(server, "go to the left", obstacles=("circle,cx=2,cy=4,r=0.5",))
    assert said.spec == "reach:x=1,y=4" and "inside" in server.requests[1]["body"]["messages"][-1]["content"]


def test_a_hang_past_the_timeout_is_a_one_line_error(fake):
    t0 = time.perf_counter()
    with pytest.raises(DogError, match=r"no answer within 0\.5 s"):
        ask(fake(("hang", 3.0)), "go right", timeout=0.5)
    assert time.perf_counter() - t0 < 2.5


def test_http_errors_are_one_line_and_never_show_the_key(fake):
    with pytest.raises(DogError) as e:
        ask(fake((401, {"error": {"message": "bad key"}})), "go right")
    assert "refused the API key (HTTP 401)" in str(e.value) and "$TEST_LLM_KEY" in str(e.value)
    assert SECRET not in str(e.value)
    server = fake(*[(429, {"error": "slow down"})] * 3)
    with pytest.raises(DogError, match=r"rate limited \(HTTP 429\) after 3 tries"):
        ask(server, "go right")
    assert len(server.requests) == 3
    with pytest.raises(DogError, match=r"server error \(HTTP 500\) after 3 tries"):
        ask(fake(*[(500, {"error": "boom"})] * 3), "go right")
    recovered = fake((503, {"error": "busy"}), good("partial:y=2"))
    assert ask(recovered, "go to y = 2").spec == "partial:y=2" and len(recovered.requests) == 2


def test_no_endpoint_or_no_server_is_a_one_line_error(monkeypatch):
    monkeypatch.delenv("OPENAI_BASE_URL", raising=False)
    with pytest.raises(DogError, match="no language model endpoint configured"):
        ChatClient(EndpointConfig(None, "m"))
    with pytest.raises(DogError, match="cannot connect"):
        ChatClient(EndpointConfig("http://127.0.0.1:9/v1", "m", timeout_s=2)).complete(
            [{"role": "user", "content": "x"}]
        )


def test_every_worlds_examples_parse_and_every_kind_is_taught():
    assert set(TERMS) == set(KINDS)
    for world in worlds().values():
        sheet = world.language()
        assert tuple(d.name for d in sheet.dims) == world.scene.state_dims
        for _, spec, _ in sheet.examples:
            parse_goal(spec, world.scene.state_dims)
            world.check_goal(spec, ())


def test_the_goal_command_prints_the_spec_last_and_writes_json(fake, tmp_path):
    server = fake(good("minimize:vx", "slow down"), (401, {"error": "no"}))
    env = {"TEST_LLM_KEY": SECRET, "PATH": "/usr/bin:/bin"}
    out = tmp_path / "g.json"
    cmd = [
        sys.executable,
        "-m",
        "dog_core",
        "goal",
        "--scene",
        "hopper",
        "--text",
        "hop slowly",
        "--base-url",
        server.url,
    ]
    cmd += ["--model", "test-model", "--api-key-env", "TEST_LLM_KEY", "--json", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "minimize:vx"
    assert json.loads(out.read_text()) == {
        "text": "hop slowly",
        "spec": "minimize:vx",
        "explanation": "slow down",
        "rounds": 1,
        "model": "test-model",
        "scene": "hopper",
        "obstacles": [],
    }
    r = subprocess.run(cmd[:-2], capture_output=True, text=True, timeout=120, env=env)
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "HTTP 401" in r.stderr
    assert SECRET not in r.stdout + r.stderr


def test_evaluate_text_runs_the_spec_it_was_given_and_records_it(fake, tmp_path):
    server = fake(good("reach:x=4,y=3", "go right"))
    out = tmp_path / "e.json"
    cmd = [sys.executable, "-m", "dog_core", "evaluate", "--text", "go right a little", "--base-url", server.url]
    cmd += [
        "--model",
        "m",
        "--episodes",
        "1",
        "--max-steps",
        "24",
        "--samples",
        "2",
        "--steps",
        "2",
        "--json",
        str(out),
    ]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    report = json.loads(out.read_text())
    assert report["goal_from_text"]["spec"] == "reach:x=4,y=3"
    assert report["scenarios"]["custom"]["guided"]["goal"] == "reach:x=4,y=3"
    both = subprocess.run(cmd + ["--goal", "partial:x=1"], capture_output=True, text=True, timeout=120)
    assert both.returncode == 2 and "--text and --goal exclude each other" in both.stderr


def test_the_text_to_goal_benchmark_scores_specs_and_runs_the_maze_goal(fake, tmp_path):
    server = fake(good("reach:x=5,y=5", "top right"), good("minimize:vx", "slower: not what was asked"))
    out = tmp_path / "b.json"
    script = [sys.executable, "benchmarks/text_to_goal.py", "--tiny", "--base-url", server.url, "--model", "m"]
    r = subprocess.run(script + ["--json", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = json.loads(out.read_text())["rows"]
    assert [(row["spec"], row["check"]) for row in rows] == [("reach:x=5,y=5", True), ("minimize:vx", False)]
    assert 0.0 <= rows[0]["executed"] <= 1.0 and rows[1]["executed"] is None  # the maze goal ran
    assert "1 of 2 specs pass their check (50%)" in r.stdout
