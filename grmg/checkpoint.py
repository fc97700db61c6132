"""Checkpoint folders: written atomically, read without pickle.

A checkpoint is a folder:

    config.json         {"format": "grmg-checkpoint", "version": 1, "task", "step", "model", "train", "checksums"}
    model.safetensors   the weights inference uses (the EMA weights when the Trainer wrote it)
    train_state/        only in training checkpoints, see grmg/train/resume.py

"checksums" maps each weight file (every ``*.safetensors`` in the folder, by its path in it) to its
``{"sha256", "bytes"}``. safetensors itself notices a truncated or garbled header but not a flipped
bit in tensor data, which would load silently as slightly wrong weights; so every load checks the
file against its checksum first and refuses a mismatch with a one-line `CorruptCheckpoint` naming
the file. Checkpoints written before checksums existed (the shipped ones in grmg/pretrained/default
among them) have no "checksums" and still load: only safetensors' own header checks apply to them.

A training run keeps them as `<run>/checkpoints/step_00000500/`. A folder is first written as
`.tmp-<name>-<pid>`, every file and directory fsynced, then renamed into place, so a crash at any
moment leaves either the complete new folder or none (the stale `.tmp-*` is ignored and cleaned);
older checkpoints are pruned only after the new one is in place.

This module sits below the models, the training loop and inference alike: each model's loader
reads a folder with `load_model_checkpoint`, which also refuses a checkpoint of another model.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shutil
import warnings
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

FORMAT = "grmg-checkpoint"
VERSION = 1
CHECKPOINTS = "checkpoints"
MODEL_FILE = "model.safetensors"
CONFIG_FILE = "config.json"
TRAIN_STATE = "train_state"
RAW_MODEL_FILE = "model_raw.safetensors"
CHECKSUMS = "checksums"
_STEP_DIR = re.compile(r"^step_(\d+)$")


class CorruptCheckpoint(ValueError):
    """A damaged checkpoint file: a weight file that does not match the checksum its config.json
    records or is not readable safetensors, or unreadable training state; the message is one line
    that starts with the file's path."""


def cpu_copy(t: torch.Tensor) -> torch.Tensor:
    """A contiguous CPU tensor owning its storage (safetensors refuses tensors that share one)."""
    return t.detach().to("cpu", copy=True).contiguous()


def step_dir(run_dir: Path, step: int) -> Path:
    return Path(run_dir) / CHECKPOINTS / f"step_{step:08d}"


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_folder(final: Path) -> Iterator[Path]:
    """Yield an empty temporary folder; on success it replaces `final` atomically, on error it is removed."""
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.parent / f".tmp-{final.name}-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        yield tmp
        for sub in sorted(tmp.rglob("*"), key=lambda p: len(p.parts), reverse=True):
            _fsync(sub)
        _fsync(tmp)
        if final.exists():  # rename cannot replace a non-empty folder: move the old one aside first
            old = final.parent / f".old-{final.name}-{os.getpid()}"
            os.rename(final, old)
            os.rename(tmp, final)
            shutil.rmtree(old)
        else:
            os.rename(tmp, final)
        _fsync(final.parent)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def checkpoint_config(task: str, model_config: Mapping[str, Any], step: int | None, train: Mapping | None) -> dict:
    return {
        "format": FORMAT,
        "version": VERSION,
        "task": task,
        "step": step,
        "model": dict(model_config),
        "train": train,
    }


def file_digest(path: Path) -> str:
    """The hex sha256 of a file, read in 1 MiB blocks so a large checkpoint is never held whole."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(1 << 20):
            digest.update(block)
    return digest.hexdigest()


def _checksums(folder: Path) -> dict[str, dict[str, Any]]:
    return {
        p.relative_to(folder).as_posix(): {"sha256": file_digest(p), "bytes": p.stat().st_size}
        for p in sorted(folder.rglob("*.safetensors"))
    }


def write_checkpoint(
    path: Path,
    config: Mapping[str, Any],
    state_dict: Mapping[str, torch.Tensor],
    extra: Callable[[Path], None] | None = None,
) -> Path:
    """Write model.safetensors (+ whatever `extra(folder)` adds) and then config.json, with the
    checksum of every weight file, atomically at `path`."""
    with atomic_folder(path) as tmp:
        save_file({k: cpu_copy(v) for k, v in state_dict.items()}, str(tmp / MODEL_FILE), metadata={"format": "pt"})
        if extra is not None:
            extra(tmp)
        (tmp / CONFIG_FILE).write_text(json.dumps({**config, CHECKSUMS: _checksums(tmp)}, indent=1))
    return Path(path)


def save_model_checkpoint(
    path: str | Path,
    model_config: Mapping[str, Any],
    state_dict: Mapping[str, torch.Tensor],
    *,
    task: str,
    step: int | None = None,
    train_config: Mapping[str, Any] | None = None,
) -> Path:
    """An inference checkpoint: what `load_checkpoint` reads back. `model_config` must be JSON-able and
    enough for the model code to rebuild the architecture before loading the weights."""
    config = checkpoint_config(task, model_config, step, dict(train_config) if train_config else None)
    return write_checkpoint(Path(path), config, state_dict)


def read_config(folder: Path) -> dict:
    path = Path(folder) / CONFIG_FILE
    try:
        config = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: not a readable checkpoint config ({e})") from e
    if not isinstance(config, dict) or config.get("format") != FORMAT:
        raise ValueError(f"{path}: not a {FORMAT} config (format field is {config.get('format')!r})")
    if not isinstance(config.get("version"), int) or config["version"] > VERSION:
        raise ValueError(f"{path}: checkpoint version {config.get('version')!r}; this code reads up to {VERSION}")
    return config


def verify_file(folder: Path, name: str, config: Mapping[str, Any]) -> Path:
    """``folder / name``, checked against the checksum `config` records for it (none recorded: not
    checked). Raises `CorruptCheckpoint` for a file of another size or content."""
    path = Path(folder) / name
    checksums = config.get(CHECKSUMS) or {}
    expected = checksums.get(name) if isinstance(checksums, dict) else None
    if expected is None:
        return path
    if not isinstance(expected, dict) or not {"sha256", "bytes"} <= expected.keys():
        raise CorruptCheckpoint(f"{Path(folder) / CONFIG_FILE}: malformed {CHECKSUMS} entry for {name}: {expected!r}")
    try:
        size = path.stat().st_size
    except OSError as e:
        raise CorruptCheckpoint(f"{path}: unreadable ({e.strerror})") from None
    if size != expected["bytes"]:
        raise CorruptCheckpoint(
            f"{path}: corrupt weights: {size} bytes where {CONFIG_FILE} records {expected['bytes']} "
            "(truncated or replaced)"
        )
    if file_digest(path) != expected["sha256"]:
        raise CorruptCheckpoint(
            f"{path}: corrupt weights: its sha256 differs from the one {CONFIG_FILE} records "
            "(damaged on disk or in copying)"
        )
    return path


def read_safetensors(path: Path, device: str | torch.device = "cpu") -> dict[str, torch.Tensor]:
    """`safetensors.torch.load_file`, with an unreadable file reported as a `CorruptCheckpoint` naming it."""
    try:
        return load_file(str(path), device=str(device))
    except (SafetensorError, OSError) as e:
        raise CorruptCheckpoint(f"{path}: not a readable safetensors file ({e})") from None


def read_weights(
    folder: Path, name: str, config: Mapping[str, Any], device: str | torch.device = "cpu"
) -> dict[str, torch.Tensor]:
    """The tensors of one weight file of a checkpoint, after checking it against its checksum."""
    return read_safetensors(verify_file(folder, name, config), device)


def checkpoint_problem(folder: Path, training: bool) -> str | None:
    """Why `folder` is not a usable checkpoint, or None when it is."""
    try:
        read_config(folder)
    except ValueError as e:
        return str(e)
    required = [MODEL_FILE] + ([f"{TRAIN_STATE}/{RAW_MODEL_FILE}", f"{TRAIN_STATE}/state.json"] if training else [])
    missing = [name for name in required if not (folder / name).is_file()]
    return f"{folder}: missing {', '.join(missing)}" if missing else None


def list_checkpoints(run_dir: str | Path) -> list[tuple[int, Path]]:
    """(step, folder) of every step-named folder of a run, oldest first; in-progress `.tmp-*` excluded."""
    root = Path(run_dir) / CHECKPOINTS
    if not root.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in root.iterdir() if p.is_dir() and (m := _STEP_DIR.match(p.name))]
    return sorted(found)


def latest_checkpoint(run_dir: str | Path, training: bool = False) -> Path | None:
    """The newest complete checkpoint of a run (with resumable training state if `training`)."""
    for _, folder in reversed(list_checkpoints(run_dir)):
        problem = checkpoint_problem(folder, training)
        if problem is None:
            return folder
        warnings.warn(f"skipping checkpoint {problem}", stacklevel=2)
    return None


def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint folder itself, or the newest one of a run folder."""
    path = Path(path)
    if (path / CONFIG_FILE).exists():
        problem = checkpoint_problem(path, training=False)
        if problem:
            raise ValueError(problem)
        return path
    run_dir = path.parent if path.name == CHECKPOINTS else path
    folder = latest_checkpoint(run_dir)
    if folder is None:
        raise FileNotFoundError(
            f"no checkpoint at {path}: expected a folder with {CONFIG_FILE} + {MODEL_FILE}, "
            f"or a run folder with {CHECKPOINTS}/step_*"
        )
    return folder


def load_checkpoint(
    path: str | Path, device: str | torch.device = "cpu", raw: bool = False
) -> tuple[dict, dict[str, torch.Tensor]]:
    """(config, state_dict) of a checkpoint folder or of a run's newest checkpoint.

    The state dict is the inference (EMA) weights, or with `raw` the trained weights before averaging
    (only training checkpoints have them). Reads safetensors and JSON only; never unpickles. The file
    is checked against the checksum in config.json first (a checkpoint without checksums, such as
    the shipped ones, is loaded unchecked), so a truncated, garbled or bit-flipped file raises a
    one-line `CorruptCheckpoint` naming it.
    """
    folder = resolve_checkpoint(path)
    config = read_config(folder)
    name = f"{TRAIN_STATE}/{RAW_MODEL_FILE}" if raw else MODEL_FILE
    if not (folder / name).is_file():
        why = "only training checkpoints hold raw weights" if raw else "missing"
        raise FileNotFoundError(f"{folder / name}: not in this checkpoint ({why})")
    return config, read_weights(folder, name, config, device)


def load_model_checkpoint(
    path: str | Path, task: str, what: str, device: str | torch.device = "cpu", source: str | None = None
) -> tuple[dict, dict[str, torch.Tensor]]:
    """`load_checkpoint` for one model: a checkpoint whose "task" is not `task` (or that has no "model"
    config) is refused as ``"<source>: a 'goalgen' checkpoint, not <what> ('policy')"``; `source`
    names the input in that message (the path by default)."""
    config, weights = load_checkpoint(path, device)
    if config.get("task") != task or not isinstance(config.get("model"), dict):
        raise ValueError(f"{source or path}: a {config.get('task')!r} checkpoint, not {what} ({task!r})")
    return config, weights


def init_weights(
    model: torch.nn.Module,
    path: str | Path,
    task: str,
    what: str,
    fresh: str | None = None,
    adapt: Callable[[dict[str, torch.Tensor], torch.nn.Module], dict[str, torch.Tensor]] | None = None,
) -> torch.nn.Module:
    """``model`` with the weights of checkpoint ``path`` (a ``--init``): refused with a one-line error
    naming ``--init PATH`` if the checkpoint is another model's or its weights do not fit this config.
    ``fresh`` names a submodule prefix (``"locator."``) that keeps its initial weights: the checkpoint's
    weights under it, and those this model has no place for, are left out, and every other weight of
    the model must come from the checkpoint. ``adapt`` maps the checkpoint's weights onto this model
    first (a model whose input grew: ``grmg.goalgen.model.widen_input``)."""
    source = f"--init {path}"
    _, weights = load_model_checkpoint(path, task, what, source=source)
    if adapt is not None:
        weights = adapt(weights, model)
    if fresh is not None:
        own = model.state_dict()
        weights = {k: v for k, v in weights.items() if k in own and not k.startswith(fresh)}
        missing = [k for k in own if not k.startswith(fresh) and k not in weights]
        if missing:
            raise ValueError(f"{source}: its weights do not fit this model config (missing {', '.join(missing[:3])})")
    try:
        model.load_state_dict(weights, strict=fresh is None)
    except RuntimeError as e:
        raise ValueError(f"{source}: its weights do not fit this model config ({e})") from None
    return model


def prune(run_dir: str | Path, keep: int) -> None:
    """Delete all but the newest `keep` checkpoints, and temporary folders left by a crashed writer."""
    root = Path(run_dir) / CHECKPOINTS
    if not root.is_dir():
        return
    for stale in root.glob(".tmp-*"):
        shutil.rmtree(stale, ignore_errors=True)
    for stale in root.glob(".old-*"):
        shutil.rmtree(stale, ignore_errors=True)
    for _, folder in list_checkpoints(run_dir)[:-keep]:
        shutil.rmtree(folder)


def export_checkpoint(src: str | Path, dst: str | Path, dtype: torch.dtype = torch.float16, **notes: Any) -> Path:
    """An inference-only copy of a checkpoint (or a run's newest) at ``dst``: config.json and the EMA
    weights with floating tensors cast to ``dtype`` (float16 halves what is shipped; models load it into
    their float32 parameters), no training state. ``notes`` are added to config.json under "export"."""
    config, state = load_checkpoint(src)  # its checksums are replaced by those of the copy's files
    # The source checkpoint's folder name (its step), not its path: a shipped file names no machine's folders.
    origin = resolve_checkpoint(src).name
    config = {**config, "export": {"from": origin, "dtype": str(dtype).removeprefix("torch.")}}
    config["export"].update(notes)
    state = {k: v.to(dtype) if v.is_floating_point() else v for k, v in state.items()}
    return write_checkpoint(Path(dst), config, state)
