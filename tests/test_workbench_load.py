"""benchmarks/speed/workbench_load.py at small scale: two scripted tabs watch while a third drags the arm
and records for 20 s. Asserted: one frame per control step (as many frames as steps ran while
recording, each frame the state the previous step ended in) and a saved episode that verifies.
The benchmark's rates and memory figures are reported by the script, never asserted here."""

from __future__ import annotations

import json
import sys
from dataclasses import asdict
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks" / "speed"))

from workbench_load import LoadRun, LoadSettings, loop_rate, rss_trend

from grmg.episodes import read_episode


def test_every_control_step_is_one_frame_of_a_verified_episode_while_tabs_watch(tmp_path: Path) -> None:
    result = LoadRun(LoadSettings(tabs=2, watch_s=20.0, long_s=0.0, rss_every_s=2.0), tmp_path).run()
    (recording,) = result.recordings
    assert recording.recorded_steps > 20  # the loop ran throughout (about 200 steps at 10 Hz)
    assert recording.frames == recording.recorded_steps and recording.frames_minus_steps == 0
    assert recording.states_match
    assert recording.verify["error"] == "" and recording.verify["frames"] == recording.frames
    episode = read_episode(recording.path, decode_images=False)
    assert len(episode) == recording.frames and episode.meta.source == "teleop" and not episode.meta.interrupted
    assert all(mb > 0 for mb in result.received_mb) and len(result.received_mb) == 2  # both tabs were sent the view
    assert sorted(p.name for p in tmp_path.iterdir()) == [Path(recording.path).name]
    json.dumps(asdict(result))  # the benchmark writes all of it as JSON


def test_the_rate_and_memory_summaries():
    rate = loop_rate([i * 0.1 for i in range(201)] + [20.3], hz=10.0)
    assert rate["steps"] == 202 and rate["late_steps"] == 1 and rate["max_gap_ms"] == pytest.approx(300)
    assert rate["windows"] == 2 and rate["windows_within_5pct"] == 2
    trend = rss_trend([(0.0, 100.0), (60.0, 102.0), (120.0, 104.0)])
    assert trend["growth_mb"] == 4.0 and trend["slope_mb_per_min"] == pytest.approx(2.0)
