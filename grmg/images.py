"""Image helpers shared by the data loaders and the models' inference calls (no torch here)."""

from __future__ import annotations

import cv2
import numpy as np


def resize_square(image: np.ndarray, size: int) -> np.ndarray:
    """Resize a square RGB image (episodes are square: the simulator's cameras and the video
    importer's crop). Area averaging when shrinking, so small training images are not aliased."""
    if image.shape[0] == size and image.shape[1] == size:
        return image
    interp = cv2.INTER_AREA if image.shape[0] > size else cv2.INTER_LINEAR
    return cv2.resize(image, (size, size), interpolation=interp)


def enlarge_for_viewing(image: np.ndarray, tile: int, min_tile: int) -> np.ndarray:
    """``image``, made of ``tile``-pixel squares, scaled up by the integer factor that makes each
    square at least ``min_tile`` pixels, every pixel repeated (no smoothing: what is shown is what
    the model made). A 16-pixel tiny-model sample is otherwise a speck in an image viewer."""
    factor = max(1, -(-min_tile // tile))
    return np.repeat(np.repeat(image, factor, axis=0), factor, axis=1)
