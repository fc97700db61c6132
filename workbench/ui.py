"""What every panel is built with: the server it adds elements to, the arbiter that guards them, the
shared status line, and the recordings folder."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import viser

from workbench.control import ControlArbiter
from workbench.status import StatusLine


@dataclass(frozen=True)
class Ui:
    server: viser.ViserServer
    arbiter: ControlArbiter
    status: StatusLine
    folder: Path
