"""The hopper's scenarios and reward metrics (the paper's "Robotic movement control" panels).

Every scenario starts from the same standing pose (gymnasium's Hopper-v5 reset, episode e with
reset seed `seed * 1000 + e`) and steers the same unconditional planner with one goal:
faster / slower (maximize / minimize vx), higher / lower (maximize / minimize the torso height z).
Faster also carries a stay-up guard (`above:z=1.225`): asked only for speed, the 8,000-step planner
traded its torso height for it until the torso collapsed (8 of 10 episodes fell; with the guard 3
of 20). Every scenario runs with the world's default sampler and agent, as a typed goal does
(faster measured 1.97 m/s only with settings of its own, replanning every 2 steps with vx held:
`--replan-every 2 --held-dims vx`; docs/hopper.md). Higher also asks for speed: asked only for
height, the planner braked (the data's high windows are braking moments) and its torso ended
lower; in this data the taller gaits are the faster ones.
An episode ends when the hopper falls (the env's own health test) or after `max_steps`.
"""

from __future__ import annotations

from dog_core.worlds.base import Scenario, pick_scenarios

STAY_UP_Z = 1.225
"""The torso height (m) the stay-up guard keeps plans above; the env's fall line is 0.7."""
STAY_UP = f"above:z={STAY_UP_Z:g},w=100"

HOPPER_SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("unguided", "", description="the planner's own distribution"),
        Scenario("faster", f"maximize:vx ; {STAY_UP}", description="raise the forward speed, torso kept up"),
        Scenario("slower", "minimize:vx", description="lower the forward speed"),
        Scenario("higher", "maximize:z ; maximize:vx", description="raise the torso, without braking"),
        Scenario("lower", "minimize:z", description="lower the torso"),
    )
}


def get_hopper_scenarios(name: str) -> list[Scenario]:
    """One hopper scenario by name, or all of them for 'all'."""
    return pick_scenarios(HOPPER_SCENARIOS, name)
