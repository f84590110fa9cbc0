"""MJCF text for a point mass in a maze, generated from a layout and extra obstacles.

Physics follows D4RL's maze2d (d4rl/pointmaze/maze_model.py, `point_maze`), as far as its source
establishes it:
- timestep 0.01 s, Euler integrator, zero gravity; frame skip 1 (one env step = one mj_step);
- the particle is a sphere of radius 0.1 with density 1000, so its mass is
  4/3 * pi * 0.1^3 * 1000 = 4.19 kg (D4RL sets no mass; MuJoCo infers it from the geom);
- two slide joints x and y with damping 1; two motors with gear 100 and ctrlrange [-1, 1];
- geoms: friction .5 .1 .1, margin 0.002, condim 1 (frictionless normal contact);
- walls are boxes of half-size (0.5, 0.5, 0.2) on the cells marked '#'.
Differences, on purpose: wall cell (i, j) sits at world (i, j) and the particle's body at the
origin, so the observation is the particle's world position and cell centres are integers
(D4RL offsets the body by (1.2, 1.2) and the walls by (1, 1)). The floor is visual only
(contype 0): with zero gravity and slide joints a floor contact changes nothing but costs time.
Extra obstacles are solid: circles as upright cylinders, boxes as boxes, height 0.2 like walls.
"""

from __future__ import annotations

from collections.abc import Sequence

from dog_core.shapes import Box, Circle, Shape
from dog_core.worlds.maze.layouts import MazeLayout

PARTICLE_RADIUS = 0.1
WALL_HALF_HEIGHT = 0.2


def obstacle_geom_name(k: int) -> str:
    return f"obstacle_{k}"


def build_maze_mjcf(layout: MazeLayout, obstacles: Sequence[Shape] = ()) -> str:
    """The MJCF document for `layout` with `obstacles` added as solid geoms."""
    rows, cols = layout.shape
    walls = []
    for i, j in zip(*layout.walls.nonzero()):
        walls.append(
            f'    <geom name="wall_{i}_{j}" type="box" material="wall" pos="{i} {j} 0" '
            f'size="0.5 0.5 {WALL_HALF_HEIGHT}" contype="2" conaffinity="1"/>'
        )
    extra = []
    for k, shape in enumerate(obstacles):
        name = obstacle_geom_name(k)
        if isinstance(shape, Circle):
            extra.append(
                f'    <geom name="{name}" type="cylinder" material="obstacle" '
                f'pos="{shape.cx} {shape.cy} 0" size="{shape.r} {WALL_HALF_HEIGHT}" '
                'contype="2" conaffinity="1"/>'
            )
        elif isinstance(shape, Box):
            cx, cy = (shape.x0 + shape.x1) / 2, (shape.y0 + shape.y1) / 2
            hx, hy = (shape.x1 - shape.x0) / 2, (shape.y1 - shape.y0) / 2
            extra.append(
                f'    <geom name="{name}" type="box" material="obstacle" pos="{cx} {cy} 0" '
                f'size="{hx} {hy} {WALL_HALF_HEIGHT}" contype="2" conaffinity="1"/>'
            )
        else:  # pragma: no cover - Shape is a closed union
            raise TypeError(f"not a shape: {shape!r}")
    cx, cy = (rows - 1) / 2, (cols - 1) / 2
    return f"""<mujoco model="point_maze_{layout.name}">
  <compiler inertiafromgeom="true" angle="radian" coordinate="local"/>
  <option timestep="0.01" gravity="0 0 0" integrator="Euler"/>
  <default>
    <joint damping="1" limited="false"/>
    <geom friction=".5 .1 .1" density="1000" margin="0.002" condim="1" contype="2" conaffinity="1"/>
  </default>
  <asset>
    <texture name="floor" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3" width="100" height="100"/>
    <material name="floor" texture="floor" texrepeat="{rows} {cols}"/>
    <material name="wall" rgba=".7 .5 .3 1"/>
    <material name="obstacle" rgba=".8 .2 .2 1"/>
  </asset>
  <worldbody>
    <light pos="{cx} {cy} 10" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" material="floor" pos="{cx} {cy} -{PARTICLE_RADIUS}" size="{rows / 2} {cols / 2} 0.1" contype="0" conaffinity="0"/>
{chr(10).join(walls)}
{chr(10).join(extra)}
    <body name="particle" pos="0 0 0">
      <geom name="particle_geom" type="sphere" size="{PARTICLE_RADIUS}" rgba="0.1 0.4 0.9 1" contype="1" conaffinity="1"/>
      <joint name="ball_x" type="slide" pos="0 0 0" axis="1 0 0"/>
      <joint name="ball_y" type="slide" pos="0 0 0" axis="0 1 0"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="ball_x" ctrlrange="-1 1" ctrllimited="true" gear="100"/>
    <motor joint="ball_y" ctrlrange="-1 1" ctrllimited="true" gear="100"/>
  </actuator>
</mujoco>
"""
