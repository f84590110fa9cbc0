"""D4RL's maze2d protocol: its starts and goals, its sparse return and normalisation, the command's
refusals, and that DOG, steered only by a reach term, scores above its own unguided planner."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from cli_runner import run_dog

from dog_core.errors import DogError
from dog_core.worlds.maze.d4rl import REFERENCE_RETURNS, draw_episodes, normalised, sparse_returns
from dog_core.worlds.maze.env import RESET_POS_NOISE
from dog_core.worlds.registry import get_world

UMAZE = get_world("maze2d-umaze")


def test_the_goal_is_the_layouts_g_cell_and_starts_are_drawn_as_d4rl_resets():
    for name, goal in (("maze2d-umaze", (1, 1)), ("maze2d-medium", (6, 6)), ("maze2d-large", (7, 9))):
        assert get_world(name).layout.goal_cells == (goal,)
    single = draw_episodes(UMAZE.layout, 40, seed=3, multi=False)
    assert (single.targets == np.array([1.0, 1.0])).all()
    assert np.array_equal(single.starts, draw_episodes(UMAZE.layout, 40, seed=3, multi=False).starts)
    cells = {tuple(np.rint(s[:2]).astype(int)) for s in single.starts}
    assert cells <= set(UMAZE.layout.free_cells) and len(cells) >= 5, "starts cover the maze's free cells"
    assert np.abs(single.starts[:, :2] - np.rint(single.starts[:, :2])).max() <= RESET_POS_NOISE
    assert np.abs(single.starts[:, 2:]).max() > 0, "D4RL's reset adds velocity noise"
    multi = draw_episodes(UMAZE.layout, 40, seed=3, multi=True)
    targets = {tuple(np.rint(t).astype(int)) for t in multi.targets}
    assert targets <= set(UMAZE.layout.free_cells) and len(targets) >= 4
    assert np.abs(multi.targets - np.rint(multi.targets)).max() <= RESET_POS_NOISE
    with pytest.raises(DogError, match="no goal cell"):
        draw_episodes(get_world("maze2d-open").layout, 2, seed=0, multi=False)


def test_the_sparse_return_counts_steps_within_half_a_metre_and_normalises_with_d4rls_references():
    states = np.full((2, 6, 4), np.nan)
    states[0, :, :2] = [[0, 0], [1, 1], [1.3, 1], [1.6, 1], [1, 1.49], [5, 5]]  # step 0 never counts
    states[1, :3, :2] = [[1, 1], [1, 1], [1, 1]]  # ended early: NaN steps never count
    r = sparse_returns(states, np.array([[1.0, 1.0], [1.0, 1.0]]), steps=5)
    assert r.tolist() == [3.0, 2.0]
    lo, hi = REFERENCE_RETURNS["umaze"]
    assert normalised(np.array([lo, hi]), "umaze") == pytest.approx([0.0, 100.0])


@pytest.mark.parametrize(
    ("scene", "flags", "needle"),
    [
        ("hopper", [], "is not a D4RL maze2d layout"),
        ("maze2d-open", [], "has no D4RL reference returns"),
        ("maze2d-umaze", ["--goal", "reach:x=1,y=1"], "--goal: not for --protocol"),
        ("maze2d-umaze", ["--suite", "random"], "exclude each other"),
    ],
)
def test_the_protocol_refuses_what_it_cannot_run_in_one_line(scene, flags, needle):
    out = run_dog("evaluate", "--scene", scene, "--protocol", "d4rl", *flags)
    assert out.returncode == 2 and needle in out.stderr and len(out.stderr.strip().splitlines()) == 1


@pytest.mark.skipif(not (UMAZE.scene.checkpoint_dir / "planner.json").exists(), reason="no shipped U-Maze model")
def test_guided_by_reach_alone_dog_scores_above_its_unguided_planner(tmp_path):
    from dog_core.models.executor import load_executor
    from dog_core.planning.planner import DiffusionPlanner

    d = UMAZE.scene.checkpoint_dir
    planner, executor = DiffusionPlanner.load(d), load_executor(d)
    settings = replace(UMAZE.sampler_defaults(), samples=4)
    config = UMAZE.agent_defaults()
    guided = UMAZE.run_d4rl_protocol(planner, executor, 8, settings, config, seed=0, multi=False)
    unguided = UMAZE.run_d4rl_protocol(planner, executor, 8, replace(settings, scale=0.0), config, 0, False)
    assert guided.rollout.states.shape[1] == UMAZE.scene.max_episode_steps + 1, "no end on arrival"
    assert guided.scores.mean() > unguided.scores.mean() + 30
    out = tmp_path / "d4rl.json"
    args = ["--episodes", "2", "--samples", "4", "--json", str(out), "--plot", str(tmp_path / "low.png")]
    assert run_dog("evaluate", "--scene", "maze2d-umaze", "--protocol", "d4rl-multi", *args).returncode == 0
    m = json.loads(out.read_text())
    assert m["protocol"] == "d4rl-multi" and len(m["per_episode"]["score"]) == 2
    assert m["diffuser_published"][0] == pytest.approx(128.9)
    assert (tmp_path / "low.png").stat().st_size > 0


def test_reach_in_a_maze_with_inner_walls_measures_the_way_round_them():
    import torch

    from dog_core.goals import parse_goal
    from dog_core.worlds.maze.geodesic import reach_through_maze

    medium = get_world("maze2d-medium").layout
    dims = ("x", "y", "vx", "vy")
    goal = parse_goal("reach:x=6,y=6 ; speed:sign=1", dims)
    grounded = reach_through_maze(goal, medium)
    # (4.3, 4.3) lies 2.4 m from (6, 6) in a straight line, through the wall cell (5, 5); round it
    # by (4, 6) and (5, 6) it is about 3.1 m, and the way down its gradient leads towards (4, 6)
    traj = torch.tensor([[[4.3, 4.3, 0.0, 0.0]]], requires_grad=True)
    straight, through = goal.terms[0].energy(traj).item(), grounded.terms[0].energy(traj).item()
    assert straight == pytest.approx(2.4**2, abs=0.05) and through == pytest.approx(3.1**2, abs=0.4)
    (grad,) = torch.autograd.grad(grounded.terms[0].energy(traj).sum(), traj)
    assert -grad[0, 0, 1] > abs(grad[0, 0, 0]), "downhill is along the corridor (+y), not into the wall (+x)"
    # in the open, and on the open maze, it is the straight line; other terms are untouched
    near = torch.tensor([[[5.0, 6.0, 0.0, 0.0]]])
    assert grounded.terms[0].energy(near).item() == pytest.approx(1.0, abs=0.02)
    assert grounded.terms[1] is goal.terms[1]
    assert reach_through_maze(goal, get_world("maze2d-open").layout) is goal
    # success is still the straight-line test
    states = np.array([[[6.2, 6.1, 0.0, 0.0]]])
    assert bool(grounded.satisfied(states)[0])


def test_reach_in_a_maze_passes_over_plans_through_its_walls_and_leads_out_of_them():
    """On D4RL's Large maze plans that cut through a wall pressed the ball into its corner for the
    rest of the episode: the grounded reach excludes them when choosing which plan to follow, and
    its field climbs inside a wall, so guidance pushes a plan step back out."""
    import torch

    from dog_core.goals import parse_goal
    from dog_core.worlds.maze.geodesic import IN_WALL_SLOPE, WALL_CHECK_STEPS, maze_distance, reach_through_maze

    medium = get_world("maze2d-medium").layout
    dims = ("x", "y", "vx", "vy")
    grounded = reach_through_maze(parse_goal("reach:x=6,y=6", dims), medium)

    def plan(*points):
        return torch.tensor([[[x, y, 0.0, 0.0] for x, y in points]])

    # (4, 5) -> (6, 5): through the wall cell (5, 5) only between the two points
    through = plan((4.0, 5.0), (6.0, 5.0))
    around = plan((4.0, 5.0), (4.0, 6.0), (5.0, 6.0), (6.0, 6.0), (6.0, 5.0))  # by free cells
    grazing = plan((4.0, 5.0), (4.45, 5.0))  # within the ball's radius of the wall, not in it
    assert [medium.walls[5, 5], medium.walls[4, 6], medium.walls[5, 6], medium.walls[6, 6]] == [1, 0, 0, 0]
    assert grounded.excludes(through).tolist() == [True]
    assert grounded.excludes(around).tolist() == [False] and grounded.excludes(grazing).tolist() == [False]
    assert not parse_goal("reach:x=6,y=6", dims).excludes(through).any()  # a straight-line reach excludes nothing
    # only the plan's first WALL_CHECK_STEPS steps count: a crossing further on is replanned first
    later = plan(*[(4.0, 5.0)] * (WALL_CHECK_STEPS + 1), (6.0, 5.0))
    sooner = plan(*[(4.0, 5.0)] * WALL_CHECK_STEPS, (6.0, 5.0))
    assert grounded.excludes(later).tolist() == [False] and grounded.excludes(sooner).tolist() == [True]
    # inside the wall the field climbs IN_WALL_SLOPE metres per metre from the nearest free point:
    # (5, 5.2) lies 0.4 m inside from (5, 5.6), where the ball fits beside the wall, and downhill is out (+y)
    grid = maze_distance(medium.to_text(), medium.name)
    field = grid.field(6.0, 6.0)
    x, y = torch.tensor([5.0, 5.0], requires_grad=True), torch.tensor([5.2, 5.6], requires_grad=True)
    inside, free = grid.lookup(field, x, y)
    assert inside.item() == pytest.approx(free.item() + IN_WALL_SLOPE * 0.4, abs=0.02)
    (gy,) = torch.autograd.grad(inside, y)
    assert gy[0].item() < -0.9 * IN_WALL_SLOPE
