"""How the playground draws a plan distribution (playground/plan_fan.py), without a server: rank
fading, the best plans, the endpoint density's placement, and the term cards' titles."""

from __future__ import annotations

import numpy as np

from playground import goal_rows as gr
from playground.plan_fan import FAN_STYLE, best_plans, endpoint_density, fan_colors, rank_opacity
from playground.views.maze_goal import card_names


def test_plans_fade_by_rank_and_invalid_plans_rank_last():
    energy = np.array([3.0, np.inf, 1.0, 2.0, np.nan])
    alpha = rank_opacity(energy)
    assert alpha[2] == 1.0 and alpha[2] > alpha[3] > alpha[0] > alpha[1] > alpha[4] == FAN_STYLE.faint
    assert list(best_plans(energy)) == [2, 3, 0]  # the valid ones, best first
    rgb = fan_colors(energy, (0, 0, 0))
    assert rgb[2].sum() > rgb[0].sum() and rgb[4].max() <= 255 * FAN_STYLE.faint + 1  # faded towards black


def test_the_endpoint_density_is_where_the_plans_end_and_empty_elsewhere():
    bounds = (-0.5, -0.5, 5.5, 3.5)  # wider than tall: rows are y, columns x
    ends = np.array([[4.0, 1.0]] * 10 + [[0.0, 3.0]])
    image = endpoint_density(ends, bounds)
    rows, cols = image.shape[:2]
    assert cols == FAN_STYLE.density_px and rows < cols
    row, col = np.unravel_index(np.argmax(image[..., 3]), (rows, cols))
    x, y = -0.5 + (col + 0.5) * 6.0 / cols, -0.5 + (row + 0.5) * 4.0 / rows
    assert np.hypot(x - 4.0, y - 1.0) < 0.1
    lone = image[int((3.0 + 0.5) / 4.0 * rows), int(0.5 / 6.0 * cols), 3]
    assert 0 < lone < image[row, col, 3]  # a single endpoint shows, fainter than the crowd
    assert image[int(0.5 / 4.0 * rows), int(1.0 / 6.0 * cols), 3] == 0  # (0.5, 0): no plan ends near


def test_term_cards_are_titled_by_kind_numbered_where_one_repeats():
    rows = gr.rows_from_spec(
        "reach:x=5,y=5 ; avoid:circle,cx=4,cy=4,r=0.6 ; avoid:circle,cx=2,cy=2,r=0.3", ("x", "y", "vx", "vy")
    )
    assert card_names(rows) == ["reach", "avoid 1", "avoid 2"]
    assert gr.obstacles_of(gr.without_obstacle(rows, 0), ("x", "y"))[0].cx == 2
