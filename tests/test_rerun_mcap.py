"""Rerun opens our episode files as they are: `rerun.chunk.McapReader` turns the Foxglove
CompressedImage channels into EncodedImage rows (one per frame, at our log times), /ee_pose into
poses and the episode record into metadata, for a recorded, a relabelled and an imported episode."""

from __future__ import annotations

import cv2
import numpy as np
import pyarrow as pa
import pytest
import rerun.chunk
from test_episodes import make_meta, psnr, sim_frames, write
from test_video import write_video

from grmg.episodes import import_video, read_episode, relabel


@pytest.fixture(scope="module")
def frames():
    return sim_frames(n=10)


def rerun_columns(path, entity: str) -> dict[str, list]:
    """The temporal rows Rerun decoded for one entity, column by column (times as int64 ns)."""
    columns: dict[str, list] = {}
    for chunk in rerun.chunk.McapReader(path).stream().to_chunks():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            col = batch.column(name)
            values = col.cast(pa.int64()) if pa.types.is_timestamp(col.type) else col
            columns.setdefault(name, []).extend(values.to_pylist())
    return columns


def rerun_episode_record(path) -> dict[str, str]:
    for chunk in rerun.chunk.McapReader(path).stream().to_chunks():
        if chunk.entity_path == "/__mcap_metadata":
            (row,) = chunk.to_record_batch().column("episode").to_pylist()
            return {pair["first"]: pair["second"] for pair in row[0]}
    raise AssertionError("Rerun found no episode metadata")


def rerun_images(path, camera: str) -> tuple[np.ndarray, list[int]]:
    cols = rerun_columns(path, f"/camera/{camera}")
    assert {m for (m,) in cols["EncodedImage:media_type"]} == {"image/jpeg"}
    images = [
        cv2.cvtColor(cv2.imdecode(np.frombuffer(bytes(b), np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        for (b,) in cols["EncodedImage:blob"]
    ]
    return np.stack(images), cols["message_log_time"]


def test_rerun_decodes_the_camera_images_of_a_recorded_episode(tmp_path, frames):
    path = write(tmp_path, make_meta(), frames)
    ours = read_episode(path)
    for cam in ("static", "wrist"):
        images, times = rerun_images(path, cam)
        assert images.shape == (10, 64, 64, 3)
        assert times == ours.timestamps_ns.tolist()
        assert np.array_equal(images, ours.images[cam])  # the very JPEG bytes we stored
        assert psnr(images, np.stack([obs.images[cam] for obs, _ in frames])) > 28
    poses = rerun_columns(path, "/ee_pose")
    translations = np.array([row[0] for row in poses["InstancePoses3D:translations"]])
    assert np.allclose(translations, ours.states[:, :3], atol=1e-6)  # Rerun stores float32
    quats_xyzw = np.array([row[0] for row in poses["InstancePoses3D:quaternions"]])
    assert np.allclose(quats_xyzw, ours.states[:, [4, 5, 6, 3]], atol=1e-6)
    # save() writes a second, final episode record; Rerun warns about the repeated keys and keeps the
    # last value, as our reader does (the first record had no success yet).
    record = rerun_episode_record(path)
    assert (record["instruction"], record["success"]) == ("open the drawer", "true")


def test_rerun_reads_relabelled_and_imported_episodes(tmp_path, frames):
    path = write(tmp_path, make_meta(id="ep"), frames)
    relabel(tmp_path, "ep", "shut the drawer")
    record = rerun_episode_record(path)
    assert (record["instruction"], record["annotation"]) == ("shut the drawer", "full")
    images, _ = rerun_images(path, "static")
    assert np.array_equal(images, read_episode(path).images["static"])

    video = import_video(write_video(tmp_path / "clip.mp4", "mp4v", n=6), "wave", tmp_path / "rec", image_size=32)
    images, _ = rerun_images(video, "static")
    assert images.shape == (6, 32, 32, 3) and np.array_equal(images, read_episode(video).images["static"])
    wrist, _ = rerun_images(video, "wrist")
    assert wrist.shape == (6, 32, 32, 3) and wrist.max() <= 2
    assert rerun_episode_record(video)["embodiment"] == "video"
