"""Upload video: a text-labelled video from the user's disk becomes a ``no_action`` episode.

The browser sends the file's bytes over the websocket; they are written to a temporary file with the
upload's extension (the importer picks its reader by it) and handed to
``grmg.episodes.video.import_video``, which crops and resizes the frames like our cameras. The
upload's name comes from the browser, so it is never used as a path (``..``, ``a/b``): the temporary
file is ``upload.<ext>``, and messages name the upload, not the server's temporary file. A video
needs its instruction (an episode with neither actions nor text is useless), so it is asked for
first; when it is one of a task's phrasings the episode also names the task.
"""

from __future__ import annotations

import tempfile
from pathlib import Path, PurePosixPath

import viser

from grmg.episodes.video import VIDEO_EXTENSIONS, import_video
from workbench.browser import EpisodeBrowser
from workbench.labels import match_task
from workbench.ui import Ui


def video_suffix(name: str) -> str:
    """The upload's extension, lower-cased, when the importer reads it; ValueError naming the upload
    otherwise."""
    suffix = PurePosixPath(name.replace("\\", "/")).suffix.lower()
    if suffix not in VIDEO_EXTENSIONS:
        raise ValueError(f"{name!r} is not a supported video ({', '.join(VIDEO_EXTENSIONS)})")
    return suffix


class UploadPanel:
    def __init__(self, ui: Ui, image_size: int, browser: EpisodeBrowser) -> None:
        self.folder = ui.folder
        self.image_size = image_size
        self.browser = browser
        self.status = ui.status
        arbiter, server = ui.arbiter, ui.server
        self.text = server.gui.add_text("Video instruction", initial_value="", hint="Required: what the video shows")
        self.button = server.gui.add_upload_button("Upload video", icon=viser.Icon.UPLOAD, mime_type="video/*")
        arbiter.input(self.text)
        self.button.on_upload(arbiter.command(lambda _: self.import_upload(self.button.value)))

    def import_upload(self, upload: viser.UploadedFile) -> Path:
        text = self.text.value.strip()
        if not text:
            raise ValueError(f"type the video's instruction first, then upload {upload.name!r} again")
        suffix = video_suffix(upload.name)
        with tempfile.TemporaryDirectory(prefix="grmg-upload-") as tmp:
            source = Path(tmp) / f"upload{suffix}"
            source.write_bytes(upload.content)
            try:
                path = import_video(source, text, self.folder, image_size=self.image_size, task=match_task(text))
            except (ValueError, OSError) as e:  # the importer names its source: the server's temporary file
                raise ValueError(str(e).replace(str(source), repr(upload.name))) from None
        episode_id = path.name.removesuffix(".mcap")
        self.browser.refresh(select=None)
        self.status.say(f"Imported {upload.name!r} as {episode_id} (no_action, '{text}').")
        return path
