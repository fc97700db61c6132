"""The episode browser: the folder's episodes as a table, one selected for replay with a timeline.

The listing reads only the MCAP summaries (``list_episodes``), so it stays quick for a large folder;
it is refreshed after every save, relabel, delete, restore and upload, and on demand (episodes made
by ``grmg data generate`` appear after Refresh). A file that is not a usable episode is listed with
the reason and cannot be selected.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import viser

from grmg.episodes.folder import EpisodeEntry, list_episodes
from workbench.markup import nowrap, plain
from workbench.replay import ReplayPlayer
from workbench.ui import Ui

LIVE = "(live scene)"
TABLE_ROWS = 25


def _success(entry: EpisodeEntry) -> str:
    meta = entry.meta
    if meta is None or meta.success is None:
        return "–"
    return "yes" if meta.success else "no"


def option_label(entry: EpisodeEntry) -> str:
    """One dropdown line; the id makes it unique."""
    meta = entry.meta
    if meta is None or entry.error:
        return f"{entry.id} · unreadable"
    text = meta.instruction or "(no text)"
    return f"{entry.id} · {meta.annotation} · {text[:40]} · {entry.frames} fr"


def table(entries: list[EpisodeEntry]) -> str:
    """Markdown table of the newest episodes: full id, annotation, instruction, length, success. The
    id and the length never wrap (only the instruction may); every text from a file is escaped."""
    if not entries:
        return "No episodes yet: press Record, or upload a video."
    rows = ["| episode | annotation | instruction | length | success |", "|---|---|---|---|---|"]
    for entry in reversed(entries[-TABLE_ROWS:]):
        meta = entry.meta
        if meta is None or entry.error:
            rows.append(f"| {nowrap(entry.id)} | – | unreadable: {plain(entry.error)} | – | – |")
            continue
        flags = " (interrupted)" if meta.interrupted else " (recovered)" if meta.recovered else ""
        text = plain(meta.instruction) if meta.instruction else "_no text_"
        rows.append(
            f"| {nowrap(entry.id)} | {meta.annotation}{flags} | {text} | "
            f"{nowrap(f'{entry.frames} fr, {entry.duration_s:.1f} s')} | {_success(entry)} |"
        )
    more = f"\n\n{len(entries) - TABLE_ROWS} older episodes are in the dropdown." if len(entries) > TABLE_ROWS else ""
    return "\n".join(rows) + more


def details(entry: EpisodeEntry) -> str:
    meta = entry.meta
    if meta is None or entry.error:
        return f"**{plain(entry.id)}** cannot be replayed: {plain(entry.error)}"
    lines = [
        f"**{meta.id}** — {meta.annotation}, {meta.embodiment}, from {meta.source}",
        f"Instruction: {plain(meta.instruction) or '_none_'}" + (f" (task {plain(meta.task)})" if meta.task else ""),
        f"{entry.frames} frames at {meta.control_hz:g} Hz, variant {plain(meta.variant) or '–'}, seed {meta.seed}, "
        f"success {_success(entry)}" + (", interrupted" if meta.interrupted else ""),
    ]
    if meta.embodiment == "arm":
        lines.append("The 3D view poses the arm from the recorded joints; objects are not in the episode format.")
    return "  \n".join(lines)


class EpisodeBrowser:
    def __init__(self, ui: Ui, player: ReplayPlayer) -> None:
        self.folder = ui.folder
        self.player = player
        self.entries: dict[str, EpisodeEntry] = {}
        self.selected: EpisodeEntry | None = None
        self.selection_listeners: list[Callable[[EpisodeEntry | None], None]] = []
        self._lock = threading.RLock()
        self._ids_of_options: dict[str, str] = {}
        self._quiet = False
        gui, arbiter = ui.server.gui, ui.arbiter
        self.list = gui.add_markdown("")
        self.refresh_button = gui.add_button("Refresh", icon=viser.Icon.REFRESH)
        self.choice = gui.add_dropdown("Episode", (LIVE,), initial_value=LIVE)
        self.info = gui.add_markdown("")
        self.timeline = gui.add_slider("Frame", min=0, max=1, step=1, initial_value=0, visible=False)
        self.play = gui.add_button("Play / pause", icon=viser.Icon.PLAYER_PLAY, visible=False)
        self.live = gui.add_button("Back to live", icon=viser.Icon.ARROW_BACK, visible=False)
        self.refresh_button.on_click(arbiter.command(lambda _: self.refresh()))
        arbiter.input(self.choice, self._chosen)
        arbiter.input(self.timeline, self._scrubbed)
        self.play.on_click(
            arbiter.command(lambda _: self.player.pause() if self.player.playing else self.player.play())
        )
        self.live.on_click(arbiter.command(lambda _: self.select(None)))
        player.frame_listeners.append(self._played)

    def refresh(self, select: str | None = None) -> None:
        """Re-read the folder; keep (or switch to) a selection that still exists, else go live."""
        with self._lock:
            listed = list_episodes(self.folder)
            self.entries = {e.id: e for e in listed}
            self._ids_of_options = {option_label(e): e.id for e in reversed(listed)}
            self.list.content = table(listed)
            keep = select or (self.selected.id if self.selected else None)
            self._quiet = True  # new options reset the value: not a choice of the operator's
            try:
                self.choice.options = (LIVE, *self._ids_of_options)
            finally:
                self._quiet = False
            if keep in self.entries and keep == (self.selected.id if self.selected else None):
                self.selected = self.entries[keep]  # the same episode, relabelled: keep replaying it
                self._quiet = True
                try:
                    self.choice.value = option_label(self.selected)
                finally:
                    self._quiet = False
                self.info.content = details(self.selected)
            else:
                self.select(keep if keep in self.entries else None)

    def select(self, episode_id: str | None) -> None:
        """Replay an episode (None: back to the live scene)."""
        with self._lock:
            entry = self.entries.get(episode_id) if episode_id else None
            if episode_id and entry is None:
                raise ValueError(f"no episode {episode_id!r} in {self.folder} (press Refresh)")
            if entry is not None and entry.error:
                raise ValueError(details(entry))
            if entry is None:
                self.player.back_to_live()
            else:
                episode = self.player.load(entry.path)
                self.timeline.max = max(1, len(episode) - 1)
                self.timeline.value = 0
            self.selected = entry
            self.info.content = details(entry) if entry else ""
            for handle in (self.timeline, self.play, self.live):
                handle.visible = entry is not None
            value = option_label(entry) if entry else LIVE
            if self.choice.value != value:
                self.choice.value = value
        for listener in self.selection_listeners:
            listener(entry)

    def toggle_play(self) -> None:
        if self.player.playing:
            self.player.pause()
        else:
            self.player.play()

    def _chosen(self, option: str) -> None:
        if self._quiet:
            return
        episode_id = self._ids_of_options.get(option)
        if option != LIVE and episode_id is None:
            raise ValueError(f"unknown episode {option!r}")
        if episode_id != (self.selected.id if self.selected else None):
            self.select(episode_id)

    def _scrubbed(self, frame: int) -> None:
        if frame != self.player.frame:
            self.player.show(frame)

    def _played(self, frame: int) -> None:
        self.timeline.value = frame
