"""benchmarks/studies/lerobot_act.py's resumable work folder, on real generated episodes exported by
the real exporter (no LeRobot side environment needed: only the export step runs)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks" / "studies"))
import lerobot_act

from grmg.generation import GenerateConfig, generate


def test_an_export_is_reused_only_while_its_source_folder_holds_the_same_episodes(tmp_path) -> None:
    data, work = tmp_path / "data", tmp_path / "work"
    work.mkdir()
    generate(GenerateConfig(data, 2, tasks=("open_drawer", "turn_on_light"), image_size=32, seed=1))
    args = argparse.Namespace(data=data, tasks=None, variants="A,B,C", image_size=32)
    first = lerobot_act.export(args, work)
    assert first["episodes"] == 2 and first["selection"]["source_episodes"] == 2
    assert lerobot_act.export(args, work) == first  # the same folder: reused
    generate(GenerateConfig(data, 1, tasks=("open_drawer",), image_size=32, seed=2))  # one more episode since
    with pytest.raises(SystemExit, match=r"'source_episodes': 2.*'source_episodes': 3"):
        lerobot_act.export(args, work)
