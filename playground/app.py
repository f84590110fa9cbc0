"""The playground server: loads the scene's model once, serves the static world, one Session per tab."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import viser

from dog_core.envs import get_layout
from dog_core.envs.point_maze import PointMazeEnv
from dog_core.models.executor import load_executor
from dog_core.planning.planner import TRAIN_HINT, DiffusionPlanner
from dog_core.scenes import get_scene
from playground.session import Session, Shared
from playground.world_meshes import WALL_RGB, floor_mesh, geoms_mesh


@dataclass(frozen=True)
class PlaygroundConfig:
    """Where to serve and what to load."""

    host: str = "127.0.0.1"
    port: int = 8080
    scene: str = "maze2d-open"
    checkpoint: str | None = None


class Playground:
    """A running viser server with the shared model and a session per connected client."""

    def __init__(self, config: PlaygroundConfig) -> None:
        scene = get_scene(config.scene)
        directory = config.checkpoint or scene.checkpoint_dir
        hint = TRAIN_HINT.format(scene=scene.name, dataset=scene.default_dataset_id, out=directory)
        layout = get_layout(scene.layout)
        self.shared = Shared(
            layout=layout,
            planner=DiffusionPlanner.load(directory, hint=hint),
            executor=load_executor(directory, hint=hint),
            plan_lock=threading.Lock(),
        )
        self.server = viser.ViserServer(host=config.host, port=config.port, label="DOG Playground")
        self.sessions: dict[int, Session] = {}
        self._draw_world(layout)
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)

    def _draw_world(self, layout) -> None:
        model = PointMazeEnv(layout).model
        sc = self.server.scene
        sc.set_up_direction("+z")
        sc.add_mesh_trimesh("/world/floor", floor_mesh(layout.bounds))
        walls = geoms_mesh(model, "wall_", WALL_RGB)
        if walls is not None:
            sc.add_mesh_trimesh("/world/walls", walls)
        rows, cols = layout.shape
        cx, cy = (rows - 1) / 2, (cols - 1) / 2
        cam = self.server.initial_camera
        cam.look_at = (cx, cy, 0.0)
        cam.position = (cx - 0.45 * rows, cy, 1.15 * max(rows, cols))
        cam.up = (0.0, 0.0, 1.0)

    def _connect(self, client: viser.ClientHandle) -> None:
        self.sessions[client.client_id] = Session(client, self.shared)

    def _disconnect(self, client: viser.ClientHandle) -> None:
        session = self.sessions.pop(client.client_id, None)
        if session is not None:
            session.close()

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    def stop(self) -> None:
        for s in list(self.sessions.values()):
            s.close()
        self.server.stop()


def run(config: PlaygroundConfig) -> None:
    """Serve until Ctrl-C."""
    app = Playground(config)
    print(f"DOG playground on {app.url}  (Ctrl-C to stop)")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()
