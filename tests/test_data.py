"""Datasets on hand-made episodes whose every value is known: frame t's images are flat grey 8*t
(static) and 8*t+4 (wrist), its state and action hold t, so windows, goals and masks can be checked
by arithmetic rather than by re-running the code under test."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from grmg.datasets import (
    FrameCache,
    GoalGenDataConfig,
    GoalGenDataset,
    PolicyDataConfig,
    PolicyDataset,
    Selection,
    is_held_out,
    select_episodes,
)
from grmg.datasets.policy_dataset import continued_commands, next_keyposes
from grmg.episodes import EpisodeMeta, EpisodeWriter
from grmg.progress import bin_of_progress, progress_bin, progress_prompt
from grmg.train.sampler import PositionDataset

SIZE = 16


@dataclass
class FakeObs:
    """A synthetic observation carrying its frame index t in every field."""

    t: int
    images: dict = field(init=False)
    ee_pos: np.ndarray = field(init=False)
    ee_quat: np.ndarray = field(init=False)
    gripper: float = field(init=False)
    joints: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.images = {
            "static": np.full((SIZE, SIZE, 3), 8 * self.t, np.uint8),
            "wrist": np.full((SIZE, SIZE, 3), 8 * self.t + 4, np.uint8),
        }
        self.ee_pos = np.array([self.t, 0.0, 0.0])
        self.ee_quat = np.array([1.0, 0.0, 0.0, 0.0])
        self.gripper = 0.04
        self.joints = np.full(7, float(self.t))


def write_episode(folder: Path, eid: str, n: int, annotation: str = "full", **meta) -> Path:
    fields = dict(
        id=eid,
        annotation=annotation,
        embodiment="arm" if annotation != "no_action" else "hand",
        source="expert",
        control_hz=10.0,
        instruction="" if annotation == "no_text" else "open the drawer",
        task="open_drawer",
        variant="A",
    )
    fields.update(meta)
    with EpisodeWriter(folder, EpisodeMeta(**fields)) as w:
        for t in range(n):
            action = None if annotation == "no_action" else [t, 0, 0, 0, 0, 0, t % 2]
            w.add_frame(FakeObs(t), action)
        return w.save(success=True)


def grey(frames: np.ndarray) -> np.ndarray:
    """The frame index encoded in flat grey images (C, H, W) or (T, C, H, W)."""
    return np.round(frames.reshape(*frames.shape[:-3], -1).mean(-1)).astype(int)


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    write_episode(tmp_path, "ep-a", 12)
    write_episode(tmp_path, "ep-b", 4)  # shorter than the history
    write_episode(tmp_path, "ep-c", 9, annotation="no_text", source="play", task="")
    write_episode(tmp_path, "ep-d", 6, annotation="no_action", variant="B")
    return tmp_path


def test_progress_formulas() -> None:
    assert [progress_bin(f, 10) for f in range(10)] == [1, 2, 3, 4, 5, 6, 7, 8, 9, 9]
    assert progress_bin(0, 30) == 0 and progress_bin(29, 30) == 9
    assert bin_of_progress(0.0) == 0 and bin_of_progress(0.37) == 3 and bin_of_progress(1.0) == 9
    assert bin_of_progress(-0.2) == 0
    assert progress_prompt(" open the drawer ", 3) == "open the drawer And 30% of the instruction has been completed."
    assert progress_prompt("open the drawer", None) == "open the drawer"
    with pytest.raises(ValueError, match="frame"):
        progress_bin(10, 10)
    with pytest.raises(ValueError, match="finite"):
        bin_of_progress(float("nan"))


@pytest.mark.parametrize("cached", [False, True])
def test_goalgen_samples(folder: Path, tmp_path: Path, cached: bool) -> None:
    cache = tmp_path / "cache" if cached else None
    ds = GoalGenDataset.from_folder(folder, config=GoalGenDataConfig(image_size=8, goal_offset=(3, 3)), cache_dir=cache)
    assert sorted({e.meta.id for e in ds.episodes}) == ["ep-a", "ep-b", "ep-d"]  # text only: no no_text
    assert len(ds) == 12 + 4 + 6
    for i in range(len(ds)):
        s = ds[i]
        n = {"ep-a": 12, "ep-b": 4, "ep-d": 6}[s["episode"]]
        t = s["frame"]
        assert s["image"].shape == (3, 8, 8) and s["image"].dtype == np.uint8
        assert grey(s["image"]) == 8 * t
        assert s["goal_frame"] == min(t + 3, n - 1) and grey(s["goal"]) == 8 * s["goal_frame"]
        assert s["progress_bin"] == min(9, int((t + 1) / n * 10))
        assert s["instruction"] == "open the drawer"
    if cached:
        assert len(list((tmp_path / "cache").glob("*.npy"))) == 3


def test_goal_offset_draws_are_in_range_and_repeatable(folder: Path) -> None:
    cfg = GoalGenDataConfig(image_size=8, goal_offset=(2, 5), seed=7)
    ds = GoalGenDataset.from_folder(folder, config=cfg)
    offsets = [ds[i]["goal_frame"] - ds[i]["frame"] for i in range(12)]  # ep-a frames 0..11
    assert all(2 <= o <= 5 for o in offsets[:6]) and len(set(offsets[:6])) > 1
    assert offsets == [ds[i]["goal_frame"] - ds[i]["frame"] for i in range(12)]


@pytest.mark.parametrize("cached", [False, True])
def test_policy_windows_and_masks(folder: Path, tmp_path: Path, cached: bool) -> None:
    cfg = PolicyDataConfig(image_size=8, history=5, chunk=3, future_offset=3, goal_range=(1, 25), truncate=False)
    cache = tmp_path / "cache" if cached else None
    ds = PolicyDataset.from_folder(folder, config=cfg, cache_dir=cache)
    assert sorted({e.meta.id for e in ds.episodes}) == ["ep-a", "ep-b", "ep-c"]  # actions only
    assert len(ds) == (12 - 5 + 1) + 1 + (9 - 5 + 1)
    by_start = {(ds[i]["episode"], ds[i]["start"]): ds[i] for i in range(len(ds))}

    w = by_start[("ep-a", 6)]  # window frames 6..10 of 12
    assert list(grey(w["static"])) == [8 * t for t in range(6, 11)]
    assert list(grey(w["wrist"])) == [8 * t + 4 for t in range(6, 11)]
    assert w["states"][:, 0].tolist() == [6, 7, 8, 9, 10]
    assert w["step_mask"].all()
    assert w["actions"][0, :, 0].tolist() == [6, 7, 8]
    assert w["action_mask"][-1].tolist() == [True, True, False]  # step 10: actions 10, 11, (12 is past the end)
    assert w["actions"][-1, :, 0].tolist() == [10, 11, 0]
    assert w["keypose"][:, 0].tolist() == [7, 8, 9, 10, 11]  # the gripper command flips every step
    assert list(grey(w["future_static"])) == [8 * min(t + 3, 11) for t in range(6, 11)]
    assert w["future_static_mask"].tolist() == [True, True, True, False, False]  # 9+3=12 is past the end
    assert w["future_wrist_mask"].tolist() == w["future_static_mask"].tolist()  # an arm has a wrist camera
    assert np.allclose(w["progress"], [(t + 1) / 12 for t in range(6, 11)])
    assert w["progress_mask"].all()
    assert 11 <= w["goal_frame"] <= 11 and grey(w["goal"]) == 88  # 1-25 after frame 10, clamped to 11

    short = by_start[("ep-b", 0)]  # 4 frames, history 5
    assert short["step_mask"].tolist() == [True, True, True, True, False]
    assert short["states"][:, 0].tolist() == [0, 1, 2, 3, 3]  # padding repeats the last frame
    assert not short["action_mask"][4].any() and not short["future_static_mask"][4]
    assert short["goal_frame"] == 3

    play = by_start[("ep-c", 0)]
    assert play["instruction"] == "" and not play["progress_mask"].any()

    first = by_start[("ep-a", 0)]
    assert 5 <= first["goal_frame"] <= 11 and grey(first["goal"]) == 8 * first["goal_frame"]


def test_next_keypose_is_where_the_gripper_command_next_changes() -> None:
    grip = np.array([1, 1, 1, 0, 0, 0, 1, 1], dtype=np.float32)  # open, close at 3, open again at 6
    actions = np.zeros((8, 7), np.float32)
    actions[:, 6] = grip
    states = np.zeros((8, 15), np.float32)
    states[:, 0] = np.arange(8) * 0.1  # x marks the step
    assert np.allclose(next_keyposes(actions, states)[:, 0], [0.3, 0.3, 0.3, 0.6, 0.6, 0.6, 0.7, 0.7])
    actions[:, 6] = 0.0  # a command that never changes: the episode's last pose throughout
    assert np.allclose(next_keyposes(actions, states)[:, 0], 0.7)


def test_a_continued_keypose_is_the_one_the_agent_holds_through_its_phase() -> None:
    """The agent latches a keypose at the step after each flip and holds it up to the step that flips
    the command again: with keypose_phase="continued" each training step is given that keypose and the
    command it continues, so the step that closes reads the closing point, where the arm is."""
    grip = np.array([1, 1, 1, 0, 0, 0, 1, 1], dtype=np.float32)  # open, close at 3, open again at 6
    actions = np.zeros((8, 7), np.float32)
    actions[:, 6] = grip
    states = np.zeros((8, 15), np.float32)
    states[:, 0] = np.arange(8) * 0.1
    assert np.allclose(next_keyposes(actions, states, continued=True)[:, 0], [0.3, 0.3, 0.3, 0.3, 0.6, 0.6, 0.6, 0.7])
    assert continued_commands(actions).tolist() == [1, 1, 1, 1, 0, 0, 0, 1]
    latched, held = [], None
    for t in range(8):  # the agent's rule, with a locator that knows every phase's true keypose
        if t == 0 or grip[t - 1] != grip[max(t - 2, 0)]:  # a task's start, or the last action flipped
            command = grip[max(t - 1, 0)]
            changes = [u for u in range(t, 8) if grip[u] != command]
            held = states[changes[0] if changes else 7, 0]
        latched.append(held)
    assert np.allclose(latched, next_keyposes(actions, states, continued=True)[:, 0])


def test_each_window_step_carries_the_command_its_keypose_phase_belongs_to(folder: Path) -> None:
    shape = dict(image_size=8, history=5, chunk=3, truncate=False)
    own = PolicyDataset.from_folder(folder, config=PolicyDataConfig(**shape))
    continued = PolicyDataset.from_folder(folder, config=PolicyDataConfig(**shape, keypose_phase="continued"))
    i = next(i for i in range(len(own)) if own.index[i].tolist() == [0, 2])  # ep-a, steps 2..6
    mine, theirs = own[i], continued[i]  # the fixture's gripper command flips at every step (t % 2)
    assert mine["command"].tolist() == mine["actions"][:, 0, 6].tolist() == [0, 1, 0, 1, 0]
    assert theirs["command"].tolist() == [1, 0, 1, 0, 1]  # each step's predecessor's
    assert np.allclose(theirs["keypose"], theirs["states"][:, :3])  # every step changes the command, where it is
    with pytest.raises(ValueError, match="keypose_phase"):
        PolicyDataConfig(keypose_phase="next")


def test_truncated_windows_anchor_the_goal_to_their_last_kept_step(folder: Path) -> None:
    ds = PolicyDataset.from_folder(folder, config=PolicyDataConfig(image_size=8, history=5, chunk=3))
    i = next(i for i in range(len(ds)) if ds.index[i].tolist() == [0, 2])  # ep-a, frames 2..6 of 12
    kept_seen = set()
    for draw in range(60):
        np.random.seed(draw)
        w = ds[i]
        kept = int(w["step_mask"].sum())
        kept_seen.add(kept)
        assert w["step_mask"].tolist() == [t < kept for t in range(5)]
        for key in ("progress_mask", "future_static_mask", "future_wrist_mask"):
            assert not w[key][kept:].any(), key
        assert not w["action_mask"][kept:].any() and w["action_mask"][:kept, 0].all()
        assert 2 + kept <= w["goal_frame"] <= min(2 + kept - 1 + 25, 11)  # 1-25 after the last kept step
    assert kept_seen == {1, 2, 3, 4, 5}


@pytest.mark.parametrize("dropout", [0.0, 0.5, 1.0])
def test_goal_dropout_gives_a_share_of_windows_their_own_last_frame_as_goal(folder: Path, dropout: float) -> None:
    cfg = PolicyDataConfig(image_size=8, history=3, chunk=2, truncate=False, goal_dropout=dropout)
    ds = PolicyDataset.from_folder(folder, config=cfg)
    i = next(i for i in range(len(ds)) if ds.index[i].tolist() == [0, 2])  # ep-a, frames 2..4 of 12
    np.random.seed(0)
    goals = [ds[i]["goal_frame"] for _ in range(200)]
    own = sum(g == 4 for g in goals) / len(goals)  # never drawn otherwise: goals are 1-25 steps ahead
    assert own == dropout if dropout in (0.0, 1.0) else 0.35 < own < 0.65
    assert all(4 <= g <= 11 for g in goals)
    with pytest.raises(ValueError, match="goal_dropout"):
        PolicyDataConfig(goal_dropout=1.5)


def test_goal_offsets_change_from_epoch_to_epoch(folder: Path) -> None:
    ds = PolicyDataset.from_folder(folder, config=PolicyDataConfig(image_size=8, history=2, chunk=2, truncate=False))
    stream = PositionDataset(ds, seed=3)
    n = len(ds)
    goals = {}  # window -> goal frames served over 6 epochs
    for position in range(6 * n):
        sample = stream[position]
        goals.setdefault((sample["episode"], sample["start"]), set()).add(sample["goal_frame"])
    long_windows = [g for (eid, start), g in goals.items() if eid == "ep-a" and start < 5]
    assert all(len(g) > 1 for g in long_windows)  # the same window met other goals in other epochs
    assert [stream[p]["goal_frame"] for p in range(n)] == [stream[p]["goal_frame"] for p in range(n)]  # reproducible


def test_policy_batches_collate(folder: Path) -> None:
    ds = PolicyDataset.from_folder(folder, config=PolicyDataConfig(image_size=8, history=4, chunk=2))
    batch = next(iter(DataLoader(ds, batch_size=4, shuffle=False)))
    assert batch["static"].shape == (4, 4, 3, 8, 8) and batch["static"].dtype == torch.uint8
    assert batch["actions"].shape == (4, 4, 2, 7) and batch["action_mask"].dtype == torch.bool
    assert batch["goal"].shape == (4, 3, 8, 8) and len(batch["instruction"]) == 4


def test_cached_and_uncached_frames_agree(folder: Path, tmp_path: Path) -> None:
    cfg = PolicyDataConfig(image_size=12, history=3, chunk=2)
    plain = PolicyDataset.from_folder(folder, config=cfg)
    cached = PolicyDataset.from_folder(folder, config=cfg, cache_dir=tmp_path / "c")
    again = PolicyDataset.from_folder(folder, config=cfg, cache_dir=tmp_path / "c")  # reads the existing entries

    def item(ds: PolicyDataset, i: int) -> dict:
        np.random.seed(i)  # the goal and the truncation are drawn per access
        return ds[i]

    for i in range(len(plain)):
        a, b, c = item(plain, i), item(cached, i), item(again, i)
        for key in ("static", "wrist", "goal", "future_wrist"):
            assert np.array_equal(a[key], b[key]) and np.array_equal(b[key], c[key])


def test_cache_key_ignores_labels_but_not_content(folder: Path, tmp_path: Path) -> None:
    [(_, meta)] = [pm for pm in select_episodes(folder).episodes if pm[1].id == "ep-a"]
    cache = FrameCache(tmp_path / "c")
    relabelled = meta.with_(instruction="pull the drawer open")
    assert cache.paths(meta, 12, 8, ("static",)) == cache.paths(relabelled, 12, 8, ("static",))
    assert cache.paths(meta, 12, 8, ("static",)) != cache.paths(meta, 13, 8, ("static",))
    assert cache.paths(meta, 12, 8, ("static",)) != cache.paths(meta, 12, 16, ("static",))


def test_selection_filters(folder: Path) -> None:
    write_episode(folder, "ep-e", 3, variant="C", task="close_drawer", instruction="close the drawer")
    ids = lambda sel: [m.id for _, m in select_episodes(folder, sel).episodes]  # noqa: E731
    assert ids(Selection()) == ["ep-a", "ep-b", "ep-c", "ep-d", "ep-e"]
    assert ids(Selection(annotations=("no_text",))) == ["ep-c"]
    assert ids(Selection(variants=("B", "C"))) == ["ep-d", "ep-e"]
    assert ids(Selection(tasks=("close_drawer",))) == ["ep-e"]
    train, held = ids(Selection(split="train", holdout=0.5)), ids(Selection(split="heldout", holdout=0.5))
    assert sorted(train + held) == ids(Selection()) and not set(train) & set(held)
    assert held == [i for i in ids(Selection()) if is_held_out(i, 0.5)]
    with pytest.raises(ValueError, match="annotations"):
        Selection(annotations=("labelled",))
    with pytest.raises(ValueError, match="fraction"):
        Selection(fraction=0.0)
    with pytest.raises(ValueError, match="none of"):
        PolicyDataset.from_folder(folder, Selection(annotations=("no_action",)))


def test_ten_percent_keeps_the_first_full_episodes_of_each_task(tmp_path: Path) -> None:
    for i in range(20):
        write_episode(tmp_path, f"open-{i:02d}", 2)
    for i in range(7):
        write_episode(tmp_path, f"close-{i:02d}", 2, task="close_drawer", instruction="close the drawer")
    for i in range(5):
        write_episode(tmp_path, f"play-{i:02d}", 2, annotation="no_text", source="play", task="")
    kept = [m.id for _, m in select_episodes(tmp_path, Selection(fraction=0.1)).episodes]
    assert kept == ["close-00", *[f"open-{i:02d}" for i in range(2)], *[f"play-{i:02d}" for i in range(5)]]


def test_unreadable_files_are_skipped_and_reported(folder: Path) -> None:
    (folder / "junk.mcap").write_bytes(b"not an mcap file at all")
    good = folder / "ep-a.mcap"
    (folder / "torn.mcap").write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    ds = GoalGenDataset.from_folder(folder)
    assert len(ds.episodes) == 3
    assert sorted(p.name for p, _ in ds.skipped) == ["junk.mcap", "torn.mcap"]
    assert all(reason for _, reason in ds.skipped)


def test_datasets_refuse_unusable_episodes(folder: Path) -> None:
    ds = GoalGenDataset.from_folder(folder)
    play = PolicyDataset.from_folder(folder, Selection(annotations=("no_text",))).episodes
    with pytest.raises(ValueError, match="instruction"):
        GoalGenDataset(play)
    with pytest.raises(ValueError, match="actions"):
        PolicyDataset([e for e in ds.episodes if e.meta.id == "ep-d"])
