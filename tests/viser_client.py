"""A browserless viser client for server-level tests: it speaks viser's websocket protocol.

It connects like the web page does (subprotocol `viser-v<version>`), decodes every frame the server
sends (16-byte header, zstd msgpack, then 8-byte-aligned raw buffers for numpy arrays), and sends
the messages the page would: a camera pose (which makes it a real client: viser only hands a
client to `on_client_connect` once it has a camera), floor clicks, GUI edits and button presses.
Uses viser internals (`viser._messages`), which is why pyproject pins viser's minor version.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable
from typing import Any

import msgspec
import numpy as np
import viser
import zstandard
from viser import _messages as vm
from websockets.sync.client import connect

CONTROL_TYPES = {
    "GuiSliderMessage",
    "GuiButtonMessage",
    "GuiCheckboxMessage",
    "GuiDropdownMessage",
    "GuiTextMessage",
    "GuiNumberMessage",
}
"""The GUI elements a user operates (each should carry a tooltip)."""


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now, for a test server."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def decode_frame(raw: bytes) -> list[dict[str, Any]]:
    """One server frame -> its messages as dicts, numpy placeholders replaced by the arrays."""
    size, compressed = int.from_bytes(raw[:8], "little"), int.from_bytes(raw[8:16], "little")
    inner = msgspec.msgpack.decode(
        zstandard.ZstdDecompressor().decompress(raw[16 : 16 + compressed], max_output_size=size)
    )
    buffers, offset = [], 16 + compressed
    for length in inner["binaryBufferLengths"]:
        offset += (8 - offset % 8) % 8
        buffers.append(raw[offset : offset + length])
        offset += length

    def resolve(value):
        if isinstance(value, dict):
            if "__binary_index" in value and "dtype" in value:
                return np.frombuffer(buffers[value["__binary_index"]], dtype=np.dtype(value["dtype"]))
            return {k: resolve(v) for k, v in value.items()}
        if isinstance(value, list):
            return [resolve(v) for v in value]
        return value

    return [resolve(m) for m in inner["messages"]]


class ViserTestClient:
    """One "browser tab" without a browser. All received messages are kept in arrival order."""

    def __init__(self, port: int, image_size: tuple[int, int] = (800, 1200)) -> None:
        self._ws = connect(
            f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"], max_size=None, open_timeout=30
        )
        self.messages: list[dict[str, Any]] = []
        self._lock = threading.Lock()
        self.closed_reason: str | None = None
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        height, width = image_size
        self.send(
            vm.ViewerCameraMessage(
                wxyz=(1.0, 0.0, 0.0, 0.0),
                position=(3.0, 3.0, 12.0),
                fov=1.0,
                near=0.01,
                far=100.0,
                image_height=height,
                image_width=width,
                look_at=(3.0, 3.0, 0.0),
                up_direction=(0.0, 0.0, 1.0),
            )
        )

    def _read(self) -> None:
        try:
            while True:
                batch = decode_frame(self._ws.recv())
                with self._lock:
                    self.messages.extend(batch)
        except Exception as e:  # noqa: BLE001 - the connection closed: remember why
            self.closed_reason = f"{type(e).__name__}: {e}"

    def send(self, message: vm.Message) -> None:
        self._ws.send(msgspec.msgpack.encode(message.as_serializable_dict()))

    def close(self) -> None:
        self._ws.close()
        self._reader.join(timeout=5.0)

    # -- what the page would do --------------------------------------------------------------
    def click_floor(self, x: float, y: float) -> None:
        """A click whose ray comes straight down onto the floor point (x, y)."""
        self.send(
            vm.ScenePointerMessage(
                event_type="click",
                ray_origin=(x, y, 10.0),
                ray_direction=(0.0, 0.0, -1.0),
                screen_pos=((0.5, 0.5),),
                modifier=None,
            )
        )

    def click_ray(self, origin, direction) -> None:
        self.send(
            vm.ScenePointerMessage(
                event_type="click",
                ray_origin=tuple(origin),
                ray_direction=tuple(direction),
                screen_pos=((0.5, 0.5),),
                modifier=None,
            )
        )

    def set_gui(self, label: str, value: Any, folder: str | None = None) -> None:
        self.send(vm.GuiUpdateMessage(uuid=self.gui_uuid(label, folder), updates={"value": value}))

    def press(self, label: str, folder: str | None = None) -> None:
        self.set_gui(label, True, folder)

    def trigger(self, label: str) -> None:
        """Trigger a command (what its hotkey or the command palette does in the page)."""
        for m in reversed(self.snapshot()):
            if m["type"] == "RegisterCommandMessage" and m["props"]["label"] == label:
                self.send(vm.CommandTriggerMessage(uuid=m["uuid"]))
                return
        raise KeyError(f"no command labelled {label!r} reached this client")

    # -- what the page would show ------------------------------------------------------------
    def snapshot(self) -> list[dict[str, Any]]:
        with self._lock:
            return list(self.messages)

    def gui_uuid(self, label: str, folder: str | None = None) -> str:
        """The newest GUI element with this label (rows are rebuilt on goal edits), inside the
        newest folder labelled `folder` if given (each goal term's card repeats its labels)."""
        container = self.gui_uuid(folder) if folder is not None else None
        for m in reversed(self.snapshot()):
            if m["type"].startswith("Gui") and m.get("props", {}).get("label") == label and "uuid" in m:
                if container is None or m.get("container_uuid") == container:
                    return m["uuid"]
        raise KeyError(f"no GUI element labelled {label!r} reached this client" + (f" in {folder!r}" if folder else ""))

    def gui_elements(self) -> dict[str, dict[str, Any]]:
        """Every GUI element this client holds now (created and not removed since), by uuid."""
        out: dict[str, dict[str, Any]] = {}
        for m in self.snapshot():
            if m["type"] == "GuiRemoveMessage":
                out.pop(m["uuid"], None)
            elif m["type"].startswith("Gui") and "props" in m and "uuid" in m:
                out[m["uuid"]] = m
            elif m["type"] == "GuiUpdateMessage" and m["uuid"] in out:
                out[m["uuid"]]["props"].update({k: v for k, v in m["updates"].items() if k != "value"})
        return out

    def markdowns(self) -> list[str]:
        """The text of every markdown element this client shows now (status line, legend, help)."""
        return [m["props"]["_markdown"] for m in self.gui_elements().values() if m["type"] == "GuiMarkdownMessage"]

    def markdown_starting(self, prefix: str) -> str:
        """The text of the markdown element that starts with `prefix` ("" if none)."""
        return next((m for m in self.markdowns() if m.startswith(prefix)), "")

    def gui_value(self, label: str, folder: str | None = None) -> Any:
        """The element's value as this client last heard it (its creation, then any updates)."""
        uuid, value = self.gui_uuid(label, folder), None
        for m in self.snapshot():
            if m.get("uuid") == uuid:
                if m["type"] == "GuiUpdateMessage":
                    value = m["updates"].get("value", value)
                elif "value" in m:
                    value = m["value"]
        return value

    def notifications(self) -> list[tuple[str, str]]:
        return [
            (m["props"]["title"], m["props"]["body"])
            for m in self.snapshot()
            if m["type"] in ("NotificationShowMessage", "NotificationUpdateMessage")
        ]

    def line_segments(self, name: str) -> list[np.ndarray]:
        """Every version of a line-segments node this client received: (N, 2, 3) points each."""
        out = []
        for m in self.snapshot():
            if m["type"] == "LineSegmentsMessage" and m["name"] == name:
                out.append(np.asarray(m["props"]["points"], np.float32).reshape(-1, 2, 3))
            elif m["type"] == "SceneNodeUpdateMessage" and m["name"] == name and "points" in m["updates"]:
                out.append(np.asarray(m["updates"]["points"], np.float32).reshape(-1, 2, 3))
        return out

    def latest(self, name: str) -> dict[str, Any] | None:
        """The scene node `name` as this client holds it now: the message that created it, its
        props updated in place since (None: never created, or removed since)."""
        found = None
        for m in self.snapshot():
            if m.get("name") != name:
                continue
            if m["type"] == "RemoveSceneNodeMessage":
                found = None
            elif m["type"] == "SceneNodeUpdateMessage" and found is not None:
                found = {**found, "props": {**found["props"], **m["updates"]}}
            elif "props" in m:
                found = m
        return found

    def position(self, name: str) -> tuple[float, float, float] | None:
        """Where this client last placed a scene node (None: never created, or removed since)."""
        where = None
        for m in self.snapshot():
            if m.get("name") != name:
                continue
            if m["type"] == "SetPositionMessage":
                where = tuple(m["position"])
            elif m["type"] == "RemoveSceneNodeMessage":
                where = None
        return where

    def wait(self, predicate: Callable[[], bool], timeout: float = 60.0) -> bool:
        end = time.time() + timeout
        while time.time() < end:
            if predicate():
                return True
            time.sleep(0.05)
        return False


def start_playground(port: int, scene: str, tmp: str, extra: list[str] = (), root=None, wait_s: float = 60.0):
    """`python launch.py` on 127.0.0.1:`port` as its own process, its rollouts and recordings in
    `tmp`, waited for until it serves: (the process, its output lines so far, the thread reading
    them). Exits the caller with the server's last lines if it does not start."""
    import subprocess
    import sys
    from pathlib import Path

    cmd = [sys.executable, "launch.py", "--port", str(port), "--scene", scene,
           "--rollouts-dir", str(Path(tmp) / "rollouts"), "--recordings-dir", str(Path(tmp) / "recordings"), *extra]  # fmt: skip
    root = root or Path(__file__).resolve().parents[1]
    server = subprocess.Popen(cmd, cwd=root, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    log: list[str] = []
    reader = threading.Thread(target=lambda: log.extend(server.stdout), daemon=True)
    reader.start()
    end = time.time() + wait_s
    while not any("DOG playground on" in line for line in log) and time.time() < end and server.poll() is None:
        time.sleep(0.1)
    if server.poll() is not None or time.time() >= end:
        server.kill()
        raise SystemExit("error: the server did not start:\n" + "".join(log[-20:]))
    return server, log, reader
