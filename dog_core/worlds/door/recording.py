"""What a recording shows of the door: the hand, door and frame as meshes posed every step, every
plan's palm path at each replan (the chosen plan's handle path beside it), hinge and latch plots."""

from __future__ import annotations

import numpy as np

from dog_core.recording import energy_colors
from dog_core.worlds.door.env import HANDLE, HINGE, LATCH, PALM
from dog_core.worlds.door.pose import DoorPoser, body_meshes

FLOOR = ((0.0, 0.1, -0.31), (0.8, 0.8, 0.01))
"""Centre and half size of the recorded floor (under the table the hand is mounted on)."""


class DoorRecordingView:
    """`RecordingView` of AdroitHandDoor-v1: each episode's bodies are logged once as meshes in
    their own frames (at the episode's first step) and then moved by a transform every step."""

    def __init__(self, u) -> None:
        self.poser = DoorPoser(u)
        self._meshes = body_meshes(u.model)
        self._bodies = {b: self.poser.body_name(b) for b in self._meshes}
        self._posed: set[str] = set()

    def log_static(self, rec) -> None:
        """The floor under the table; the bodies move with each episode's door, so they are per episode."""
        import rerun as rr

        rec.log(
            "world/floor",
            rr.Boxes3D(centers=[FLOOR[0]], half_sizes=[FLOOR[1]], colors=[(70, 76, 90)], fill_mode="solid"),
            static=True,
        )

    def _log_meshes(self, rec, episode: str) -> None:
        import rerun as rr

        for b, (verts, faces, colors) in self._meshes.items():
            rec.log(
                f"world/{episode}/bodies/{self._bodies[b]}",
                rr.Mesh3D(vertex_positions=verts, triangle_indices=faces, vertex_colors=colors),
                static=True,
            )
        self._posed.add(episode)

    def log_state(self, rec, episode: str, state: np.ndarray) -> None:
        import rerun as rr

        if episode not in self._posed:
            self._log_meshes(rec, episode)
        xpos, xquat = self.poser.body_poses(state)
        for b, name in self._bodies.items():
            w, x, y, z = xquat[b]
            rec.log(
                f"world/{episode}/bodies/{name}",
                rr.Transform3D(translation=xpos[b], quaternion=rr.Quaternion(xyzw=[x, y, z, w])),
            )
        rec.log(f"hinge/{episode}", rr.Scalars(float(state[HINGE])))
        rec.log(f"latch/{episode}", rr.Scalars(float(state[LATCH])))

    def log_plans(self, rec, episode: str, plans: np.ndarray, energy: np.ndarray, chosen: int) -> None:
        import rerun as rr

        palm = np.ascontiguousarray(plans[..., PALM : PALM + 3], np.float32)
        rec.log(f"world/{episode}/plans", rr.LineStrips3D(palm, radii=0.002, colors=energy_colors(energy)))
        handle = np.ascontiguousarray(plans[chosen, :, HANDLE : HANDLE + 3], np.float32)
        rec.log(f"world/{episode}/chosen_handle", rr.LineStrips3D([handle], radii=0.004, colors=[(255, 255, 255)]))

    def new_episode(self, episode: str) -> None:
        pass  # the meshes logged for this name stay: only their transforms change

    def end_episode(self, rec, episode: str) -> None:
        pass  # nothing held back: the bodies are logged every step
