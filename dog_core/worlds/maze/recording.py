"""What a recording shows of the maze: its floor and walls, the ball and its trail, plans as xy strips."""

from __future__ import annotations

import mujoco
import numpy as np

from dog_core.recording import energy_colors

WORLD_Z = 0.0


def world_boxes(model: mujoco.MjModel, prefix: str) -> tuple[np.ndarray, np.ndarray]:
    """Centres and half sizes of the model's box geoms named `prefix*`."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    centres, halves = [], []
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if name.startswith(prefix) and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            centres.append(data.geom_xpos[g].copy())
            halves.append(model.geom_size[g].copy())
    return np.array(centres, np.float32).reshape(-1, 3), np.array(halves, np.float32).reshape(-1, 3)


class MazeRecordingView:
    """`RecordingView` of a maze layout. `trail_every`: env steps between re-logs of an episode's
    growing trail (its data grows with the square of the episode length: batch evaluations use 10)."""

    def __init__(self, model: mujoco.MjModel, bounds: tuple[float, float, float, float], trail_every: int = 1):
        self.model, self.bounds = model, bounds
        self.trail_every = max(1, int(trail_every))
        self._trails: dict[str, list[tuple[float, float]]] = {}

    def log_static(self, rec) -> None:
        import rerun as rr

        x0, y0, x1, y1 = self.bounds
        rec.log(
            "world/floor",
            rr.Boxes3D(
                centers=[((x0 + x1) / 2, (y0 + y1) / 2, -0.11)],
                half_sizes=[((x1 - x0) / 2, (y1 - y0) / 2, 0.01)],
                colors=[(60, 80, 100)],
                fill_mode="solid",
            ),
            static=True,
        )
        centres, halves = world_boxes(self.model, "wall_")
        rec.log(
            "world/walls",
            rr.Boxes3D(centers=centres, half_sizes=halves, colors=[(178, 128, 77)], fill_mode="solid"),
            static=True,
        )

    def log_state(self, rec, episode: str, state: np.ndarray) -> None:
        import rerun as rr

        x, y = float(state[0]), float(state[1])
        trail = self._trails.setdefault(episode, [])
        trail.append((x, y))
        rec.log(f"world/{episode}/agent", rr.Points3D([(x, y, WORLD_Z)], radii=0.1, colors=[(30, 100, 230)]))
        if len(trail) >= 2 and (len(trail) - 1) % self.trail_every == 0:
            self._log_trail(rec, episode, trail)
        rec.log(f"speed/{episode}", rr.Scalars(float(np.hypot(state[2], state[3]))))

    def _log_trail(self, rec, episode: str, trail: list[tuple[float, float]]) -> None:
        import rerun as rr

        pts = np.c_[np.array(trail, np.float32), np.full(len(trail), WORLD_Z + 0.01, np.float32)]
        rec.log(f"world/{episode}/trail", rr.LineStrips3D([pts], radii=0.015, colors=[(90, 170, 255)]))

    def log_plans(self, rec, episode: str, plans: np.ndarray, energy: np.ndarray, chosen: int) -> None:
        import rerun as rr

        xy = np.asarray(plans[..., :2], np.float32)
        strips = np.concatenate([xy, np.full((*xy.shape[:2], 1), WORLD_Z + 0.02, np.float32)], axis=-1)
        rec.log(
            f"world/{episode}/plans",
            rr.LineStrips3D(np.ascontiguousarray(strips, np.float32), radii=0.006, colors=energy_colors(energy)),
        )
        rec.log(
            f"world/{episode}/chosen",
            rr.LineStrips3D([strips[chosen] + np.float32([0, 0, 0.005])], radii=0.02, colors=[(255, 255, 255)]),
        )

    def new_episode(self, episode: str) -> None:
        self._trails.pop(episode, None)

    def end_episode(self, rec, episode: str) -> None:
        trail = self._trails.get(episode, [])
        if len(trail) >= 2:
            self._log_trail(rec, episode, trail)
