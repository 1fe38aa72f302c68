"""Campaign results on disk: part files, atomic consolidation, provenance, a folder lock.

Nothing is lost and nothing outside the output folder is touched:

* Finished rows are appended to ``<results>.parts/part-*.parquet`` every few
  rows; each part is written to a temporary name in the same folder and
  renamed, so a part is whole or absent. At the end (or on Ctrl-C) the parts
  are merged into ``<results>`` (again via a temporary file and an atomic
  rename) and removed.
* Only files this module wrote are ever deleted, recognised by their name
  pattern (:data:`PART_PATTERN` and the temporary names); a foreign file in the
  parts folder is left alone (and the folder with it). A parts folder that is
  a symbolic link is refused, never followed.
* An output folder is locked for the whole run (:class:`OutputLock`, an
  advisory ``flock`` on ``<folder>/.evade.lock``): a second campaign writing
  the same folder is refused with a clear message instead of interleaving its
  rows and aggregates with the first's.
* The provenance file ``<results stem>.campaign.json`` records what made the
  rows (seed, distribution, thresholds, strategies). Resuming needs it and
  refuses a folder whose provenance is missing, unreadable or different.
* A results or part file that cannot be read is reported in one line naming
  it and what to do.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import time
import uuid
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ..errors import ConfigError

PART_PATTERN = re.compile(r"part-\d{20}-[0-9a-f]{8}-\d{6}\.parquet")
"""Names of the part files a :class:`ResultStore` writes."""
TEMPORARY_PATTERN = re.compile(r"\..+\.[0-9a-f]{8}\.tmp")
"""Names of the temporary files of an atomic write (left behind only by a hard kill)."""
LOCK_NAME = ".evade.lock"
MAX_RESULTS_BYTES = 2 * 1024**3
"""Largest results or part file read back [bytes] (a 100,000-encounter campaign is ~100 MB)."""
MAX_METADATA_BYTES = 16 * 1024**2
"""Largest provenance file read back [bytes]."""

ARROW_TYPES = {"float": pa.float64(), "int": pa.int64(), "bool": pa.bool_(),
               "str": pa.string()}


def schema_of(columns: dict[str, str]) -> pa.Schema:
    """A Parquet schema from ``{column name: "float" | "int" | "bool" | "str"}``."""
    return pa.schema([pa.field(name, ARROW_TYPES[kind]) for name, kind in columns.items()])


def metadata_path(path: Path) -> Path:
    """The provenance file beside the results file ``path``."""
    path = Path(path)
    return path.with_name(f"{path.stem}.campaign.json")


# ----------------------------------------------------------------------------------------
# the folder lock

_HELD: dict[str, list] = {}  # resolved folder -> [file descriptor, depth] held by this process


class OutputLock:
    """An advisory lock on an output folder, held for a run (re-entrant in a process).

    ``with OutputLock(folder):`` creates the folder if needed and takes an
    exclusive ``flock`` on ``folder/.evade.lock``; another process holding it
    makes this raise :class:`ConfigError` naming the folder and that process.
    The lock dies with its process (a ``kill -9`` releases it). Platforms
    without ``fcntl`` run unlocked.
    """

    def __init__(self, folder, field: str = "out"):
        self.folder = Path(folder)
        self.field = field
        self.key = ""

    def __enter__(self):
        self.folder.mkdir(parents=True, exist_ok=True)
        self.key = str(self.folder.resolve())
        held = _HELD.get(self.key)
        if held is not None:
            held[1] += 1
            return self
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            _HELD[self.key] = [None, 1]
            return self
        path = self.folder / LOCK_NAME
        flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0)
        try:
            fd = os.open(path, flags, 0o644)
        except OSError as error:
            raise ConfigError(self.field, f"cannot lock {self.folder} ({error.strerror})") \
                from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            other = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise ConfigError(self.field, f"{self.folder} is in use by another evade run "
                                          f"(pid {other}); wait for it to finish or choose "
                                          "another output folder") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        _HELD[self.key] = [fd, 1]
        return self

    def __exit__(self, *exc):
        held = _HELD.get(self.key)
        if held is None:
            return False
        held[1] -= 1
        if held[1] == 0:
            del _HELD[self.key]
            if held[0] is not None:
                import fcntl

                with contextlib.suppress(OSError):
                    fcntl.flock(held[0], fcntl.LOCK_UN)
                os.close(held[0])
        return False


# ----------------------------------------------------------------------------------------
# reading files back


def _check_readable(path: Path, limit: int) -> None:
    if path.is_symlink() and not path.exists():
        raise ConfigError(str(path), "is a dangling symbolic link")
    if not path.is_file():
        raise ConfigError(str(path), "is not a regular file")
    size = path.stat().st_size
    if size > limit:
        raise ConfigError(str(path), f"is {size} bytes, more than the {limit}-byte limit")


RESULTS_ADVICE = "move it away, or start afresh with --overwrite"
"""What to do about an unreadable results file in an output folder."""


def read_parquet(path: Path, columns=None, filters=None, advice: str = RESULTS_ADVICE
                 ) -> pa.Table:
    """A Parquet file, or ConfigError naming it, why it cannot be read and ``advice``
    (by default that for a results file in an output folder)."""
    path = Path(path)
    _check_readable(path, MAX_RESULTS_BYTES)
    try:
        return pq.read_table(path, columns=columns, filters=filters)
    except (pa.ArrowInvalid, pa.ArrowException, OSError) as error:
        reason = " ".join(str(error).split())[:160]
        raise ConfigError(str(path), f"cannot be read as Parquet ({reason}); {advice}"
                          ) from None


def read_metadata(path: Path) -> dict:
    """The provenance JSON object at ``path`` (ConfigError naming it if unreadable)."""
    path = Path(path)
    _check_readable(path, MAX_METADATA_BYTES)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ConfigError(str(path), f"is not valid JSON ({error}); move it away, or start "
                                     "afresh with --overwrite") from None
    if not isinstance(data, dict):
        raise ConfigError(str(path), "is not a campaign provenance file (not a JSON object)")
    return data


# ----------------------------------------------------------------------------------------
# writing atomically


def write_parquet_atomic(table: pa.Table, path: Path) -> None:
    """Write ``table`` to ``path`` through a temporary file and a rename (whole or absent)."""
    path = Path(path)
    temporary = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        pq.write_table(table, temporary)
        os.replace(temporary, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            temporary.unlink()


def jsonable(value):
    """``value`` with NaN/inf as None, numpy scalars as Python ones, paths as strings."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


def write_text_atomic(path: Path, text: str, newline: str | None = None) -> None:
    """Write ``text`` to ``path`` through a temporary file beside it and a rename, so the
    file is never seen half-written (``newline`` as for :func:`open`)."""
    path = Path(path)
    temporary = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(temporary, "w", newline=newline) as handle:
            handle.write(text)
        os.replace(temporary, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            temporary.unlink()


def write_json_atomic(path: Path, data: dict) -> None:
    """Write ``data`` as indented JSON to ``path`` (:func:`write_text_atomic`)."""
    write_text_atomic(path, json.dumps(jsonable(data), indent=2, allow_nan=False) + "\n")


def to_pandas(table: pa.Table):
    """pandas with nullable integer and boolean columns (the same dtypes whether or not
    a column holds nulls, e.g. the metrics of error rows)."""
    import pandas as pd

    mapping = {pa.int64(): pd.Int64Dtype(), pa.bool_(): pd.BooleanDtype()}
    return table.to_pandas(types_mapper=mapping.get)


# ----------------------------------------------------------------------------------------
# the store


class ResultStore:
    """Rows appended as Parquet part files, merged atomically into one file (module doc).

    ``path``: the results file; ``schema``: its columns; ``key``: the column that
    identifies a row (the last row of a key wins, so a retried error row is
    replaced).
    """

    def __init__(self, path, schema: pa.Schema, key: str, flush_rows: int = 32,
                 flush_seconds: float = 5.0):
        self.path = Path(path)
        self.parts = self.path.with_name(self.path.name + ".parts")
        self.schema = schema
        self.key = key
        self.flush_rows = max(1, int(flush_rows))
        self.flush_seconds = float(flush_seconds)
        self.session = uuid.uuid4().hex[:8]
        self.pending: list[dict] = []
        self.count = 0
        self.last_flush = time.monotonic()

    def _parts_folder(self) -> Path | None:
        """The parts folder if it exists; refuses a symbolic link or a non-folder."""
        if self.parts.is_symlink():
            raise ConfigError(str(self.parts), "is a symbolic link; evade does not follow it "
                                               "(remove the link or choose another --out)")
        if not self.parts.exists():
            return None
        if not self.parts.is_dir():
            raise ConfigError(str(self.parts), "exists and is not a folder")
        return self.parts

    def part_files(self) -> list[Path]:
        """This store's part files, in write order (foreign files are ignored)."""
        folder = self._parts_folder()
        if folder is None:
            return []
        return sorted(p for p in folder.iterdir()
                      if PART_PATTERN.fullmatch(p.name) and p.is_file() and not p.is_symlink())

    def exists(self) -> bool:
        return self.path.exists() or bool(self.part_files())

    def _remove_own_files(self) -> None:
        folder = self._parts_folder()
        if folder is None:
            return
        for entry in folder.iterdir():
            own = PART_PATTERN.fullmatch(entry.name) or TEMPORARY_PATTERN.fullmatch(entry.name)
            if own and entry.is_file() and not entry.is_symlink():
                entry.unlink()
        with contextlib.suppress(OSError):
            folder.rmdir()  # only if empty: a foreign file keeps it

    def clear(self) -> None:
        """Remove the results file and this store's part files (nothing else)."""
        if self.path.is_symlink() or self.path.is_file():
            self.path.unlink()
        elif self.path.exists():
            raise ConfigError(str(self.path), "exists and is not a file")
        self._remove_own_files()

    def add(self, row: dict) -> None:
        self.pending.append(row)
        self.maybe_flush()

    def maybe_flush(self) -> None:
        if self.pending and (len(self.pending) >= self.flush_rows or
                             time.monotonic() - self.last_flush >= self.flush_seconds):
            self.flush()

    def flush(self) -> None:
        self.last_flush = time.monotonic()
        if not self.pending:
            return
        table = pa.Table.from_pylist(self.pending, schema=self.schema)
        if self._parts_folder() is None:
            self.parts.mkdir(parents=True)
        # named by the flush time, so that sorting the names gives the write order
        name = self.parts / f"part-{time.time_ns():020d}-{self.session}-{self.count:06d}.parquet"
        write_parquet_atomic(table, name)
        self.count += 1
        self.pending = []

    def read(self) -> pa.Table | None:
        """Every stored row (file and parts), the last one of each key, sorted by key."""
        tables = []
        files = [self.path] if self.path.exists() else []
        files += self.part_files()
        for file in files:
            table = read_parquet(file)
            try:
                tables.append(table.select(self.schema.names).cast(self.schema))
            except (KeyError, ValueError, pa.ArrowInvalid) as error:
                raise ConfigError(str(file), f"results written by another evade version or "
                                             f"other settings ({error})") from None
        if not tables:
            return None
        table = pa.concat_tables(tables)
        keys = table[self.key].to_numpy()
        # keep the last row of each key (a resumed retry replaces an error row)
        _, first_from_end = np.unique(keys[::-1], return_index=True)
        keep = np.sort(len(keys) - 1 - first_from_end)
        table = table.take(pa.array(keep))
        order = np.argsort(table[self.key].to_numpy(), kind="stable")
        return table.take(pa.array(order))

    def consolidate(self) -> pa.Table | None:
        """Flush, merge everything into ``path`` atomically, remove this store's parts."""
        self.flush()
        table = self.read()
        if table is None:
            return None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        write_parquet_atomic(table, self.path)
        self._remove_own_files()
        return table


def results_file(path, names=("encounters.parquet", "sweep.parquet")) -> Path:
    """The results file meant by ``path``: the file, its ``.parts`` folder, or the output
    folder holding one of ``names``."""
    path = Path(path)
    if path.is_dir() and not path.name.endswith(".parts"):
        for name in names:
            candidate = path / name
            if candidate.exists() or (path / (name + ".parts")).is_dir():
                return candidate
    if path.name.endswith(".parts"):
        return path.with_name(path.name[:-len(".parts")])
    return path


def load_results(path):
    """The results table (pandas) of a campaign or sweep: its Parquet file, its
    ``.parts`` folder left by an interrupted run, or the output folder holding them."""
    file = results_file(path)
    store = ResultStore(file, pa.schema([]), key="")
    tables = [read_parquet(file)] if file.exists() else []
    tables += [read_parquet(p) for p in store.part_files()]
    if not tables:
        raise ConfigError(str(path), "no results file found")
    table = pa.concat_tables(tables, promote_options="default")
    frame = to_pandas(table)
    key = "encounter" if "encounter" in frame.columns else "run"
    if key in frame.columns:
        frame = frame.drop_duplicates(key, keep="last").sort_values(key)
    return frame.reset_index(drop=True)
