"""An image's width and height from its file header, read before anything is decoded.

An imported image folder is untrusted input: a few hundred bytes of PNG can claim to be 100000 x
100000 pixels, and decoding it would ask for 30 GB (OpenCV refuses with an assertion instead, as an
exception naming no file). Reading the size from the header costs a few bytes, so ``import-video``
refuses such a file by name before decoding it. PNG keeps the size in its first chunk; JPEG keeps it
in the start-of-frame segment, found by walking the segment lengths.
"""

from __future__ import annotations

import struct
from pathlib import Path

MAX_PIXELS = 1 << 26  # 67 megapixels, twice an 8K UHD frame: more than any camera frame we import
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# JPEG start-of-frame markers (baseline, progressive, lossless, arithmetic), which carry the size.
JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
JPEG_STANDALONE = frozenset(range(0xD0, 0xDA)) | {0x01}  # markers without a length field


def header_size(path: Path) -> tuple[int, int] | None:
    """(width, height) from a PNG or JPEG header, or None when the header does not say (the decoder
    then decides whether the file is an image at all)."""
    with open(path, "rb") as fh:
        head = fh.read(24)
        if head.startswith(PNG_SIGNATURE) and head[12:16] == b"IHDR":
            width, height = struct.unpack(">II", head[16:24])
            return width, height
        if head.startswith(b"\xff\xd8"):
            fh.seek(2)
            return _jpeg_size(fh)
    return None


def _jpeg_size(fh) -> tuple[int, int] | None:
    while True:
        byte = fh.read(1)
        if byte != b"\xff":
            return None
        marker = fh.read(1)
        while marker == b"\xff":  # fill bytes
            marker = fh.read(1)
        if not marker or marker[0] == 0xDA:  # end of file, or image data starts before any frame header
            return None
        if marker[0] in JPEG_STANDALONE:
            continue
        length_bytes = fh.read(2)
        if len(length_bytes) < 2:
            return None
        (length,) = struct.unpack(">H", length_bytes)
        if marker[0] in JPEG_SOF:
            frame = fh.read(5)
            if len(frame) < 5:
                return None
            height, width = struct.unpack(">HH", frame[1:5])
            return width, height
        fh.seek(length - 2, 1)


def check_pixels(path: Path, width: int, height: int) -> None:
    """ValueError naming the file when a frame of this size is too large to import."""
    if width * height > MAX_PIXELS:
        raise ValueError(
            f"{path}: claims {width}x{height} pixels, more than the {MAX_PIXELS:,} an imported frame may have "
            "(a corrupt or malicious file?)"
        )
