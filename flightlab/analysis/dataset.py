"""The run table as a Parquet dataset: one row per run, partitioned by group.

Layout (hive partitioning, readable by pandas, Dask, DuckDB, Spark)::

    DIR_OR_URL/group=<label>/part-0.parquet
    DIR_OR_URL/_flightlab.json      column order, dataset format

Each row is the run-table row of ``analyse`` plus ``content_sha256`` (the hash of the log
file's bytes as stored; ``sha256`` is the reader's hash of the log content, decompressed for
``.ulg.gz``) and ``settings_key`` (the analysis settings it was computed with,
:meth:`flightlab.analysis.task.TaskSettings.key`). A row with the same content hash and
settings key is the same result, so a new analysis reuses it instead of analysing the log
again. docs/scale.md lists the columns.
"""
from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from flightlab.atomic import refused_writes
from flightlab.errors import ConfigError
from flightlab.sources import filesystem, is_url

DATASET_FORMAT = 1
SIDECAR = "_flightlab.json"
"""Ignored by Parquet readers (leading underscore)."""

SETTINGS_COLUMN = "settings_key"
HASH_COLUMN = "content_sha256"


def _partitioning():
    import pyarrow as pa
    import pyarrow.dataset as ds

    return ds.partitioning(pa.schema([("group", pa.string())]), flavor="hive")


def _target(target: str | Path):
    """(pyarrow filesystem, path) of a folder or URL."""
    from pyarrow.fs import FSSpecHandler, LocalFileSystem, PyFileSystem

    text = os.fspath(target)
    if not is_url(text) or text.startswith("file://"):
        return LocalFileSystem(), str(Path(text.removeprefix("file://")).resolve())
    fs, path = filesystem(text)
    return PyFileSystem(FSSpecHandler(fs)), path


def read_runs(target: str | Path) -> dict[tuple[str, str], dict]:
    """Rows of an existing dataset by (content hash, settings key); empty if there is none yet.

    Raises
    ------
    ConfigError
        The target exists but is not a run dataset written by flightlab.
    """
    import pyarrow.dataset as ds
    from pyarrow.fs import FileSelector, FileType

    fs, path = _target(target)
    info = fs.get_file_info(path)
    if info.type == FileType.NotFound or (info.type == FileType.Directory
                                          and not fs.get_file_info(FileSelector(path))):
        return {}
    try:
        with fs.open_input_stream(f"{path}/{SIDECAR}") as fh:
            sidecar = json.loads(fh.read())
        table = ds.dataset(path, format="parquet", partitioning=_partitioning(), filesystem=fs).to_table()
    except (OSError, ValueError) as exc:
        raise ConfigError(target, f"not a flightlab run dataset ({exc})") from None
    if sidecar.get("format") != DATASET_FORMAT:
        raise ConfigError(target, f"run dataset format {sidecar.get('format')} "
                                  f"(this flightlab writes {DATASET_FORMAT})")
    columns = sidecar["columns"]
    rows = {}
    for record in table.to_pylist():
        rows[(record[HASH_COLUMN], record[SETTINGS_COLUMN])] = {c: record.get(c) for c in columns}
    return rows


def write_runs(target: str | Path, rows: list[dict], hashes: list[str], settings_key: str) -> None:
    """Replace the dataset at ``target`` by ``rows`` (with the hashes of their logs' bytes; a
    local folder is swapped in whole).

    Raises
    ------
    OutputError
        The file system refused a write (a full disk, a quota, no permission).
    ConfigError
        The target cannot be written otherwise.
    """
    import pyarrow as pa
    import pyarrow.dataset as ds

    if not rows:
        return
    fs, path = _target(target)
    table = pa.Table.from_pylist([{**row, HASH_COLUMN: content_hash, SETTINGS_COLUMN: settings_key}
                                  for row, content_hash in zip(rows, hashes)])
    columns = list(dict.fromkeys(c for row in rows for c in row))  # simulated logs add true-state columns
    sidecar = json.dumps({"format": DATASET_FORMAT, "columns": columns}).encode()
    local = not is_url(os.fspath(target)) or os.fspath(target).startswith("file://")
    final = path
    if local:
        path = f"{final}.partial-{os.getpid()}"
        shutil.rmtree(path, ignore_errors=True)
    try:
        with refused_writes(target):
            try:
                if not local:
                    from pyarrow.fs import FileType

                    if fs.get_file_info(path).type != FileType.NotFound:
                        fs.delete_dir(path)
                ds.write_dataset(table, path, format="parquet", partitioning=_partitioning(), filesystem=fs,
                                 basename_template="part-{i}.parquet", existing_data_behavior="overwrite_or_ignore")
                with fs.open_output_stream(f"{path}/{SIDECAR}") as fh:
                    fh.write(sidecar)
            except BaseException:
                if local:
                    shutil.rmtree(path, ignore_errors=True)
                raise
    except OSError as exc:
        raise ConfigError(target, f"cannot write the run dataset ({exc})") from None
    if local:
        old = f"{final}.old-{os.getpid()}"
        if os.path.exists(final):
            os.rename(final, old)
        os.rename(path, final)
        shutil.rmtree(old, ignore_errors=True)
