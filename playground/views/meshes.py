"""Meshes of the MuJoCo world, built from the model's own geoms so the browser shows the physics.

Walls (and any solid obstacles) become one trimesh per group, coloured by vertex (no scipy needed);
the floor is a thin box under the free area. MuJoCo sizes are half-extents: a box's trimesh
extents are 2 * size; a cylinder's radius is size[0] and its height 2 * size[1].
"""

from __future__ import annotations

import mujoco
import numpy as np
import trimesh

WALL_RGB = (178, 128, 77)
OBSTACLE_RGB = (204, 51, 51)
FLOOR_RGB = (60, 80, 100)


def _geom_mesh(model: mujoco.MjModel, data: mujoco.MjData, g: int) -> trimesh.Trimesh | None:
    size = model.geom_size[g]
    kind = model.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        mesh = trimesh.creation.box(extents=2 * size)
    elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        mesh = trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=32)
    elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    else:
        return None
    transform = np.eye(4)
    transform[:3, :3] = data.geom_xmat[g].reshape(3, 3)
    transform[:3, 3] = data.geom_xpos[g]
    mesh.apply_transform(transform)
    return mesh


def geoms_mesh(model: mujoco.MjModel, prefix: str, rgb: tuple[int, int, int]) -> trimesh.Trimesh | None:
    """All geoms whose name starts with `prefix`, merged into one vertex-coloured mesh."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    meshes = []
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if name.startswith(prefix):
            mesh = _geom_mesh(model, data, g)
            if mesh is not None:
                meshes.append(mesh)
    if not meshes:
        return None
    merged = trimesh.util.concatenate(meshes)
    merged.visual = trimesh.visual.ColorVisuals(merged, vertex_colors=np.tile([*rgb, 255], (len(merged.vertices), 1)))
    return merged


def floor_mesh(bounds: tuple[float, float, float, float], z: float = -0.1) -> trimesh.Trimesh:
    """A thin slab whose top face is the floor plane z."""
    x0, y0, x1, y1 = bounds
    mesh = trimesh.creation.box(extents=(x1 - x0, y1 - y0, 0.02))
    mesh.apply_translation(((x0 + x1) / 2, (y0 + y1) / 2, z - 0.01))
    mesh.visual = trimesh.visual.ColorVisuals(mesh, vertex_colors=np.tile([*FLOOR_RGB, 255], (len(mesh.vertices), 1)))
    return mesh


def ray_floor_hit(origin, direction, z: float = 0.0) -> tuple[float, float] | None:
    """Where a click ray meets the plane z (the ball's centre plane), or None if it never does."""
    o, d = np.asarray(origin, dtype=np.float64), np.asarray(direction, dtype=np.float64)
    if not (np.isfinite(o).all() and np.isfinite(d).all()) or abs(d[2]) < 1e-9:
        return None
    t = (z - o[2]) / d[2]
    if t <= 0:
        return None
    p = o + t * d
    return float(p[0]), float(p[1])


def screen_ray(position, wxyz, fov: float, aspect: float, u: float, v: float) -> tuple[np.ndarray, np.ndarray]:
    """The world ray through screen point (u, v) in [0, 1]^2 (OpenCV image coordinates: u right,
    v down) of a viser camera: pose (position, wxyz; +z forward, +y down), vertical fov, aspect w/h."""
    import viser.transforms as vtf

    half = np.tan(fov / 2.0)
    d_cam = np.array([(2 * u - 1) * half * aspect, (2 * v - 1) * half, 1.0])
    d = vtf.SO3(np.asarray(wxyz, dtype=np.float64)).as_matrix() @ d_cam
    return np.asarray(position, dtype=np.float64), d / np.linalg.norm(d)
