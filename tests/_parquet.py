"""Test helper: a LeRobot dataset's columns read straight from its parquet files (pyarrow), an
independent path from the toolkit's own LeRobot reader."""

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq


def parquet_columns(root: Path, keys: list[str]) -> dict[str, np.ndarray]:
    """``{key: (n_frames, size)}`` float64 for every ``key``, rows in file order."""
    tables = [pq.read_table(f) for f in sorted((root / "data").glob("**/*.parquet"))]
    return {
        k: np.concatenate(
            [
                np.stack(t.column(k).to_numpy(zero_copy_only=False)).reshape(t.num_rows, -1)
                for t in tables
            ]
        ).astype(np.float64)
        for k in keys
    }
