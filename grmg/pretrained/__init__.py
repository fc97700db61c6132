"""The checkpoints shipped inside the package, so a fresh install can run the GR-MG agent untrained.

``default`` names the ``cpu`` goal generator and the ``cpu`` policy (frozen ImageNet backbone) trained
on this project's expert data (variants A-C, all 20 tasks); ``grmg/pretrained/default/MODEL_CARD.md`` says how
they were trained and how well they do. They are ordinary checkpoint folders (config.json +
model.safetensors, weights stored as float16 to halve the download, loaded into float32 models), so
everything that takes a checkpoint path also takes them. The name is resolved where the agent is
built (grmg.agents.factory), which is what `grmg rollout`, `grmg eval --agent grmg` and the
workbench's Run policy panel all use; a local folder that happens to be called ``default`` is
reached as ``./default``.
"""

from __future__ import annotations

from pathlib import Path

NAMES = ("default",)
KINDS = ("policy", "goalgen")
ROOT = Path(__file__).parent


def pretrained_dir(name: str, kind: str) -> Path:
    """The shipped checkpoint folder of ``kind`` ("policy" or "goalgen") under ``name``."""
    if name not in NAMES or kind not in KINDS:
        raise ValueError(f"no shipped {kind!r} checkpoint {name!r}; shipped: {list(NAMES)} x {list(KINDS)}")
    folder = ROOT / name / kind
    if not (folder / "model.safetensors").is_file():
        raise FileNotFoundError(f"the shipped {name} {kind} checkpoint is missing from this install: {folder}")
    return folder


def resolve(value: str | Path, kind: str) -> Path:
    """A shipped checkpoint's folder when ``value`` is one of NAMES (as a string), else ``value`` itself."""
    if isinstance(value, str) and value in NAMES:
        return pretrained_dir(value, kind)
    return Path(value)
