"""Encoding one step's observation and action into channel messages, and decoding them back.

Images are JPEG (lossy, roughly 10x smaller than PNG at these sizes; the policy and goal generator
see JPEG-decoded frames anyway). State and action are JSON numbers written with Python's shortest
round-trip float repr, so they come back as *exactly* the same float64 values.
"""

from __future__ import annotations

import json
from typing import Protocol

import cv2
import numpy as np
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

from grmg.episodes.channels import ACTION_DIM, TOPIC_ACTION, TOPIC_CAMERA, TOPIC_EE_POSE, TOPIC_STATE
from grmg.sim.cameras import CAMERAS

WORLD_FRAME = "world"


class ObservationLike(Protocol):
    """What the writer needs from an observation (grmg.sim.env.Observation satisfies it)."""

    images: dict[str, np.ndarray]
    ee_pos: np.ndarray
    ee_quat: np.ndarray
    gripper: float
    joints: np.ndarray


def encode_jpeg(image: np.ndarray, quality: int) -> bytes:
    """RGB uint8 HxWx3 -> JPEG bytes (OpenCV wants BGR)."""
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image must be HxWx3 uint8; got shape {image.shape} dtype {image.dtype}")
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return buf.tobytes()


def decode_jpeg(data: bytes) -> np.ndarray:
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError("JPEG decoding failed")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _floats(values: np.ndarray | list[float], n: int, what: str) -> list[float]:
    arr = np.asarray(values, dtype=np.float64).reshape(-1)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be {n} finite numbers; got {np.asarray(values).tolist()}")
    return [float(x) for x in arr]


def encode_step(
    obs: ObservationLike,
    action: np.ndarray | list[float] | None,
    topics: tuple[str, ...],
    log_time_ns: int,
    quality: int,
) -> list[tuple[str, bytes]]:
    """All messages of one step, as (topic, payload), for exactly the given required topics."""
    out: list[tuple[str, bytes]] = []
    sec, nsec = divmod(log_time_ns, 1_000_000_000)
    for cam in CAMERAS:
        if TOPIC_CAMERA[cam] not in topics:
            continue
        if cam not in obs.images:
            raise ValueError(f"observation has no {cam!r} image (cameras: {sorted(obs.images)}); render=True?")
        msg = CompressedImage(frame_id=cam, format="jpeg", data=encode_jpeg(obs.images[cam], quality))
        msg.timestamp.seconds, msg.timestamp.nanos = sec, nsec
        out.append((TOPIC_CAMERA[cam], msg.SerializeToString()))
    if TOPIC_STATE in topics:
        pos = _floats(obs.ee_pos, 3, "ee_pos")
        quat = _floats(obs.ee_quat, 4, "ee_quat")
        pose = PoseInFrame(frame_id=WORLD_FRAME)
        pose.timestamp.seconds, pose.timestamp.nanos = sec, nsec
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = pos
        o = pose.pose.orientation  # Foxglove quaternions are x, y, z, w
        o.w, o.x, o.y, o.z = quat
        out.append((TOPIC_EE_POSE, pose.SerializeToString()))
        state = {
            "ee_pos": pos,
            "ee_quat": quat,
            "gripper": _floats([obs.gripper], 1, "gripper")[0],
            "joints": _floats(obs.joints, 7, "joints"),
        }
        out.append((TOPIC_STATE, json.dumps(state).encode()))
    if TOPIC_ACTION in topics:
        if action is None:
            raise ValueError("this episode has actions (annotation is not 'no_action'): add_frame needs one")
        out.append((TOPIC_ACTION, json.dumps({"action": _floats(action, ACTION_DIM, "action")}).encode()))
    elif action is not None:
        raise ValueError("this episode has no actions (annotation 'no_action'): pass action=None")
    return out


def decode_pose(data: bytes) -> np.ndarray:
    """-> (7,) float64: x, y, z, qw, qx, qy, qz (the same quaternion order as the state)."""
    pose = PoseInFrame.FromString(data).pose
    p, o = pose.position, pose.orientation
    return np.array([p.x, p.y, p.z, o.w, o.x, o.y, o.z], dtype=np.float64)


def decode_state(data: bytes) -> np.ndarray:
    """-> (15,) float64: ee_pos, ee_quat (wxyz), gripper, joints."""
    s = json.loads(data)
    return np.array([*s["ee_pos"], *s["ee_quat"], s["gripper"], *s["joints"]], dtype=np.float64)


def decode_action(data: bytes) -> np.ndarray:
    return np.array(json.loads(data)["action"], dtype=np.float64)
