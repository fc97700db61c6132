"""`grmg data export|import --format lerobot`: real generated episodes exported as a LeRobotDataset
v3.0 and checked with pyarrow and PyAV alone (every field, one video frame per row at exactly
``frame_index / fps``, statistics recomputed from the originals), imported back (every action, state
and frame count kept), and bad folders refused with one line naming the file and the field."""

from __future__ import annotations

import json
import shutil
from fractions import Fraction
from pathlib import Path

import av
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from grmg.cli import main
from grmg.episodes import read_episode
from grmg.generation import GenerateConfig, generate
from grmg.images import resize_square
from grmg.interop.lerobot import ExportConfig, ImportConfig, LeRobotFormatError, export_lerobot, import_lerobot
from grmg.interop.lerobot.layout import ACTION_NAMES, NO_TEXT_TASK, STATE_NAMES
from grmg.interop.lerobot.stats import QUANTILES
from grmg.interop.lerobot.video import VideoFileWriter, VideoSettings

SIZE = 32
CAMS = {"static": "observation.images.static", "wrist": "observation.images.wrist"}
STATIC_VIDEO = "videos/observation.images.static/chunk-000/file-000.mp4"


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float(10 * np.log10(255.0**2 / max(mse, 1e-12)))


@pytest.fixture(scope="module")
def recordings(tmp_path_factory) -> Path:
    """Two full demonstrations, one without text, one hand episode without actions."""
    folder = tmp_path_factory.mktemp("recordings")
    common = {"out": folder, "image_size": SIZE, "variants": ("A", "B")}
    generate(GenerateConfig(episodes=2, tasks=("open_drawer", "turn_on_light"), seed=1, **common))
    generate(GenerateConfig(episodes=1, tasks=("open_drawer",), seed=2, annotation="no_text", **common))
    generate(GenerateConfig(episodes=1, tasks=("turn_on_light",), seed=3, embodiment="hand", **common))
    return folder


@pytest.fixture(scope="module")
def originals(recordings) -> list:
    """The episodes with actions, in id order: the order the export writes them in."""
    episodes = [read_episode(p) for p in sorted(recordings.glob("*.mcap"))]
    return [e for e in episodes if e.actions is not None]


@pytest.fixture(scope="module")
def exported(recordings, tmp_path_factory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("export") / "dataset"
    code = main(["data", "export", str(recordings), "--format", "lerobot", "--out", str(out), "--quiet"])
    assert code == 0
    return out


def table(root: Path, relative: str) -> pa.Table:
    return pq.read_table(root / relative)


def episodes_table(root: Path) -> list[dict]:
    return table(root, "meta/episodes/chunk-000/file-000.parquet").to_pylist()


def test_export_prints_what_it_wrote_and_left_out(recordings, tmp_path, capsys):
    out = tmp_path / "ds"
    assert main(["data", "export", str(recordings), "--format", "lerobot", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "wrote 3 episodes" in printed and "3 tasks" in printed
    assert "left out: 1 without actions (no_action)" in printed


def test_info_json_describes_every_feature(exported, originals):
    info = json.loads((exported / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 10
    assert info["total_episodes"] == len(originals) == 3
    assert info["total_frames"] == sum(len(e) for e in originals)
    assert info["total_tasks"] == 3 and info["splits"] == {"train": "0:3"}
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    f = info["features"]
    assert f["action"] == {"dtype": "float32", "shape": [7], "names": list(ACTION_NAMES)}
    assert f["observation.state"] == {"dtype": "float32", "shape": [15], "names": list(STATE_NAMES)}
    for key in CAMS.values():
        assert (f[key]["dtype"], f[key]["shape"], f[key]["names"]) == (
            "video",
            [SIZE, SIZE, 3],
            ["height", "width", "channels"],
        )
        assert f[key]["info"]["video.codec"] == "h264" and f[key]["info"]["video.pix_fmt"] == "yuv420p"
        assert f[key]["info"]["video.fps"] == 10
    for key, dtype in (("timestamp", "float32"), ("frame_index", "int64"), ("episode_index", "int64"),
                       ("index", "int64"), ("task_index", "int64")):  # fmt: skip
        assert f[key] == {"dtype": dtype, "shape": [1], "names": None}


def test_data_rows_hold_every_action_and_state(exported, originals):
    rows = table(exported, "data/chunk-000/file-000.parquet")
    assert rows.schema.field("action").type == pa.list_(pa.float32(), 7)
    assert rows.schema.field("observation.state").type == pa.list_(pa.float32(), 15)
    assert rows.schema.field("timestamp").type == pa.float32()
    assert rows.num_rows == sum(len(e) for e in originals)
    np.testing.assert_array_equal(rows["index"].to_numpy(), np.arange(rows.num_rows))
    tasks = table(exported, "meta/tasks.parquet")
    pandas_meta = json.loads(tasks.schema.metadata[b"pandas"])
    task_of = dict(
        zip(tasks["task_index"].to_pylist(), tasks[pandas_meta["index_columns"][0]].to_pylist(), strict=True)
    )
    episode = rows["episode_index"].to_numpy()
    for i, original in enumerate(originals):
        mine = rows.filter(pa.compute.equal(rows["episode_index"], i))
        n = len(original)
        assert mine.num_rows == n == int((episode == i).sum())
        action = np.array(mine["action"].to_pylist(), dtype=np.float32)
        state = np.array(mine["observation.state"].to_pylist(), dtype=np.float32)
        np.testing.assert_array_equal(action, original.actions.astype(np.float32))
        np.testing.assert_array_equal(state, original.states.astype(np.float32))
        np.testing.assert_array_equal(mine["frame_index"].to_numpy(), np.arange(n))
        np.testing.assert_array_equal(mine["timestamp"].to_numpy(), (np.arange(n) / 10).astype(np.float32))
        assert set(mine["task_index"].to_pylist()) == {mine["task_index"][0].as_py()}
        assert task_of[mine["task_index"][0].as_py()] == (original.meta.instruction or NO_TEXT_TASK)


def test_episode_records_locate_rows_and_video_spans(exported, originals):
    records = episodes_table(exported)
    start = 0
    for i, (record, original) in enumerate(zip(records, originals, strict=True)):
        n = len(original)
        assert (record["episode_index"], record["length"]) == (i, n)
        assert (record["dataset_from_index"], record["dataset_to_index"]) == (start, start + n)
        assert (record["data/chunk_index"], record["data/file_index"]) == (0, 0)
        assert record["tasks"] == [original.meta.instruction or NO_TEXT_TASK]
        for key in CAMS.values():
            assert record[f"videos/{key}/from_timestamp"] == pytest.approx(start / 10, abs=1e-9)
            assert record[f"videos/{key}/to_timestamp"] == pytest.approx((start + n) / 10, abs=1e-9)
        assert (record["grmg/id"], record["grmg/task"], record["grmg/variant"]) == (
            original.meta.id, original.meta.task, original.meta.variant)  # fmt: skip
        assert record["stats/action/count"] == [n]
        start += n


def test_every_video_frame_is_one_row_at_its_exact_time(exported, originals):
    frames_per_episode = [len(e) for e in originals]
    bounds = np.cumsum([0, *frames_per_episode])
    for cam, key in CAMS.items():
        with av.open(str(exported / f"videos/{key}/chunk-000/file-000.mp4")) as container:
            stream = container.streams.video[0]
            assert stream.codec_context.name == "h264" and stream.codec_context.pix_fmt == "yuv420p"
            decoded = [
                (frame.pts * stream.time_base, frame.to_ndarray(format="rgb24")) for frame in container.decode(stream)
            ]
        assert len(decoded) == bounds[-1]
        assert [t for t, _ in decoded] == [Fraction(i, 10) for i in range(bounds[-1])]
        for i, original in enumerate(originals):
            for j, (_, image) in enumerate(decoded[bounds[i] : bounds[i + 1]]):
                assert psnr(image, original.images[cam][j]) > 30, (cam, i, j)


def test_stats_describe_the_exported_data(exported, originals):
    stats = json.loads((exported / "meta/stats.json").read_text())
    actions = np.concatenate([e.actions for e in originals]).astype(np.float32).astype(np.float64)
    s = stats["action"]
    np.testing.assert_allclose(s["mean"], actions.mean(axis=0), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(s["std"], actions.std(axis=0), rtol=1e-9, atol=1e-15)
    np.testing.assert_array_equal(s["min"], actions.min(axis=0))
    np.testing.assert_array_equal(s["max"], actions.max(axis=0))
    assert s["count"] == [len(actions)]
    for key, q in QUANTILES.items():
        np.testing.assert_array_equal(s[key], np.quantile(actions, q, axis=0, method="inverted_cdf"))
    assert stats["frame_index"]["max"] == [max(len(e) for e in originals) - 1]
    for cam, key in CAMS.items():
        pixels = np.concatenate([e.images[cam] for e in originals]).reshape(-1, 3) / 255.0
        assert np.array(stats[key]["mean"]).shape == (3, 1, 1)
        np.testing.assert_allclose(np.array(stats[key]["mean"]).ravel(), pixels.mean(axis=0), atol=1e-12)
        np.testing.assert_allclose(np.array(stats[key]["std"]).ravel(), pixels.std(axis=0), atol=1e-9)
        np.testing.assert_array_equal(
            np.array(stats[key]["q50"]).ravel(), np.quantile(pixels, 0.5, axis=0, method="inverted_cdf")
        )
        assert stats[key]["count"] == [len(pixels) // SIZE**2]


SMALL = 16  # the --image-size export: half the recorded SIZE


@pytest.fixture(scope="module")
def exported_small(recordings, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("export-small") / "dataset"
    argv = ["data", "export", str(recordings), "--format", "lerobot", "--out", str(out), "--quiet"]
    assert main([*argv, "--image-size", str(SMALL)]) == 0
    return out


def test_image_size_resizes_every_frame_as_the_policy_loader_does(exported_small, originals):
    """--image-size: info.json, every decoded frame and the pixel statistics are of the frames
    ``resize_square`` makes; rows, actions and frame counts are those of the full-size export."""
    info = json.loads((exported_small / "meta/info.json").read_text())
    rows = table(exported_small, "data/chunk-000/file-000.parquet")
    assert rows.num_rows == info["total_frames"] == sum(len(e) for e in originals)
    np.testing.assert_array_equal(
        np.array(rows["action"].to_pylist(), dtype=np.float32),
        np.concatenate([e.actions for e in originals]).astype(np.float32),
    )
    stats = json.loads((exported_small / "meta/stats.json").read_text())
    for cam, key in CAMS.items():
        feature = info["features"][key]
        assert feature["shape"] == [SMALL, SMALL, 3]
        assert (feature["info"]["video.height"], feature["info"]["video.width"]) == (SMALL, SMALL)
        resized = [np.stack([resize_square(im, SMALL) for im in e.images[cam]]) for e in originals]
        with av.open(str(exported_small / f"videos/{key}/chunk-000/file-000.mp4")) as container:
            stream = container.streams.video[0]
            assert (stream.codec_context.width, stream.codec_context.height) == (SMALL, SMALL)
            decoded = [frame.to_ndarray(format="rgb24") for frame in container.decode(stream)]
        expected = np.concatenate(resized)
        assert len(decoded) == len(expected)
        # x264 at 16 px keeps less detail than at 32 px; 27 dB is still the same picture (a
        # 32 px frame given instead would not even have the shape)
        assert min(psnr(d, e) for d, e in zip(decoded, expected, strict=True)) > 27
        pixels = expected.reshape(-1, 3) / 255.0
        np.testing.assert_allclose(np.array(stats[key]["mean"]).ravel(), pixels.mean(axis=0), atol=1e-12)
        np.testing.assert_allclose(np.array(stats[key]["std"]).ravel(), pixels.std(axis=0), atol=1e-9)
        assert stats[key]["count"] == [len(expected)]


def test_image_size_is_printed_and_an_odd_one_refused(recordings, tmp_path, capsys):
    argv = ["data", "export", str(recordings), "--format", "lerobot", "--quiet", "--out"]
    assert main([*argv, str(tmp_path / "ok"), "--image-size", str(SMALL)]) == 0
    printed = capsys.readouterr().out
    assert f"static camera: resized from {SIZE}x{SIZE} to {SMALL}x{SMALL}" in printed
    assert f"wrist camera: resized from {SIZE}x{SIZE} to {SMALL}x{SMALL}" in printed
    assert main([*argv, str(tmp_path / "same"), "--image-size", str(SIZE)]) == 0
    assert "resized" not in capsys.readouterr().out  # the recorded size: nothing to say
    with pytest.raises(SystemExit) as info:
        main([*argv, str(tmp_path / "odd"), "--image-size", "15"])
    assert info.value.code == "grmg data export: image size must be an even number of pixels (H.264 in yuv420p), got 15"
    assert not (tmp_path / "odd").exists()


def test_round_trip_keeps_every_action_state_and_frame(exported, originals, tmp_path, capsys):
    code = main(
        ["data", "import", str(exported), "--format", "lerobot", "--out", str(tmp_path), "--size", str(SIZE), "--quiet"]
    )
    assert code == 0
    assert "wrote 3 episodes (2 full, 1 no_text)" in capsys.readouterr().out
    back = sorted((read_episode(p) for p in tmp_path.glob("*.mcap")), key=lambda e: e.meta.created)
    assert len(back) == len(originals)
    by_task_seed = {(e.meta.task, e.meta.seed): e for e in back}
    for original in originals:
        mine = by_task_seed[(original.meta.task, original.meta.seed)]
        m, o = mine.meta, original.meta
        assert (m.annotation, m.instruction, m.variant, m.success, m.embodiment, m.control_hz) == (
            o.annotation, o.instruction, o.variant, o.success, o.embodiment, o.control_hz)  # fmt: skip
        assert m.source == "import" and m.id != o.id
        assert len(mine) == len(original)
        np.testing.assert_array_equal(mine.actions, original.actions.astype(np.float32).astype(np.float64))
        np.testing.assert_array_equal(mine.states, original.states.astype(np.float32).astype(np.float64))
        for cam in CAMS:
            assert mine.images[cam].shape == original.images[cam].shape
            assert psnr(mine.images[cam], original.images[cam]) > 28


def test_files_roll_over_into_numbered_files(recordings, originals, tmp_path):
    """With tiny size limits every episode opens new files; LeRobot's chunk/file numbering and an
    import still hold."""
    out = tmp_path / "rolled"
    report = export_lerobot(ExportConfig(recordings, out, data_file_mb=1e-6, video_file_mb=1e-6, chunks_size=2))
    assert report.episodes == 3
    records = episodes_table(out)
    assert [(r["data/chunk_index"], r["data/file_index"]) for r in records] == [(0, 0), (0, 1), (1, 0)]
    for key in CAMS.values():
        assert [r[f"videos/{key}/from_timestamp"] for r in records] == [0.0, 0.0, 0.0]
        for r, original in zip(records, originals, strict=True):
            chunk, file = r[f"videos/{key}/chunk_index"], r[f"videos/{key}/file_index"]
            path = out / f"videos/{key}/chunk-{chunk:03d}/file-{file:03d}.mp4"
            with av.open(str(path)) as container:
                assert sum(1 for _ in container.decode(video=0)) == len(original)
    assert (out / "data/chunk-001/file-000.parquet").is_file()
    back = import_lerobot(ImportConfig(out, tmp_path / "back", image_size=SIZE))
    assert sorted(len(read_episode(p)) for p in back.paths) == sorted(len(e) for e in originals)


def test_a_dataset_without_our_arm_features_becomes_video_episodes(exported, originals, tmp_path):
    """No wrist camera: the actions cannot be an arm episode, so the text-labelled episodes become
    no_action videos (black wrist) and the one without text is left out."""
    root = tmp_path / "foreign"
    shutil.copytree(exported, root)
    info = json.loads((root / "meta/info.json").read_text())
    del info["features"]["observation.images.wrist"]
    (root / "meta/info.json").write_text(json.dumps(info))
    report = import_lerobot(ImportConfig(root, tmp_path / "rec", image_size=16))
    assert report.kind == "video" and "observation.images.wrist" in report.why
    assert dict(report.annotations) == {"no_action": 2}
    assert dict(report.left_out) == {"no text and no actions we can use": 1}
    for path in report.paths:
        episode = read_episode(path)
        assert (episode.meta.embodiment, episode.actions, episode.states) == ("video", None, None)
        assert episode.images["static"].shape[1:] == (16, 16, 3) and not episode.images["wrist"].any()
        assert episode.meta.instruction in {o.meta.instruction for o in originals}


def _reencode(path: Path, settings: VideoSettings, keep: slice = slice(None)) -> None:
    """Write a video file again with other encoder settings, keeping the frames ``keep`` selects."""
    with av.open(str(path)) as container:
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    writer = VideoFileWriter(path, frames[0].shape[:2], 10, settings)
    for image in frames[keep]:
        writer.add(image)
    writer.close()


def test_import_reads_lerobots_own_default_av1_video(exported, originals, tmp_path):
    """LeRobot records with libsvtav1 (crf 30, a keyframe every 2 frames): the same dataset with its
    videos in AV1 imports to the same episodes."""
    root = tmp_path / "av1"
    shutil.copytree(exported, root)
    for key in CAMS.values():
        _reencode(root / f"videos/{key}/chunk-000/file-000.mp4", VideoSettings(codec="libsvtav1", crf=30, gop=2))
        with av.open(str(root / f"videos/{key}/chunk-000/file-000.mp4")) as container:
            assert container.streams.video[0].codec_context.name in ("libdav1d", "av1", "libaom-av1")
    report = import_lerobot(ImportConfig(root, tmp_path / "rec", image_size=SIZE))
    back = {(e.meta.task, e.meta.seed): e for e in map(read_episode, report.paths)}
    for original in originals:
        mine = back[(original.meta.task, original.meta.seed)]
        assert len(mine) == len(original)
        np.testing.assert_array_equal(mine.actions, original.actions.astype(np.float32).astype(np.float64))
        assert psnr(mine.images["static"], original.images["static"]) > 25


def _drop_first_row(root: Path) -> None:
    path = root / "data/chunk-000/file-000.parquet"
    pq.write_table(pq.read_table(path).slice(1), path)


def _drop_a_video_frame(root: Path) -> None:
    _reencode(root / STATIC_VIDEO, VideoSettings(), keep=slice(None, -1))


def _edit_info(change):
    def edit(root: Path) -> None:
        info = json.loads((root / "meta/info.json").read_text())
        change(info)
        (root / "meta/info.json").write_text(json.dumps(info))

    return edit


def _drop_episode_column(root: Path) -> None:
    path = root / "meta/episodes/chunk-000/file-000.parquet"
    t = pq.read_table(path)
    pq.write_table(t.drop_columns(["videos/observation.images.static/from_timestamp"]), path)


BAD_FOLDERS = {
    "no info.json": (lambda root: (root / "meta/info.json").unlink(), "meta/info.json: missing"),
    "old version": (
        _edit_info(lambda i: i.update(codebase_version="v2.1")),
        "meta/info.json: field 'codebase_version' is 'v2.1'",
    ),
    "no task_index": (
        _edit_info(lambda i: i["features"].pop("task_index")),
        "meta/info.json: field 'features' has no 'task_index'",
    ),
    "no camera": (
        _edit_info(lambda i: [i["features"].pop(k) for k in CAMS.values()]),
        "meta/info.json: field 'features' has no camera stored as video",
    ),
    "no tasks": (lambda root: (root / "meta/tasks.parquet").unlink(), "meta/tasks.parquet: missing"),
    "episode column": (
        _drop_episode_column,
        "meta/episodes/chunk-000/file-000.parquet: no column 'videos/observation.images.static/from_timestamp'",
    ),
    "rows": (_drop_first_row, "data/chunk-000/file-000.parquet: episode 0 has"),
    "video frames": (_drop_a_video_frame, f"{STATIC_VIDEO}: episode 2 has"),
}


@pytest.mark.parametrize("case", list(BAD_FOLDERS))
def test_bad_folders_name_the_file_and_field(case, exported, tmp_path):
    damage, expected = BAD_FOLDERS[case]
    root = tmp_path / "bad"
    shutil.copytree(exported, root)
    damage(root)
    out = tmp_path / "rec"
    with pytest.raises(SystemExit) as info:
        main(["data", "import", str(root), "--format", "lerobot", "--out", str(out), "--quiet"])
    message = info.value.code
    assert isinstance(message, str) and "\n" not in message
    assert message.startswith(f"grmg data import: {root}/") and expected in message, message
    assert not out.exists() or not any(out.iterdir()), "a bad folder writes nothing"
    with pytest.raises(LeRobotFormatError):
        import_lerobot(ImportConfig(root, out))


def test_an_existing_out_is_refused_unless_overwrite(recordings, exported, tmp_path):
    argv = ["data", "export", str(recordings), "--format", "lerobot", "--quiet", "--out"]
    with pytest.raises(SystemExit) as info:
        main([*argv, str(exported)])
    assert "already exists; pass --overwrite" in info.value.code
    unrelated = tmp_path / "notes"
    unrelated.mkdir()
    (unrelated / "keep.txt").write_text("mine")
    with pytest.raises(SystemExit) as info:
        main([*argv, str(unrelated), "--overwrite"])
    assert "is not a LeRobot dataset" in info.value.code and (unrelated / "keep.txt").read_text() == "mine"
    copy = tmp_path / "copy"
    shutil.copytree(exported, copy)
    (copy / "stale.txt").write_text("old")
    assert main([*argv, str(copy), "--overwrite", "--variants", "A"]) == 0
    assert not (copy / "stale.txt").exists()
    info = json.loads((copy / "meta/info.json").read_text())
    assert 0 < info["total_episodes"] < 3  # only variant A this time
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temporary folder left
