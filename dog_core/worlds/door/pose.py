"""The door scene posed from an observation: every body's place, for recordings and the playground.

The observation leaves out two things a pose needs, and both follow from it exactly: the forearm's
slide (ARTz, the first joint, a translation along a fixed axis, so the palm moves by the slide's
value along it) and the door's random position (a translation of the door's root body, so the
handle moves with it). `DoorPoser.qpos` solves both; `body_poses` runs MuJoCo's kinematics.
"""

from __future__ import annotations

import mujoco
import numpy as np

from dog_core.worlds.door.env import HANDLE, HINGE, LATCH, PALM

DRAWN_GROUPS = (0, 1)
"""MuJoCo geom groups drawn: the door and frame (0) and the hand's visual meshes (1), not the
hand's collision capsules (4), the tracker (3) or the ground plane."""


class DoorPoser:
    """Poses of the door scene's bodies from 39-dim observations, on a scratch copy of the model."""

    def __init__(self, u) -> None:
        self.model = u.model
        self.data = mujoco.MjData(self.model)
        self.door_body = u.door_body_id
        self.grasp, self.handle = u.grasp_site_id, u.handle_site_id
        self.hinge_adr, self.latch_adr = int(u.door_hinge_addrs), self.model.nq - 1
        self.door_pos0 = self.model.body_pos[self.door_body].copy()
        self._kinematics(np.zeros(self.model.nq), self.door_pos0)
        self.slide_axis = self.data.xaxis[0].copy()  # world frame; the slide's parent body is fixed

    def _kinematics(self, qpos: np.ndarray, door_pos: np.ndarray) -> None:
        saved = self.model.body_pos[self.door_body].copy()
        self.model.body_pos[self.door_body] = door_pos
        try:
            self.data.qpos[:] = qpos
            mujoco.mj_kinematics(self.model, self.data)
        finally:
            self.model.body_pos[self.door_body] = saved

    def qpos(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(qpos [30], the door body's position [3]) that give observation `obs`."""
        q = np.zeros(self.model.nq)
        q[1:28] = obs[:27]
        q[self.hinge_adr], q[self.latch_adr] = obs[HINGE], obs[LATCH]
        self._kinematics(q, self.door_pos0)
        palm = self.data.site_xpos[self.grasp].copy()
        door = self.door_pos0 + (obs[HANDLE : HANDLE + 3] - self.data.site_xpos[self.handle])
        q[0] = float(np.dot(obs[PALM : PALM + 3] - palm, self.slide_axis) / np.dot(self.slide_axis, self.slide_axis))
        return q, door

    def body_poses(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(xpos [nbody, 3], xquat [nbody, 4] as w, x, y, z) of every body for `obs`."""
        q, door = self.qpos(obs)
        self._kinematics(q, door)
        return self.data.xpos.copy(), self.data.xquat.copy()

    def drawn_bodies(self) -> list[int]:
        """The bodies that carry a drawn geom, in body order."""
        m = self.model
        return sorted({int(m.geom_bodyid[g]) for g in range(m.ngeom) if _drawn(m, g)})

    def body_name(self, b: int) -> str:
        return mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"


def _drawn(m: mujoco.MjModel, g: int) -> bool:
    return (
        int(m.geom_group[g]) in DRAWN_GROUPS and m.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE and m.geom_rgba[g, 3] > 0
    )


def body_meshes(model: mujoco.MjModel) -> dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per drawn body, its geoms merged in the body's frame: (vertices [V, 3], faces [F, 3], vertex
    RGBA uint8 [V, 4]); mesh geoms from the model's own meshes, primitives from trimesh."""
    import trimesh

    out: dict[int, list] = {}
    for g in range(model.ngeom):
        if not _drawn(model, g):
            continue
        mesh = _geom_trimesh(model, g, trimesh)
        if mesh is None:
            continue
        pose = np.eye(4)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.geom_quat[g])
        pose[:3, :3], pose[:3, 3] = rot.reshape(3, 3), model.geom_pos[g]
        mesh.apply_transform(pose)
        rgba = (np.clip(model.geom_rgba[g], 0, 1) * 255).astype(np.uint8)
        out.setdefault(int(model.geom_bodyid[g]), []).append((mesh, rgba))
    merged = {}
    for b, parts in out.items():
        verts, faces, colors, n = [], [], [], 0
        for mesh, rgba in parts:
            verts.append(np.asarray(mesh.vertices, np.float32))
            faces.append(np.asarray(mesh.faces, np.int32) + n)
            colors.append(np.tile(rgba, (len(mesh.vertices), 1)))
            n += len(mesh.vertices)
        merged[b] = (np.concatenate(verts), np.concatenate(faces), np.concatenate(colors))
    return merged


def _geom_trimesh(m: mujoco.MjModel, g: int, trimesh):
    size, kind = m.geom_size[g], m.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_MESH:
        k = m.geom_dataid[g]
        v0, nv, f0, nf = m.mesh_vertadr[k], m.mesh_vertnum[k], m.mesh_faceadr[k], m.mesh_facenum[k]
        return trimesh.Trimesh(m.mesh_vert[v0 : v0 + nv].copy(), m.mesh_face[f0 : f0 + nf].copy(), process=False)
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return trimesh.creation.box(extents=2 * size)
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=24)
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[12, 12])
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return trimesh.creation.icosphere(subdivisions=1, radius=size[0])
    if kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        s = trimesh.creation.icosphere(subdivisions=1, radius=1.0)
        s.apply_scale(size)
        return s
    return None
