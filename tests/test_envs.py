"""The maze world: walls and obstacles are solid, resets are seeded, bad input is refused."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from dog_core.errors import DogError
from dog_core.shapes import Box, Circle, parse_shape
from dog_core.worlds.maze import PointMazeEnv, get_layout, maze_env_id, parse_layout
from dog_core.worlds.registry import SCENES, get_scene

PENETRATION = 0.05  # most a solid may be entered on impact (measured: 0.022 at 5 m/s)


def push(env: PointMazeEnv, action, steps: int):
    """Apply a constant action; return all observations and whether any contact was reported."""
    obs, wall, obstacle = [], False, False
    for _ in range(steps):
        o, _, _, _, info = env.step(np.asarray(action, dtype=np.float32))
        obs.append(o)
        wall |= info["wall_contact"]
        obstacle |= info["obstacle_contact"]
    return np.array(obs), wall, obstacle


def test_gymnasium_api_and_spaces():
    env = PointMazeEnv("open")
    check_env(env, skip_render_check=True)
    assert env.observation_space.shape == (4,) and env.action_space.shape == (2,)
    assert env.state_dims == ("x", "y", "vx", "vy")
    made = gym.make(maze_env_id("umaze"))
    obs, _ = made.reset(seed=3)
    assert made.observation_space.contains(obs)


def test_wall_stops_the_ball():
    env = PointMazeEnv("open")
    env.reset(options={"start": (3.0, 3.0)})
    obs, wall, _ = push(env, (1.0, 0.0), 300)
    # Free cells of `open` span x in [1, 5]; the wall face is at x = 5.5, the ball's radius is 0.1.
    # MuJoCo's soft contact lets the ball sink in by a few hundredths on impact at full speed.
    assert obs[:, 0].max() < 5.5 - 0.1 + PENETRATION
    assert obs[-1, 0] > 5.3  # it did reach the wall
    assert wall


def test_added_obstacles_stop_the_ball():
    for shape in (Circle(4.0, 3.0, 0.4), Box(3.6, 2.5, 4.2, 3.5)):
        env = PointMazeEnv("open")
        env.reset(options={"start": (2.0, 3.0), "obstacles": [shape]})
        obs, _, hit = push(env, (1.0, 0.0), 300)
        near_face = (4.0 - 0.4) if isinstance(shape, Circle) else 3.6
        assert obs[:, 0].max() < near_face - 0.1 + PENETRATION, shape
        assert hit, shape
        # Without the obstacle the same push goes through to the far wall.
        env.reset(options={"start": (2.0, 3.0), "obstacles": []})
        obs, _, hit = push(env, (1.0, 0.0), 300)
        assert obs[:, 0].max() > 5.3 and not hit


def test_seeded_resets_repeat_exactly():
    a, b = PointMazeEnv("medium"), PointMazeEnv("medium")
    starts_a = [a.reset(seed=s)[0] for s in range(5)]
    starts_b = [b.reset(seed=s)[0] for s in range(5)]
    np.testing.assert_array_equal(np.array(starts_a), np.array(starts_b))
    assert len({tuple(s) for s in starts_a}) == 5
    # Random starts lie near a free cell's centre, with small velocities.
    layout = get_layout("medium")
    for s in starts_a:
        i, j = layout.cell_of(s[0], s[1])
        assert layout.is_free_cell(i, j) and abs(s[0] - i) <= 0.1 and abs(s[1] - j) <= 0.1
    # The same seed and actions give the same trajectory.
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(50, 2))
    a.reset(seed=9)
    b.reset(seed=9)
    for act in actions:
        np.testing.assert_array_equal(a.step(act)[0], b.step(act)[0])


def test_start_state_from_options():
    env = PointMazeEnv("umaze")
    obs, _ = env.reset(options={"start": (1.0, 1.0, 0.5, -0.5)})
    np.testing.assert_allclose(obs, [1.0, 1.0, 0.5, -0.5])
    obs, _ = env.reset(options={"start": (3.0, 3.0)})
    np.testing.assert_allclose(obs, [3.0, 3.0, 0.0, 0.0])


def test_bad_input_is_refused_with_a_clear_message():
    env = PointMazeEnv("umaze")
    with pytest.raises(DogError, match="inside a wall"):
        env.reset(options={"start": (2.0, 1.0)})  # umaze row 2 is wall except column 3
    with pytest.raises(DogError, match="outside the maze"):
        env.reset(options={"obstacles": ["circle,cx=9,cy=9,r=0.5"]})
    with pytest.raises(DogError, match="covers the start"):
        env.reset(options={"start": (1.0, 1.0), "obstacles": ["circle,cx=1,cy=1.1,r=0.3"]})
    assert env.obstacles == ()  # a refused reset changes nothing
    with pytest.raises(DogError, match="unknown reset option"):
        env.reset(options={"goal": (1, 1)})
    with pytest.raises(DogError, match="finite"):
        env.reset(options={"start": (1.0, 1.0)})
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(DogError, match="unknown layout"):
        PointMazeEnv("spiral")
    with pytest.raises(DogError, match="unknown scene"):
        get_scene("maze2d-spiral")


@pytest.mark.parametrize(
    "text, message",
    [
        ("#####\n#OO#\n#####", "row 1 has 4 characters"),
        ("#####\n#OXO#\n#####", "unknown character 'X'"),
        ("#####\n#OOOO\n#####", "border must be all walls"),
        ("#####\n#####\n#####", "no free cell"),
        ("#####\n#O#O#\n#####", "cut off"),
        ("", "empty"),
    ],
)
def test_malformed_layouts(text, message):
    with pytest.raises(DogError, match=message):
        parse_layout(text)


def test_layouts_and_scenes():
    assert {"maze2d-open", "maze2d-umaze", "maze2d-medium", "maze2d-large"} <= set(SCENES)
    open_ = get_layout("open")
    assert open_.shape == (7, 7) and len(open_.free_cells) == 25  # the paper's 5x5 free block
    assert sorted(open_.free_cells)[0] == (1, 1) and sorted(open_.free_cells)[-1] == (5, 5)
    assert get_layout("umaze").shape == (5, 5) and len(get_layout("umaze").free_cells) == 7
    assert get_layout("medium").shape == (8, 8) and get_layout("large").shape == (9, 12)
    scene = get_scene("maze2d-open")
    assert scene.dim_index("vy") == 3
    with pytest.raises(DogError, match="no state dim 'z'"):
        scene.dim_index("z")


def test_shape_specs():
    assert parse_shape("circle,cx=3,cy=3,r=0.7") == Circle(3, 3, 0.7)
    assert parse_shape("box, x0=2, y0=2, x1=3, y1=4") == Box(2, 2, 3, 4)
    assert parse_shape(Circle(1, 2, 0.5).to_spec()) == Circle(1, 2, 0.5)
    for bad, msg in [
        ("triangle,a=1", "unknown shape"),
        ("circle,cx=3,cy=3", "missing r"),
        ("circle,cx=3,cy=3,r=-1", "positive"),
        ("box,x0=3,y0=2,x1=2,y1=4", "x0 < x1"),
        ("circle,cx=a,cy=3,r=1", "not a number"),
        ("circle,cx=1,cy=1,r=1,q=2", "unknown field"),
        ("circle,cx=nan,cy=1,r=1", "non-finite"),
    ]:
        with pytest.raises(DogError, match=msg):
            parse_shape(bad)
    assert Circle(0, 0, 1).distance(2, 0) == pytest.approx(1.0)
    assert Box(0, 0, 2, 2).distance(1, 1) == pytest.approx(-1.0)
    assert Box(0, 0, 2, 2).distance(3, 1) == pytest.approx(1.0)
