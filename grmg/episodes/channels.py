"""The channel layout of an episode file: topics, their schemas, and which ones an episode must have.

Cameras and the EE pose use the Foxglove protobuf schemas so Foxglove and Rerun can open the files
without plugins; the protobuf schema data is a serialized ``FileDescriptorSet`` holding the message's
file and every file it depends on, which is what the MCAP protobuf profile requires for decoding.
State and action are plain JSON with a JSON Schema attached (``jsonschema`` encoding): lossless for
float64 and readable by any tool.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from google.protobuf.descriptor import FileDescriptor
from google.protobuf.descriptor_pb2 import FileDescriptorSet

from grmg.episodes.schema import EpisodeMeta
from grmg.sim.cameras import CAMERAS

TOPIC_CAMERA = {cam: f"/camera/{cam}" for cam in CAMERAS}
TOPIC_EE_POSE = "/ee_pose"
TOPIC_STATE = "/state"
TOPIC_ACTION = "/action"
STORED_STATE_DIM = 15  # the stored /state vector: ee_pos 3 + ee_quat 4 (wxyz) + gripper 1 + joints 7
ACTION_DIM = 7


def _vector(n: int, description: str) -> dict:
    return {"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n, "description": description}


STATE_JSON_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "grmg.State",
    "description": "Robot state at one control step (world frame, SI units).",
    "type": "object",
    "properties": {
        "ee_pos": _vector(3, "end-effector position x, y, z in metres, world frame"),
        "ee_quat": _vector(4, "end-effector orientation quaternion w, x, y, z, world frame"),
        "gripper": {"type": "number", "description": "gripper opening width in metres"},
        "joints": _vector(7, "arm joint positions in radians"),
    },
    "required": ["ee_pos", "ee_quat", "gripper", "joints"],
    "additionalProperties": False,
}

ACTION_JSON_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "grmg.Action",
    "description": "The action applied after observing this step's state and images.",
    "type": "object",
    "properties": {
        "action": _vector(
            7,
            "[dx, dy, dz, droll, dpitch, dyaw, gripper]: deltas in the current EE frame (m, rad), "
            "gripper 1 open 0 closed",
        )
    },
    "required": ["action"],
    "additionalProperties": False,
}


@dataclass(frozen=True)
class ChannelSpec:
    topic: str
    schema_name: str
    schema_encoding: str  # "protobuf" or "jsonschema"
    message_encoding: str  # "protobuf" or "json"
    schema_data: bytes


def file_descriptor_set(descriptor_file: FileDescriptor) -> bytes:
    """Serialize a protobuf file and all its transitive dependencies, dependencies first."""
    fds = FileDescriptorSet()
    seen: set[str] = set()

    def add(fd: FileDescriptor) -> None:
        if fd.name in seen:
            return
        seen.add(fd.name)
        for dep in fd.dependencies:
            add(dep)
        fd.CopyToProto(fds.file.add())

    add(descriptor_file)
    return fds.SerializeToString()


def _proto_spec(topic: str, message_type: type) -> ChannelSpec:
    desc = message_type.DESCRIPTOR
    return ChannelSpec(topic, desc.full_name, "protobuf", "protobuf", file_descriptor_set(desc.file))


def _json_spec(topic: str, schema: dict) -> ChannelSpec:
    return ChannelSpec(topic, schema["title"], "jsonschema", "json", json.dumps(schema, indent=1).encode())


CHANNELS: dict[str, ChannelSpec] = {
    **{TOPIC_CAMERA[cam]: _proto_spec(TOPIC_CAMERA[cam], CompressedImage) for cam in CAMERAS},
    TOPIC_EE_POSE: _proto_spec(TOPIC_EE_POSE, PoseInFrame),
    TOPIC_STATE: _json_spec(TOPIC_STATE, STATE_JSON_SCHEMA),
    TOPIC_ACTION: _json_spec(TOPIC_ACTION, ACTION_JSON_SCHEMA),
}


def required_topics(meta: EpisodeMeta) -> tuple[str, ...]:
    """Every step of an episode has one message on each of these topics: cameras always, robot state
    and EE pose unless the embodiment is a bare video, the action only when the episode has actions."""
    topics: tuple[str, ...] = tuple(TOPIC_CAMERA.values())
    if meta.embodiment != "video":
        topics += (TOPIC_EE_POSE, TOPIC_STATE)
    return (*topics, TOPIC_ACTION) if meta.has_actions else topics
