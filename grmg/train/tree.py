"""Nested training state (optimizer and scheduler state dicts, counters) stored without pickle.

`save_tree(folder, name, obj)` writes `name.safetensors` with every tensor and `name.json` with the
structure, where each tensor is replaced by {"__tensor__": key}. JSON cannot hold what state dicts
contain, so three shapes are tagged: tuples ({"__tuple__": [...]}), dicts whose keys are not all
plain strings, e.g. the optimizer's integer parameter ids ({"__items__": [[key, value], ...]}), and
tensors. Python floats survive JSON exactly (repr round-trips), so the round trip is bit-exact.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import save_file

from grmg.checkpoint import CorruptCheckpoint, cpu_copy, read_safetensors

_TAGS = ("__tensor__", "__tuple__", "__items__")
_SCALARS = (str, int, float, bool, type(None))


def flatten(obj: Any, tensors: dict[str, torch.Tensor], path: str = "") -> Any:
    """The JSON-able structure of `obj`; its tensors go into `tensors` (CPU copies) keyed by path."""
    if isinstance(obj, torch.Tensor):
        key = path or "tensor"
        if key in tensors:  # a dict key containing "/" can collide with a nested path
            key = f"{key}#{len(tensors)}"
        tensors[key] = cpu_copy(obj)
        return {"__tensor__": key}
    if isinstance(obj, _SCALARS):
        return obj
    if isinstance(obj, tuple):
        return {"__tuple__": [flatten(v, tensors, f"{path}/{i}") for i, v in enumerate(obj)]}
    if isinstance(obj, list):
        return [flatten(v, tensors, f"{path}/{i}") for i, v in enumerate(obj)]
    if isinstance(obj, dict):
        if all(isinstance(k, str) and k not in _TAGS for k in obj):
            return {k: flatten(v, tensors, f"{path}/{k}") for k, v in obj.items()}
        for k in obj:
            if not isinstance(k, _SCALARS):
                raise TypeError(f"cannot store a dict key of type {type(k).__name__} at {path or '/'}: {k!r}")
        return {"__items__": [[k, flatten(v, tensors, f"{path}/{k}")] for k, v in obj.items()]}
    raise TypeError(f"cannot store a {type(obj).__name__} at {path or '/'} without pickle")


def unflatten(obj: Any, tensors: dict[str, torch.Tensor]) -> Any:
    if isinstance(obj, list):
        return [unflatten(v, tensors) for v in obj]
    if not isinstance(obj, dict):
        return obj
    if "__tensor__" in obj:
        return tensors[obj["__tensor__"]]
    if "__tuple__" in obj:
        return tuple(unflatten(v, tensors) for v in obj["__tuple__"])
    if "__items__" in obj:
        return {k: unflatten(v, tensors) for k, v in obj["__items__"]}
    return {k: unflatten(v, tensors) for k, v in obj.items()}


def save_tree(folder: Path, name: str, obj: Any) -> list[Path]:
    """Write `name.json` (+ `name.safetensors` when there are tensors); return the files written."""
    tensors: dict[str, torch.Tensor] = {}
    structure = flatten(obj, tensors)
    json_path = folder / f"{name}.json"
    json_path.write_text(json.dumps(structure))
    written = [json_path]
    if tensors:
        save_file(tensors, str(folder / f"{name}.safetensors"))
        written.append(folder / f"{name}.safetensors")
    return written


def load_tree(folder: Path, name: str, device: str | torch.device = "cpu") -> Any:
    json_path = folder / f"{name}.json"
    try:
        structure = json.loads(json_path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise CorruptCheckpoint(f"{json_path}: unreadable training state ({e})") from e
    tensor_path = folder / f"{name}.safetensors"
    tensors = read_safetensors(tensor_path, device) if tensor_path.exists() else {}
    try:
        return unflatten(structure, tensors)
    except KeyError as e:
        raise CorruptCheckpoint(f"{tensor_path}: tensor {e} named in {json_path.name} is missing") from e
