"""Importing real videos (written with OpenCV's mp4v, MJPG and VP8 encoders) and image folders as
no_action episodes, and the clear errors for inputs that cannot become one."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from grmg.episodes import import_video, list_episodes, read_episode
from grmg.episodes.image_header import header_size

W, H = 96, 64  # landscape: the centre crop keeps the middle 64 columns


def frame(i: int, w: int = W, h: int = H) -> np.ndarray:
    """RGB frame: grey margins left and right, a centre square whose red level encodes the frame index."""
    img = np.full((h, w, 3), 128, np.uint8)
    side = min(w, h)
    left, top = (w - side) // 2, (h - side) // 2
    img[top : top + side, left : left + side] = (min(255, 20 * i), 40, 200)
    return img


def write_video(path: Path, codec: str, n: int, fps: float = 15.0) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*codec), fps, (W, H))
    assert writer.isOpened(), f"OpenCV cannot write {codec} here"
    for i in range(n):
        writer.write(cv2.cvtColor(frame(i), cv2.COLOR_RGB2BGR))
    writer.release()
    return path


def red_levels(images: np.ndarray) -> np.ndarray:
    return images[:, :, :, 0].reshape(len(images), -1).mean(axis=1)


@pytest.mark.parametrize(("name", "codec"), [("clip.mp4", "mp4v"), ("clip.avi", "MJPG"), ("clip.webm", "VP80")])
def test_video_becomes_a_no_action_episode(tmp_path, name, codec):
    source = write_video(tmp_path / name, codec, n=9)
    path = import_video(source, "  wipe the table ", tmp_path / "rec", image_size=32, task="wipe", variant="B")
    ep = read_episode(path)
    m = ep.meta
    assert (m.annotation, m.embodiment, m.source, m.instruction, m.task, m.variant) == (
        "no_action",
        "video",
        "import",
        "wipe the table",
        "wipe",
        "B",
    )
    assert m.control_hz == 15.0 and m.success is None and ep.actions is None and ep.states is None
    assert len(ep) == 9 and ep.images["static"].shape == (9, 32, 32, 3)
    steps = ep.timestamps_ns - ep.timestamps_ns[0]
    assert np.all(np.abs(steps - np.arange(9) * 1e9 / 15) <= 1)
    # The centre square was kept (no grey margin), in order, colours close to the source.
    static = ep.images["static"].astype(float)
    assert np.abs(static[..., 1].mean() - 40) < 12 and np.abs(static[..., 2].mean() - 200) < 12
    assert np.allclose(red_levels(ep.images["static"]), [20 * i for i in range(9)], atol=12)
    # No wrist view in a video: the wrist channel holds black frames (documented in recordings/README.md).
    assert ep.images["wrist"].shape == (9, 32, 32, 3) and ep.images["wrist"].max() <= 2
    (entry,) = list_episodes(tmp_path / "rec")
    assert entry.ok and entry.frames == 9 and entry.duration_s == pytest.approx(9 / 15)


def test_fps_override_and_subsampling(tmp_path):
    source = write_video(tmp_path / "fast.mp4", "mp4v", n=12, fps=30.0)
    ep = read_episode(import_video(source, "push the block", tmp_path, image_size=16, max_hz=10))
    assert ep.meta.control_hz == 10.0 and len(ep) == 4  # frames 0, 3, 6, 9
    assert np.allclose(red_levels(ep.images["static"]), [0, 60, 120, 180], atol=12)
    ep = read_episode(import_video(source, "push the block", tmp_path, image_size=16, fps=24))
    assert ep.meta.control_hz == 24.0 and len(ep) == 12


def test_image_folder_in_natural_name_order(tmp_path):
    images = tmp_path / "frames"
    images.mkdir()
    for i in (1, 2, 10):  # frame10 sorts after frame2
        ext = "jpg" if i == 2 else "png"
        sized = frame(i * 5, w=50 + 10 * i, h=40)  # every image a different size: each is cropped on its own
        cv2.imwrite(str(images / f"frame{i}.{ext}"), cv2.cvtColor(sized, cv2.COLOR_RGB2BGR))
    (images / ".DS_Store").write_bytes(b"hidden files are ignored")
    ep = read_episode(import_video(images, "stack the blocks", tmp_path / "rec", image_size=24))
    assert ep.meta.control_hz == 10.0 and len(ep) == 3 and ep.images["static"].shape == (3, 24, 24, 3)
    assert np.allclose(red_levels(ep.images["static"]), [100, 200, 255], atol=10)
    assert read_episode(import_video(images, "stack", tmp_path / "rec", fps=2.5)).meta.control_hz == 2.5


def no_files_written(folder: Path) -> bool:
    return not folder.exists() or not any(folder.rglob("*.mcap*"))


def test_inputs_that_cannot_become_an_episode(tmp_path):
    out = tmp_path / "rec"
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(np.random.default_rng(0).bytes(5000))
    notes = tmp_path / "notes.txt"
    notes.write_text("hello")
    empty = tmp_path / "empty"
    empty.mkdir()
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    cv2.imwrite(str(mixed / "a.png"), frame(0))
    (mixed / "b.bmp").write_bytes(b"BM")
    broken = tmp_path / "broken"
    broken.mkdir()
    cv2.imwrite(str(broken / "a.png"), frame(0))
    (broken / "b.png").write_bytes(b"not a png at all")
    zero = write_video(tmp_path / "zero.avi", "MJPG", n=0)
    cases = [
        (junk, "junk.mp4"),
        (notes, r"notes\.txt: not a supported video"),
        (empty, "empty: no images"),
        (mixed, r"b\.bmp"),
        (broken, r"b\.png: cannot decode"),
        (zero, "zero.avi"),
        (tmp_path / "missing.mp4", "missing.mp4: no such file"),
    ]
    for source, match in cases:
        with pytest.raises((ValueError, OSError), match=match):
            import_video(source, "open the drawer", out)
        assert no_files_written(out), f"{source} left files behind"
    good = write_video(tmp_path / "ok.mp4", "mp4v", n=2)
    for bad_label, match in (("", "empty"), ("x" * 501, "500"), ("a\nb", "control")):
        with pytest.raises(ValueError, match=match):
            import_video(good, bad_label, out)
    with pytest.raises(ValueError, match="image_size"):
        import_video(good, "ok", out, image_size=0)
    with pytest.raises(ValueError, match="fps"):
        import_video(good, "ok", out, fps=-1)
    assert no_files_written(out)


def png_claiming(path: Path, width: int, height: int) -> Path:
    """A well-formed PNG header (CRCs right) that claims ``width`` x ``height``, with a few bytes of data."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    body = chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(b"\0" * 1000)) + chunk(b"IEND", b"")
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + body)
    return path


def jpeg_claiming(path: Path, width: int, height: int) -> Path:
    """A real JPEG whose start-of-frame segment is rewritten to claim ``width`` x ``height``."""
    data = bytearray(cv2.imencode(".jpg", frame(0))[1].tobytes())
    sof = data.index(b"\xff\xc0")
    data[sof + 5 : sof + 9] = struct.pack(">HH", height, width)
    path.write_bytes(bytes(data))
    return path


def test_header_sizes_are_read_without_decoding(tmp_path):
    for ext in (".png", ".jpg"):
        cv2.imwrite(str(tmp_path / f"real{ext}"), frame(0))
        assert header_size(tmp_path / f"real{ext}") == (W, H)
    assert header_size(jpeg_claiming(tmp_path / "big.jpg", 60000, 50000)) == (60000, 50000)
    (tmp_path / "junk.png").write_bytes(b"not a png at all")
    assert header_size(tmp_path / "junk.png") is None


def test_decompression_bombs_are_refused_by_name_before_decoding(tmp_path):
    out = tmp_path / "rec"
    for name, make in (("bomb.png", png_claiming), ("bomb.jpg", jpeg_claiming)):
        folder = tmp_path / name.replace(".", "_")
        folder.mkdir()
        cv2.imwrite(str(folder / "a.png"), frame(0))
        make(folder / name, 100000 if name.endswith("png") else 60000, 60000)
        with pytest.raises(ValueError, match=rf"{name}: claims \d+x60000 pixels, more than"):
            import_video(folder, "open the drawer", out)
        assert no_files_written(out)


def test_output_folder_that_is_a_file_is_named(tmp_path):
    taken = tmp_path / "taken"
    taken.write_text("a file, not a folder")
    with pytest.raises(NotADirectoryError, match=rf"{taken}: is a file, not a folder"):
        import_video(write_video(tmp_path / "ok.mp4", "mp4v", n=2), "wave", taken)
    assert taken.read_text() == "a file, not a folder"
