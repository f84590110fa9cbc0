"""What draws each world in the playground: one view per `DrawSpec.view`, chosen by name.

A `Session` (playground/session.py) knows no world: it owns one view object and asks it for
everything that differs between worlds. A view is built as `View(session)` after the session's
own state exists, and provides:

- `label` (the page title), `preview` (a cheap first sampler for a new goal, or None) and
  `plot_every` (env steps between plot updates);
- `draw_world(scene, world)` and `frame_camera(camera, world)` (static methods): the static world
  drawn into one tab's scene (each tab picks its own scene), and a camera that frames it (the
  server's initial camera, or a tab's after a switch);
- `sampler_defaults()`: the Sampler panel's initial values;
- `build_goal_controls()`, `build_sampler_controls()`, `build_run_controls()`: its GUI, into the
  session's client, before, inside and after the session's own Sampler / Run folders;
- `goal()`, `goal_spec()`, `obstacles()` (solid ones, for the episodes and the recordings),
  `agent_overrides()` (AgentConfig fields its controls set);
- `episodes(state, obstacles)`: a 1-episode batch, from the world's start (state None) or from
  the state the agent is in (solid obstacles changed mid-run);
- `anchor()` (read under the session's lock when a plan starts: what its drawing is placed from),
  `draw_static()`, `draw_goal()` (on every goal or setting change), `draw_plan(plan, anchor)`
  (returns the status line), `draw_state(terminated)` (after every env step), `plot(t)` (its plots at the times t);
- `draw_unguided(plan, anchor)` (the unguided fan from the same noise, in grey; `None` removes
  it) and `legend(plan, unguided)` (the markdown that says what the fan's colours mean);
- `draw_denoising(guided, unguided, energy, anchor)`: one reverse step's x_t [N, H, D] of the
  guided and the unguided sample side by side, its fan hidden meanwhile (`None`: back to the fan);
- `draw_replay(state, anchor, trail_states, trail_anchors)` and `end_replay()`: a recorded moment
  of a rollout in the scene, and back to the live one;
- optionally `remove_selected()` (the Delete key; a view without obstacles leaves it out) and
  `help_lines` (extra lines for the help);
- `stop(terminated)`: why a rollout ends here, as (reason, notification colour), or None (the
  session itself ends it on arrival, when the goal's terminal terms hold);
- `on_reset()`: back at the start state.

A preset sets a goal and nothing else: every goal runs with the world's default sampler and agent.
"""

from __future__ import annotations

from playground.views.door import DoorView
from playground.views.hopper import HopperView
from playground.views.maze import MazeView

VIEWS = {"maze": MazeView, "hopper": HopperView, "door": DoorView}
"""`DrawSpec.view` -> the class that draws that world."""


def view_for(world) -> type:
    """The view class that draws `world` (a `DogError`-free lookup: every registered world names one)."""
    return VIEWS[world.draw.view]
