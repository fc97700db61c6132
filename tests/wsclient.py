"""A scripted browser tab: speaks viser's websocket protocol, so tests and benchmarks can click,
type and drag the gizmo exactly as the web client does, as a real client with its own id.

The web client sends msgpack-encoded message dicts (``{"type": "GuiUpdateMessage", ...}``) and
identifies its protocol version in the websocket subprotocol; the server counts a tab as connected
once it reports its camera (``ViewerCameraMessage``); a button press is a ``GuiUpdateMessage``
with ``value: true``, a gizmo drag is ``TransformControlsUpdateMessage`` between drag start and end,
an upload is a ``FileTransferStartUpload`` followed by its parts. Elements are addressed by their
uuid, which the server-side handle holds (``handle._impl.uuid``: viser keeps it private, and the
browser finds it in the DOM element's id). Everything the server sends is read and counted, so the
connection is a full participant (its buffers drain like a browser's); with ``keep_messages`` they
are also decoded (the server's frame: two little-endian sizes, zstd-compressed msgpack, raw binary
buffers after it), so a test can check what a tab was shown.
"""

from __future__ import annotations

import threading
import time
import uuid as uuidlib
from typing import Any

import msgspec
import viser
import zstandard
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

UPLOAD_PART = 512 * 1024  # bytes per upload part (the web client uses the same order of size)


def uuid_of(handle: Any) -> str:
    """A GUI element's uuid: from its server-side handle, or the uuid itself (``ScriptedTab.find``)."""
    return handle if isinstance(handle, str) else handle._impl.uuid


class ScriptedTab:
    def __init__(
        self,
        server: viser.ViserServer | int,
        host: str = "127.0.0.1",
        timeout_s: float = 10.0,
        keep_messages: bool = False,
    ) -> None:
        """Connect to ``server``, or to a server in another process listening on the port ``server``
        (then the tab keeps messages, to find elements by label, and has no ``client_id``)."""
        remote = isinstance(server, int)
        before = set() if remote else set(server.get_clients())
        port = server if remote else server.get_port()
        self._ws = connect(
            f"ws://{host}:{port}",
            subprotocols=[f"viser-v{viser.__version__}"],
            max_size=None,
            open_timeout=timeout_s,
        )
        self.received_bytes = 0
        self.received_frames = 0
        self.keep_messages = keep_messages or remote
        self.messages: list[dict[str, Any]] = []  # decoded server messages, with keep_messages
        self._reader = threading.Thread(target=self._drain, name="scripted-tab", daemon=True)
        self._reader.start()
        self.send(
            {
                "type": "ViewerCameraMessage",
                "wxyz": [1.0, 0.0, 0.0, 0.0],
                "position": [1.0, 0.0, 0.5],
                "fov": 1.0,
                "near": 0.01,
                "far": 100.0,
                "image_height": 720,
                "image_width": 1280,
                "look_at": [0.0, 0.0, 0.0],
                "up_direction": [0.0, 0.0, 1.0],
            }
        )
        self.client_id: int | None = None
        if remote:
            return
        deadline = time.monotonic() + timeout_s
        while not (new := set(server.get_clients()) - before):
            if time.monotonic() > deadline:
                raise TimeoutError("the server never registered the scripted tab")
            time.sleep(0.01)
        self.client_id = min(new)

    def _drain(self) -> None:
        decompressor = zstandard.ZstdDecompressor()
        try:
            for frame in self._ws:
                self.received_bytes += len(frame)
                self.received_frames += 1
                if self.keep_messages and isinstance(frame, bytes):
                    size = int.from_bytes(frame[0:8], "little")
                    packed = frame[16 : 16 + int.from_bytes(frame[8:16], "little")]
                    window = msgspec.msgpack.decode(decompressor.decompress(packed, max_output_size=size))
                    self.messages.extend(window["messages"])
        except ConnectionClosed:
            pass

    def find(self, message_type: str, label: str, timeout_s: float = 30.0) -> str:
        """The uuid of the GUI element of this type and label the server created for this tab, once
        it has been sent: how a tab on a server in another process finds its buttons."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for m in list(self.messages):
                if m["type"] == message_type and m.get("props", {}).get("label") == label:
                    return m["uuid"]
            time.sleep(0.05)
        raise TimeoutError(f"the server sent no {message_type} labelled {label!r}")

    def gui_updates(self, handle: Any) -> list[dict[str, Any]]:
        """Every property update of a GUI element this tab was sent, oldest first."""
        uuid = uuid_of(handle)
        return [m["updates"] for m in list(self.messages) if m["type"] == "GuiUpdateMessage" and m["uuid"] == uuid]

    def gui_value(self, handle: Any, prop: str) -> Any:
        """The last value of a GUI element's property this tab was sent (None if never)."""
        uuid = uuid_of(handle)
        for message in reversed(list(self.messages)):
            if message.get("uuid") != uuid:
                continue
            if message["type"] == "GuiUpdateMessage" and prop in message["updates"]:
                return message["updates"][prop]
            if prop in message.get("props", {}):
                return message["props"][prop]
            if prop in message:  # a creation message carries an input's value beside its props
                return message[prop]
        return None

    def send(self, message: dict[str, Any]) -> None:
        self._ws.send(msgspec.msgpack.encode(message))

    def click(self, button: Any) -> None:
        self.send({"type": "GuiUpdateMessage", "uuid": uuid_of(button), "updates": {"value": True}})

    def set_value(self, handle: Any, value: Any) -> None:
        self.send({"type": "GuiUpdateMessage", "uuid": uuid_of(handle), "updates": {"value": value}})

    def drag(self, gizmo: viser.TransformControlsHandle, position: Any, wxyz: Any, phase: str = "update") -> None:
        """One gizmo message: ``phase`` "start", "update" (a new pose) or "end", as the client sends."""
        name = gizmo.name
        if phase == "start":
            self.send({"type": "TransformControlsDragStartMessage", "name": name, "owner": ""})
        elif phase == "end":
            self.send({"type": "TransformControlsDragEndMessage", "name": name, "owner": ""})
        else:
            pose = {"wxyz": [float(v) for v in wxyz], "position": [float(v) for v in position]}
            self.send({"type": "TransformControlsUpdateMessage", "name": name, "owner": "", **pose})

    def upload(self, button: Any, filename: str, content: bytes, mime_type: str = "video/mp4") -> None:
        transfer = str(uuidlib.uuid4())
        parts = [content[i : i + UPLOAD_PART] for i in range(0, len(content), UPLOAD_PART)]
        source = uuid_of(button)
        self.send(
            {
                "type": "FileTransferStartUpload",
                "source_component_uuid": source,
                "transfer_uuid": transfer,
                "filename": filename,
                "mime_type": mime_type,
                "part_count": len(parts),
                "size_bytes": len(content),
            }
        )
        for index, part in enumerate(parts):
            self.send(
                {
                    "type": "FileTransferPart",
                    "source_component_uuid": source,
                    "transfer_uuid": transfer,
                    "part_index": index,
                    "content": part,
                }
            )

    def close(self) -> None:
        self._ws.close()
        self._reader.join(timeout=5.0)
