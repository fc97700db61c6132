"""The parquet tables of a LeRobotDataset, written and read with pyarrow alone (no pandas, no datasets).

``meta/tasks.parquet`` is a pandas frame in LeRobot: the task strings are its *index* and
``task_index`` its one column. pyarrow writes that layout when the schema carries pandas' own
metadata naming the index column, so ``pandas.read_parquet`` gives LeRobot back exactly the frame it
expects. Per-frame vectors are fixed-size lists, the arrow type of the Hugging Face ``datasets``
feature ``Sequence(length=D)`` that LeRobot loads them as.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from grmg.interop.lerobot.layout import ACTION, INDEX_FEATURES, STATE

TASK_INDEX_COLUMN = "__index_level_0__"  # where pandas keeps an unnamed index


def _pandas_metadata() -> bytes:
    """pandas' schema metadata for a frame with a string index and one int64 column ``task_index``."""
    return json.dumps(
        {
            "index_columns": [TASK_INDEX_COLUMN],
            "column_indexes": [
                {"name": None, "field_name": None, "pandas_type": "unicode", "numpy_type": "object",
                 "metadata": {"encoding": "UTF-8"}},
            ],
            "columns": [
                {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
                 "metadata": None},
                {"name": None, "field_name": TASK_INDEX_COLUMN, "pandas_type": "unicode", "numpy_type": "object",
                 "metadata": None},
            ],
            "creator": {"library": "pyarrow", "version": pa.__version__},
            "pandas_version": "2.2.3",
        }
    ).encode()  # fmt: skip


def write_tasks(path: Path, tasks: list[str]) -> None:
    """``tasks[i]`` is the task of ``task_index`` i."""
    schema = pa.schema(
        [("task_index", pa.int64()), (TASK_INDEX_COLUMN, pa.string())], metadata={"pandas": _pandas_metadata()}
    )
    table = pa.table({"task_index": np.arange(len(tasks), dtype=np.int64), TASK_INDEX_COLUMN: tasks}, schema=schema)
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path)


def task_strings_column(table: pa.Table) -> str | None:
    """Which column of a tasks table holds the strings: the pandas index, or a plain ``task`` column."""
    meta = table.schema.metadata or {}
    if b"pandas" in meta:
        for name in json.loads(meta[b"pandas"]).get("index_columns", []):
            if isinstance(name, str) and name in table.column_names:
                return name
    return "task" if "task" in table.column_names else None


def data_schema(action_dim: int, state_dim: int) -> pa.Schema:
    fields = [
        (ACTION, pa.list_(pa.float32(), action_dim)),
        (STATE, pa.list_(pa.float32(), state_dim)),
        ("timestamp", pa.float32()),
        *((name, pa.int64()) for name in INDEX_FEATURES[1:]),
    ]
    return pa.schema(fields)


def fixed_lists(rows: np.ndarray) -> pa.FixedSizeListArray:
    """(N, D) float32 -> an arrow column of N fixed-size lists of D floats."""
    rows = np.ascontiguousarray(rows, dtype=np.float32)
    return pa.FixedSizeListArray.from_arrays(pa.array(rows.reshape(-1)), rows.shape[1])


class DataFileWriter:
    """One ``data/chunk-CCC/file-FFF.parquet``, one row group per episode."""

    def __init__(self, path: Path, schema: pa.Schema) -> None:
        self.path = path
        self.schema = schema
        path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = pq.ParquetWriter(path, schema)

    def add(self, columns: dict[str, pa.Array]) -> None:
        self._writer.write_table(pa.table(columns, schema=self.schema))

    def size_mb(self) -> float:
        return self.path.stat().st_size / 2**20

    def close(self) -> None:
        self._writer.close()
