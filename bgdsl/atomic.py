"""Atomic file writes: a reader never sees half a file.

Contract: every result file bgdsl writes (time series, reports, figures, drawings) goes through
`atomic_path(target)`: the caller writes to a temporary file in the target's directory, which is
renamed over the target (`os.replace`, atomic on one file system) only when the write succeeded;
on any error the temporary file is removed and the target is left as it was.
"""

from __future__ import annotations

import csv
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pandas as pd


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path next to `path`; renamed over `path` when the block ends without error."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; results are ordinary files
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_text(text: str, path: str | Path) -> None:
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)


def write_bytes(data: bytes, path: str | Path) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_csv(df: pd.DataFrame, path: str | Path) -> None:
    """A data frame as CSV (no index; floats with 12 significant digits, a missing value empty).

    An all-float frame without NaN — a time series — is formatted by numpy, row by row in C, which
    is several times faster than pandas' per-value formatting on wide tables and gives the same text."""
    values = df.to_numpy() if len(df.columns) and all(dt.kind == "f" for dt in df.dtypes) else None
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as fh:
        if values is None or np.isnan(values).any():
            df.to_csv(fh, index=False, float_format="%.12g")
            return
        csv.writer(fh, lineterminator="\n").writerow(df.columns)
        np.savetxt(fh, values, fmt="%.12g", delimiter=",")


def write_parquet(df: pd.DataFrame, path: str | Path, metadata: dict[str, str] | None = None) -> None:
    """A data frame as Parquet (pyarrow), with optional key/value metadata in the file's schema."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    if metadata:
        table = table.replace_schema_metadata({**(table.schema.metadata or {}),
                                               **{k.encode(): v.encode() for k, v in metadata.items()}})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
