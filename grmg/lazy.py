"""Package attributes that import their module on first use (PEP 562).

``grmg.train`` and ``grmg.goalgen`` export names from torch-heavy modules, but the CLI reads their
torch-free parts (training flags, default configs) to build its parser: with lazy exports,
``grmg --help`` and ``grmg viz`` do not pay seconds for importing torch and diffusers.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable


def lazy_exports(package: str, exports: dict[str, str]) -> Callable[[str], object]:
    """A module ``__getattr__`` that resolves ``name`` from ``exports[name]`` (a module path)."""

    def __getattr__(name: str) -> object:
        if name not in exports:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(exports[name]), name)

    return __getattr__
