"""LeRobotDataset v3.0 export and import (``grmg data export|import --format lerobot``).

``export_lerobot`` writes the episodes with actions of a recordings folder as a LeRobot dataset
(parquet rows, one H.264 stream per camera, metadata and statistics); ``import_lerobot`` turns a
LeRobot dataset's episodes into MCAP episodes. Only grmg.episodes, pyarrow and PyAV are used: no
torch and no LeRobot, which reads the result with its own code (``benchmarks/studies/lerobot_check.py``).

The names below load on first use (PEP 562, as ``grmg.train`` does), so the command line can read
the layout's constants for its help without importing pyarrow and PyAV.
"""

from grmg.lazy import lazy_exports

_EXPORTS = {
    "LeRobotFolder": "grmg.interop.lerobot.dataset",
    "LeRobotFormatError": "grmg.interop.lerobot.dataset",
    "ExportConfig": "grmg.interop.lerobot.export",
    "ExportReport": "grmg.interop.lerobot.export",
    "export_lerobot": "grmg.interop.lerobot.export",
    "ImportConfig": "grmg.interop.lerobot.import_",
    "ImportReport": "grmg.interop.lerobot.import_",
    "import_lerobot": "grmg.interop.lerobot.import_",
    "NO_TEXT_TASK": "grmg.interop.lerobot.layout",
}

__getattr__ = lazy_exports("grmg.interop.lerobot", _EXPORTS)

__all__ = [
    "NO_TEXT_TASK",
    "ExportConfig",
    "ExportReport",
    "ImportConfig",
    "ImportReport",
    "LeRobotFolder",
    "LeRobotFormatError",
    "export_lerobot",
    "import_lerobot",
]
