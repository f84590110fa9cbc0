"""What a recording shows of the hopper: the body as capsule segments every step, the chosen plan as
ghost poses and every plan's torso path at each replan, speed and height as plots."""

from __future__ import annotations

import mujoco
import numpy as np

from dog_core.recording import energy_colors
from dog_core.worlds.locomotion.env import VX, Z
from dog_core.worlds.locomotion.pose import HopperPoser, integrate_x

FLOOR = ((29.0, 0.0, -0.01), (31.0, 1.0, 0.01))
"""Centre and half size of the recorded floor: 60 m of track from x = -2."""


class HopperRecordingView:
    """`RecordingView` of Hopper-v5 (or another planar body, given its dims); each episode's x is
    integrated from its vx (`integrate_x`)."""

    def __init__(self, model: mujoco.MjModel, dt: float, z: int = Z, vx: int = VX) -> None:
        self.poser = HopperPoser(model, pose_dims=vx, vx=vx)  # the observation: qpos[1:], then qvel from vx
        self.dt, self.z, self.vx = float(dt), z, vx
        self._x: dict[str, tuple[float, float]] = {}  # episode -> (x, last vx)

    def log_static(self, rec) -> None:
        import rerun as rr

        centre, half = FLOOR
        rec.log(
            "world/floor",
            rr.Boxes3D(centers=[centre], half_sizes=[half], colors=[(60, 80, 100)], fill_mode="solid"),
            static=True,
        )

    def _advance_x(self, episode: str, vx: float) -> float:
        x, last = self._x.get(episode, (0.0, None))
        if last is not None:
            x = float(integrate_x(x, np.array([last, vx]), self.dt)[-1])
        self._x[episode] = (x, vx)
        return x

    def log_state(self, rec, episode: str, state: np.ndarray) -> None:
        import rerun as rr

        x = self._advance_x(episode, float(state[self.vx]))
        segs = self.poser.segments(x, state)
        rec.log(
            f"world/{episode}/body",
            rr.LineStrips3D(np.ascontiguousarray(segs, np.float32), radii=self.poser.radii, colors=[(204, 153, 102)]),
        )
        rec.log(f"speed/{episode}", rr.Scalars(float(state[self.vx])))
        rec.log(f"height/{episode}", rr.Scalars(float(state[self.z])))

    def log_plans(self, rec, episode: str, plans: np.ndarray, energy: np.ndarray, chosen: int) -> None:
        import rerun as rr

        x0 = self._x.get(episode, (0.0, None))[0]
        x = integrate_x(np.full(len(plans), x0), plans[..., self.vx], self.dt)
        torso = np.stack([x, np.zeros_like(x), plans[..., self.z]], axis=-1).astype(np.float32)
        ghosts = self.poser.plan_segments(x0, plans[chosen], self.dt)
        rec.log(f"world/{episode}/plans", rr.LineStrips3D(torso, radii=0.004, colors=energy_colors(energy)))
        rec.log(
            f"world/{episode}/ghosts",
            rr.LineStrips3D(
                np.ascontiguousarray(ghosts.reshape(-1, 2, 3), np.float32), radii=0.01, colors=[(255, 255, 255, 90)]
            ),
        )

    def new_episode(self, episode: str) -> None:
        self._x.pop(episode, None)

    def end_episode(self, rec, episode: str) -> None:
        pass  # no trail: the body is logged every step
