"""Goal terms: values and gradients against hand-computed cases; the spec grammar; hostile expressions."""

from __future__ import annotations

import math

import pytest
import torch

from dog_core.errors import DogError
from dog_core.goals import parse_goal

DIMS = ("x", "y", "vx", "vy")


def traj(*points, batch=1):
    """A [batch, H, 4] plan through (x, y) points with zero velocities."""
    t = torch.tensor([[x, y, 0.0, 0.0] for x, y in points], dtype=torch.float32)
    return t.expand(batch, -1, -1).clone().requires_grad_(True)


def test_reach_end_and_any_values_and_gradients():
    tr = traj((1, 1), (2, 2), (3, 1))
    g = parse_goal("reach:x=4,y=4", DIMS)
    e = g.energy(tr)
    assert e.item() == pytest.approx((3 - 4) ** 2 + (1 - 4) ** 2)
    e.sum().backward()
    torch.testing.assert_close(tr.grad[0, -1, :2], torch.tensor([2 * (3 - 4.0), 2 * (1 - 4.0)]))
    assert tr.grad[0, :-1].abs().sum() == 0  # only the end counts
    g_any = parse_goal("reach:x=2,y=2.5,at=any", DIMS)
    assert g_any.energy(traj((1, 1), (2, 2), (3, 1))).item() == pytest.approx(0.25)


def test_partial_leaves_other_dims_free():
    g = parse_goal("partial:x=5", DIMS)
    a, b = traj((1, 1), (5, 1)), traj((1, 1), (5, 4))
    assert g.energy(a).item() == pytest.approx(0.0) and g.energy(b).item() == pytest.approx(0.0)
    assert g.energy(traj((1, 1), (3, 3))).item() == pytest.approx(4.0)


def test_path_length_signs_and_history():
    tr = traj((0, 0), (3, 4), (3, 5))  # lengths 5 + 1
    assert parse_goal("stay_close", DIMS).energy(tr).item() == pytest.approx(6.0, abs=1e-3)
    assert parse_goal("move_far", DIMS).energy(tr).item() == pytest.approx(-6.0, abs=1e-3)
    assert parse_goal("path_length:sign=-1", DIMS).energy(tr).item() == pytest.approx(-6.0, abs=1e-3)
    history = torch.tensor([[0.0, -2.0, 0, 0], [0.0, 0.0, 0, 0]])
    assert parse_goal("stay_close", DIMS).energy(tr, history).item() == pytest.approx(8.0, abs=1e-3)
    tr2 = traj((0, 0), (1, 0))
    parse_goal("stay_close", DIMS).energy(tr2).sum().backward()
    torch.testing.assert_close(tr2.grad[0, 1, :2], torch.tensor([1.0, 0.0]), atol=1e-3, rtol=0)


def test_path_length_every_k_steps_ignores_zig_zags():
    """Moving 1 m per step in x while jumping 1 m in y every other step: 8 m of real progress,
    11.3 m of fine-grained path. At every=4 only the progress counts (and the last step is kept)."""
    steps = [(float(i), float(i % 2)) for i in range(9)]
    fine, coarse = parse_goal("move_far", DIMS), parse_goal("move_far:every=4", DIMS)
    assert fine.energy(traj(*steps)).item() == pytest.approx(-8 * math.sqrt(2), abs=1e-3)
    assert coarse.energy(traj(*steps)).item() == pytest.approx(-8.0, abs=1e-3)
    assert parse_goal("path_length:sign=1,every=3", DIMS).energy(traj(*steps[:8])).item() == pytest.approx(
        2 * math.hypot(3, 1) + math.hypot(1, 1), abs=1e-3
    )  # steps 0, 3, 6 and the last, 7
    assert coarse.to_spec() == "path_length:sign=-1,every=4"
    with pytest.raises(DogError, match="every must be"):
        parse_goal("stay_close:every=0.5", DIMS)


def test_speed_term_reads_the_velocity_dims_past_the_start():
    tr = torch.zeros(1, 3, 4, requires_grad=False)
    tr[0, 0, 2:] = torch.tensor([9.0, 9.0])  # the measured start: not the plan's to change
    tr[0, 1, 2:] = torch.tensor([3.0, 4.0])  # 5 m/s
    tr[0, 2, 2:] = torch.tensor([0.0, 1.0])  # 1 m/s
    tr.requires_grad_(True)
    slow, fast = parse_goal("speed:sign=1", DIMS), parse_goal("speed:sign=-1", DIMS)
    assert slow.energy(tr).item() == pytest.approx(3.0, abs=1e-4)
    assert fast.energy(tr).item() == pytest.approx(-3.0, abs=1e-4)
    slow.energy(tr).sum().backward()
    torch.testing.assert_close(tr.grad[0, 1, 2:], torch.tensor([0.3, 0.4]), atol=1e-4, rtol=0)  # d|v|/dv / 2
    assert tr.grad[0, 0].abs().sum() == 0 and tr.grad[0, :, :2].abs().sum() == 0
    with pytest.raises(DogError, match="speed: sign"):
        parse_goal("speed:sign=2", DIMS)


def test_direction_right_bottom():
    g = parse_goal("direction:dx=1,dy=-1", DIMS)
    tr = traj((3, 3), (4, 2))
    assert g.energy(tr).item() == pytest.approx(-math.sqrt(2), abs=1e-5)
    g.energy(tr).sum().backward()
    torch.testing.assert_close(tr.grad[0, -1, :2], torch.tensor([-1.0, 1.0]) / math.sqrt(2))


def test_direction_averaged_over_the_plan_pulls_on_every_state():
    g = parse_goal("direction:dx=1,dy=-1,at=mean", DIMS)
    assert g.to_spec() == "direction:dx=1,dy=-1,at=mean"
    tr = traj((3, 3), (4, 2), (5, 1))  # progress 0, sqrt2, 2 sqrt2 along (1, -1)/sqrt2
    assert g.energy(tr).item() == pytest.approx(-math.sqrt(2), abs=1e-5)
    g.energy(tr).sum().backward()
    assert (tr.grad[0, 1:, 0] < 0).all() and (tr.grad[0, 1:, 1] > 0).all()  # every later state is pulled


def test_avoid_circle_smooth_and_paper_forms():
    inside = traj((3.2, 3.0))  # 0.2 from the centre of r=0.6: signed distance -0.4
    smooth = parse_goal("avoid:circle,cx=3,cy=3,r=0.6", DIMS)
    assert smooth.energy(inside).item() == pytest.approx((0.1 + 0.4) ** 2, abs=1e-5)
    assert smooth.energy(traj((4.0, 3.0))).item() == 0.0  # 0.4 clear of the edge
    smooth.energy(inside).sum().backward()
    assert inside.grad[0, 0, 0] < 0  # pushes x up, away from the centre
    paper = parse_goal("avoid:circle,cx=3,cy=3,r=0.6,form=paper,w=5", DIMS)
    assert paper.terms[0].weight == 5.0
    assert paper.terms[0].energy(traj((3.2, 3.0))).item() == pytest.approx(-0.2, abs=1e-5)
    assert paper.terms[0].energy(traj((3.7, 3.0))).item() == 0.0


def test_avoid_box_signed_distance():
    g = parse_goal("avoid:box,x0=2,y0=2,x1=3,y1=4", DIMS)
    term = g.terms[0]
    pts = torch.tensor([[2.5, 3.0], [3.5, 3.0], [2.9, 3.0], [4.0, 5.0]])
    torch.testing.assert_close(
        term.signed_distance(pts), torch.tensor([-0.5, 0.5, -0.1, math.sqrt(2)]), atol=1e-5, rtol=0
    )


def test_follow_polyline():
    g = parse_goal("follow:path=0 0|4 0", DIMS)
    assert g.energy(traj((1, 0), (2, 0))).item() == pytest.approx(0.0, abs=1e-6)
    assert g.energy(traj((1, 1), (2, -1))).item() == pytest.approx(1.0, abs=1e-5)
    assert g.energy(traj((6, 0))).item() == pytest.approx(4.0, abs=1e-5)  # past the end: distance to (4, 0)


def test_maximize_minimize():
    tr = traj((0, 0), (1, 0))
    tr.data[0, :, 2] = torch.tensor([1.0, 3.0])
    assert parse_goal("maximize:vx", DIMS).energy(tr).item() == pytest.approx(-2.0)
    assert parse_goal("minimize:vx,w=2", DIMS).energy(tr).item() == pytest.approx(4.0)


def test_above_below_cost_only_past_the_level():
    tr = traj((0, 0), (1, 0))
    tr.data[0, :, 2] = torch.tensor([1.0, 3.0])
    assert parse_goal("above:vx=0.5", DIMS).energy(tr).item() == 0.0  # inside: a guard, not a pull
    assert parse_goal("above:vx=2,w=4", DIMS).energy(tr).item() == pytest.approx(4 * (1.0**2) / 2)
    assert parse_goal("below:vx=2", DIMS).energy(tr).item() == pytest.approx(0.5)
    tr.grad = None
    parse_goal("above:vx=2", DIMS).energy(tr).sum().backward()
    assert tr.grad[0, 0, 2].item() < 0 and tr.grad[0, 1, 2].item() == 0.0  # pushes only the step below
    g = parse_goal("maximize:vx ; above:vx=1.25,w=100", DIMS)
    assert parse_goal(g.to_spec(), DIMS).to_spec() == g.to_spec() == "maximize:vx ; above:vx=1.25,w=100"


def test_hybrid_goal_is_the_weighted_sum_with_named_terms():
    spec = "reach:x=4,y=4 ; avoid:circle,cx=3,cy=3,r=0.6,w=5 ; avoid:box,x0=1,y0=1,x1=2,y1=2"
    g = parse_goal(spec, DIMS)
    assert g.names == ["reach", "avoid", "avoid#2"]
    tr = traj((3.0, 3.2), (3.5, 3.5))
    terms = g.term_energies(tr)
    total = terms["reach"] + 5 * terms["avoid"] + terms["avoid#2"]
    torch.testing.assert_close(g.energy(tr), total)
    assert parse_goal(g.to_spec(), DIMS).to_spec() == g.to_spec()
    assert parse_goal("", DIMS).energy(tr).item() == 0.0


def test_expressions_compute_what_they_say():
    tr = traj((0, 0), (3, 4), (6, 8))
    e = parse_goal("expr:mean(x) - 0.5*y[-1]", DIMS).energy(tr)
    assert e.item() == pytest.approx(3.0 - 4.0)
    length = parse_goal("expr:sum(sqrt(diff(x)**2 + diff(y)**2))", DIMS).energy(tr)
    assert length.item() == pytest.approx(10.0, abs=1e-4)
    assert parse_goal("expr:hypot(x[-1], y[-1]) + max(x[1:]) , w=2", DIMS).terms[0].weight == 2.0
    g = parse_goal("expr:(x[-1] - 2)**2", DIMS)
    g.energy(tr).sum().backward()
    assert tr.grad[0, -1, 0].item() == pytest.approx(8.0)


@pytest.mark.parametrize(
    "text, token",
    [
        ("__import__('os').system('true')", "__import__"),
        ("x.__class__", "x.__class__"),
        ("(lambda: 1)()", "lambda"),
        ("mean(x) ** 1000000", "1000000"),
        ("mean(x) ** y[0]", "y[0]"),
        ("[v for v in x]", "[v for v in x]"),
        ("open('/etc/passwd')", "open"),
        ("mean(x=1)", "mean(x=1)"),
        ("'a' * 10", "'a'"),
        ("z + 1", "z"),
        ("x[a]", "a"),
        ("mean(x) if x else 0", "mean(x) if x else 0"),
        ("x @ y", "x @ y"),
    ],
)
def test_hostile_or_bad_expressions_are_refused_naming_the_token(text, token):
    with pytest.raises(DogError) as info:
        parse_goal(f"expr:{text}", DIMS)
    assert repr(token) in str(info.value) or token in str(info.value)


def test_terms_that_can_never_pass_together_are_refused_naming_both():
    for spec, says in (
        ("above:x=3 ; below:x=2", "x cannot stay above 3 and below 2"),
        ("below:y=1 ; reach:x=1,y=1 ; above:y=2,w=4", "y cannot stay above 2 and below 1"),
        ("partial:x=1 ; partial:x=5,y=2", "cannot end with x at both 1 and 5"),
    ):
        with pytest.raises(DogError, match=says) as info:
            parse_goal(spec, DIMS).check_consistent()
        assert str(info.value).count("'") >= 4  # both terms named
    for fine in (
        "above:x=2 ; below:x=3",
        "partial:x=1 ; partial:x=1.5",
        "partial:x=1 ; partial:y=5",
        "above:x=3 ; below:x=2,w=0",
        "above:x=3 ; above:y=1",
    ):
        parse_goal(fine, DIMS).check_consistent()


def test_expression_errors_at_evaluation_are_clear():
    with pytest.raises(DogError, match="one value per plan step"):
        parse_goal("expr:x * 2", DIMS).energy(traj((0, 0), (1, 1)))
    with pytest.raises(DogError, match="does not parse"):
        parse_goal("expr:mean(x", DIMS)
    with pytest.raises(DogError, match="longer than"):
        parse_goal("expr:" + "+".join(["x[0]"] * 200), DIMS)
    for constant in ("5", "1/0", "pi * 2"):  # nothing to differentiate: the sampler used to crash on it
        with pytest.raises(DogError, match="names no state dim"):
            parse_goal(f"expr:{constant}", DIMS)


@pytest.mark.parametrize(
    "spec, message",
    [
        ("teleport:x=1", "unknown goal term 'teleport'"),
        ("reach:z=1", "lacks"),
        ("reach:x=abc", "not a number"),
        ("reach:", "at least one dim"),
        ("avoid:circle,cx=3,cy=3", "missing r"),
        ("direction:dx=0,dy=0", "non-zero"),
        ("maximize:", "needs a dim"),
        ("above:x=1,y=2", "one dim=level"),
        ("below:z=1", "lacks"),
        ("follow:path=1 2 3", "two numbers"),
        ("reach:x=1,w=inf", "not finite"),
        ("path_length:sign=3", "sign must be"),
        ("direction:dx=1,speed=2", "unknown field 'speed'"),
    ],
)
def test_bad_specs_get_one_clear_error(spec, message):
    with pytest.raises(DogError, match=message):
        parse_goal(spec, DIMS)


# -- success from the goal ------------------------------------------------------------------------
def _episodes(*paths, dims=("x", "y", "vx", "vy")):
    """NaN-padded executed states [E, T+1, D] from xy paths of different lengths."""
    import numpy as np

    t = max(len(p) for p in paths)
    out = np.full((len(paths), t, len(dims)), np.nan)
    for e, p in enumerate(paths):
        out[e, : len(p), :2] = p
        out[e, : len(p), 2:] = 0.0
    return out


def test_each_term_says_how_an_executed_episode_satisfies_it():
    import numpy as np

    dims = ("x", "y", "vx", "vy")
    through = [(3, 3), (4.8, 4.8), (3, 3)]  # passes (5, 5) within 0.5 but ends far
    stops = [(3, 3), (4, 4), (5.1, 5.0)]
    short = [(3, 3), (3.5, 3)]
    st = _episodes(through, stops, short)
    assert parse_goal("reach:x=5,y=5", dims).satisfied(st).tolist() == [True, True, False]  # at some step
    assert parse_goal("reach:x=5,y=5,tol=0.2", dims).satisfied(st).tolist() == [False, True, False]
    assert parse_goal("partial:x=5", dims).satisfied(st).tolist() == [False, True, False]  # at the end
    assert parse_goal("avoid:circle,cx=4,cy=4,r=0.3", dims).satisfied(st).tolist() == [True, False, True]
    heading = _episodes([(3, 3), (4.0, 2.0)], [(3, 3), (3.5, 2.5)], [(3, 3), (5.2, 3.2)])
    # 1.41 m along right-bottom; only 0.71 m; 1.41 m along it but 50 degrees off
    assert parse_goal("direction:dx=1,dy=-1", dims).satisfied(heading).tolist() == [True, False, False]
    up = _episodes([(0, 2)] * 9 + [(0, 0)], [(0, 2)] * 8 + [(0, 0)] * 2)
    assert parse_goal("above:y=1", dims).satisfied(up).tolist() == [True, False]  # 90% of the steps inside
    for measure in ("maximize:x", "speed:sign=1", "follow:path=1 1|2 2", "expr:mean(x)", "path_length:sign=1"):
        assert parse_goal(measure, dims).satisfied(st) is None and not parse_goal(measure, dims).tested
    both = parse_goal("reach:x=5,y=5 ; avoid:circle,cx=4,cy=4,r=0.3 ; maximize:x", dims)
    assert both.satisfied(st).tolist() == [True, False, False] and set(both.term_success(st)) == {"reach", "avoid"}
    assert parse_goal("", dims).satisfied(st) is None
    assert np.isnan(st[2, 2:, 0]).all()  # the short episode's padding is never read as a position


def test_an_episode_arrives_once_every_terminal_term_has_held():
    import numpy as np

    dims = ("x", "y", "vx", "vy")
    arrived = parse_goal("reach:x=1,y=1 ; partial:x=5 ; avoid:circle,cx=3,cy=3,r=1", dims).arrival()
    at = lambda *xy: np.array([[x, y, 0.0, 0.0] for x, y in xy])  # noqa: E731
    assert arrived(at((1, 1), (5, 3))).tolist() == [False, False]  # one term each
    # the reach has held and the partial holds now; the partial held before but not now
    assert arrived(at((5, 1), (1, 1))).tolist() == [True, False]
    assert parse_goal("maximize:x ; avoid:circle,cx=3,cy=3,r=1", dims).arrival() is None


def test_obstacles_become_avoid_terms_once():
    from dog_core.goals.obstacles import with_avoid_terms

    dims = ("x", "y", "vx", "vy")
    box = "box,x0=2.5,y0=1.8,x1=3.5,y1=4.2"
    spec = with_avoid_terms("reach:x=5,y=3", [box, "circle,cx=1,cy=1,r=0.5"], "margin=0.25,w=20", dims)
    goal = parse_goal(spec, dims)
    avoids = [t for t in goal.terms if t.kind == "avoid"]
    assert len(avoids) == 2 and all(t.margin == 0.25 and t.weight == 20 for t in avoids)
    assert with_avoid_terms(spec, [box], "margin=0.25,w=20", dims) == spec  # already avoided: unchanged


def test_a_partial_term_arrives_only_while_it_holds():
    import numpy as np

    dims = ("x", "y", "vx", "vy")
    arrived = parse_goal("partial:x=1 ; reach:x=5,y=5", dims).arrival()
    at = lambda x, y: np.array([[x, y, 0.0, 0.0]])  # noqa: E731
    assert not arrived(at(1, 3))[0]  # partial holds, reach not yet
    assert not arrived(at(5, 5))[0]  # reach now, but the partial no longer holds: its test is the end
    assert arrived(at(1, 3))[0]  # partial holds again, and reach has held
