"""The side panel's live ``static`` and ``wrist`` camera images (and a replayed episode's frames)."""

from __future__ import annotations

import numpy as np
import viser

from grmg.sim.cameras import CAMERAS


class CameraPanel:
    def __init__(self, server: viser.ViserServer, image_size: int) -> None:
        blank = np.zeros((image_size, image_size, 3), dtype=np.uint8)
        self.images = {cam: server.gui.add_image(blank, label=cam, format="jpeg") for cam in CAMERAS}

    def show(self, images: dict[str, np.ndarray]) -> None:
        for cam, handle in self.images.items():
            if cam in images:
                handle.image = images[cam]
