"""DataFrames and arrays as the long-format tables the dataset-card reader reads.

Everything from Python goes through the one Rust reader (the one ``odegrud prepare``
uses), so its checks and numbers are the command line's. This module only checks what
the frames look like, with messages that name the frame, row and column, and writes them.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Dict, Iterator, Mapping, Optional, Sequence

import numpy as np
import pandas as pd

from . import _odegrud
from ._odegrud import DataError

#: Default column names of the observation table (docs/own_data.md).
DEFAULT_COLUMNS = {"id": "id", "time": "time", "variable": "variable", "value": "value"}


def as_pandas(frame: Any, what: str) -> pd.DataFrame:
    """A pandas DataFrame from a pandas DataFrame or a pyarrow Table, with one flat name per
    column (a column by a repeated name would be a frame, not a column, to every check)."""
    if isinstance(frame, pd.DataFrame):
        df = frame
    elif hasattr(frame, "to_pandas"):  # pyarrow.Table, polars.DataFrame
        df = frame.to_pandas()
    else:
        raise DataError(f"{what}: expected a pandas DataFrame or a pyarrow Table, got {type(frame).__name__}")
    if isinstance(df.columns, pd.MultiIndex):
        shown = ", ".join(map(str, df.columns[:4])) + (", ..." if len(df.columns) > 4 else "")
        raise DataError(f"{what} has MultiIndex columns ({shown}): give one name per column (flatten them)")
    if df.columns.has_duplicates:
        twice = sorted({str(c) for c in df.columns[df.columns.duplicated()]})
        raise DataError(f"{what} has the column {', '.join(repr(c) for c in twice)} twice: rename or drop one copy")
    return df


def _need_columns(df: pd.DataFrame, names: Sequence[str], what: str) -> None:
    missing = [c for c in names if c not in df.columns]
    if missing:
        raise DataError(
            f"{what} has no column {', '.join(repr(c) for c in missing)} (its columns: {', '.join(map(str, df.columns))}); "
            "rename the columns or name them in card['columns']"
        )


def _plain(x: Any) -> Any:
    """A numpy scalar as the Python number it holds (its repr is the number, not np.int64(5))."""
    return x.item() if isinstance(x, np.generic) else x


def _first_bad(df: pd.DataFrame, mask: np.ndarray, column: str, what: str, why: str) -> None:
    if mask.any():
        row = int(np.flatnonzero(mask)[0])
        cell = _plain(df[column].iloc[row])
        raise DataError(f"{what} row {row} (index {_plain(df.index[row])!r}), column {column!r}: {cell!r} {why}")


def numeric_column(df: pd.DataFrame, column: str, what: str, bools: bool = False) -> np.ndarray:
    """The column as float64; a cell that is not a number is an error naming its row. With
    ``bools``, a boolean column (numpy's or pandas' nullable one) reads as 0/1: a label or
    flag column is naturally boolean, an id, time or value column is not."""
    s = df[column]
    if bools and pd.api.types.is_bool_dtype(s):
        return s.astype("Float64").to_numpy(dtype=np.float64, na_value=np.nan)
    if pd.api.types.is_timedelta64_dtype(s):
        return s.dt.total_seconds().to_numpy(dtype=np.float64) / 3600.0
    textual = s.dtype == object or pd.api.types.is_string_dtype(s)
    if pd.api.types.is_complex_dtype(s):
        raise DataError(f"{what} column {column!r} has dtype {s.dtype}: it must hold real numbers")
    if pd.api.types.is_bool_dtype(s) or not (pd.api.types.is_numeric_dtype(s) or textual):
        raise DataError(f"{what} column {column!r} has dtype {s.dtype}: it must hold numbers")
    values = pd.to_numeric(s, errors="coerce").to_numpy(dtype=np.float64)
    _first_bad(df, np.isnan(values) & s.notna().to_numpy(), column, what, "is not a number")
    return values


def id_column(df: pd.DataFrame, column: str, what: str) -> np.ndarray:
    """The id column as int64: whole numbers only (a float id like 1.5 is an error)."""
    values = numeric_column(df, column, what)
    _first_bad(df, np.isnan(values), column, what, "is missing: every row needs an id")
    _first_bad(df, values != np.floor(values), column, what, "is not a whole number")
    # Beyond int64 the cast would wrap (and the reader name an id the frame does not hold).
    _first_bad(df, np.abs(values) >= 2.0**63, column, what, "is not a whole number from 0 to 4294967295")
    return values.astype(np.int64)


def write_observations(df: pd.DataFrame, columns: Mapping[str, str], path: Path, what: str = "observations") -> np.ndarray:
    """Writes the observation rows with a value (a NaN value is no observation) and returns
    the positions in ``df`` of the rows written: line L of the file is row ``kept[L - 2]``."""
    df = as_pandas(df, what)
    _need_columns(df, [columns[k] for k in ("id", "time", "variable", "value")], what)
    values = numeric_column(df, columns["value"], what)
    kept = np.flatnonzero(~np.isnan(values))
    df = df.iloc[kept]
    values = values[kept]
    ids = id_column(df, columns["id"], what)
    times = numeric_column(df, columns["time"], what)
    _first_bad(df, np.isnan(times), columns["time"], what, "is missing: every observation needs a time")
    variable = df[columns["variable"]]
    _first_bad(df, variable.isna().to_numpy(), columns["variable"], what, "is missing: every observation needs a variable")
    categories = pd.Categorical(variable.astype(str) if not isinstance(variable.dtype, pd.CategoricalDtype) else variable)
    names = [str(c) for c in categories.categories]
    header = [columns["id"], columns["time"], columns["variable"], columns["value"]]
    with replaced(path) as tmp:
        _odegrud.write_observations(
            str(tmp),
            header,
            np.ascontiguousarray(ids, dtype="<i8").tobytes(),
            np.ascontiguousarray(times, dtype="<f8").tobytes(),
            np.ascontiguousarray(categories.codes, dtype="<i4").tobytes(),
            names,
            np.ascontiguousarray(values, dtype="<f8").tobytes(),
        )
    return kept


def write_wide(df: pd.DataFrame, id_name: str, path: Path, what: str) -> None:
    """Writes an outcomes or statics table (one row per id) as CSV; its checks are the reader's."""
    df = as_pandas(df, what)
    _need_columns(df, [id_name], what)
    out = df.copy()
    out[id_name] = id_column(df, id_name, what)
    for c in out.columns:
        if c != id_name:
            out[c] = numeric_column(out, c, what, bools=True)
    # Floats in their shortest round-trip form (pandas' default), as a CSV would hold them.
    with replaced(path) as tmp:
        out.to_csv(tmp, index=False, na_rep="")


@contextmanager
def replaced(path: Path) -> Iterator[Path]:
    """A temporary file beside ``path`` to write, renamed over ``path`` when the block ends
    without an error (removed otherwise): a reader of ``path`` (another thread's
    ``from_long`` of the same frames, a run reading the dataset) sees the old file or the
    new one, never a half-written one."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{threading.get_ident()}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


_FOLDER_LOCKS: Dict[str, threading.Lock] = {}
_FOLDER_LOCKS_GUARD = threading.Lock()


@contextmanager
def folder_lock(folder: Path) -> Iterator[None]:
    """One thread of this process at a time writes and reads the dataset folder ``folder``
    (two fits on the same arrays write the same digest-named folder)."""
    key = os.path.realpath(folder)
    with _FOLDER_LOCKS_GUARD:
        lock = _FOLDER_LOCKS.setdefault(key, threading.Lock())
    with lock:
        yield


def frames_digest(*frames: Optional[pd.DataFrame], card: Mapping[str, Any]) -> str:
    """A digest of the frames' contents and the card: names the dataset's default folder, so
    the same data lands in the same folder (and reuses its caches)."""
    h = hashlib.sha256(repr(sorted(card.items())).encode())
    for f in frames:
        if f is None:
            h.update(b"none")
            continue
        h.update(repr(list(f.columns)).encode())
        h.update(pd.util.hash_pandas_object(f, index=False).to_numpy().tobytes())
    return h.hexdigest()[:16]


def default_folder(name: str, digest: str) -> Path:
    """Where a dataset made from frames lives unless told: $ODEGRUD_DATA, else the system's
    temporary folder, under odegrud-datasets/<name>-<digest>/."""
    root = Path(os.environ.get("ODEGRUD_DATA") or Path(tempfile.gettempdir()) / "odegrud-datasets")
    return root / f"{name}-{digest}"


def card_yaml(card: Mapping[str, Any]) -> str:
    """The card as YAML (JSON is YAML: the Rust reader names a bad key by line)."""
    import json

    for key, value in card.items():
        try:
            json.dumps(value)
        except (TypeError, ValueError) as e:
            raise DataError(f"card[{key!r}]: {e}: a card holds strings, numbers, lists and dicts (docs/own_data.md)") from None
    return json.dumps(dict(card), indent=2) + "\n"


def line_to_row(message: str, file_name: str, kept: np.ndarray, index: pd.Index, what: str) -> str:
    """Adds to a reader error naming ``file_name`` line L which row of the frame that is."""
    import re

    m = re.search(re.escape(file_name) + r"[^0-9]*line (\d+)", message)
    if not m:
        return message
    line = int(m.group(1))
    if 2 <= line < len(kept) + 2:
        row = int(kept[line - 2])
        return f"{message}\n(line {line} of {file_name} is row {row}, index {_plain(index[row])!r}, of the {what} frame)"
    return message


def long_from_arrays(
    X: np.ndarray, times: Optional[np.ndarray] = None, names: Optional[Sequence[str]] = None, ids: Optional[np.ndarray] = None
) -> pd.DataFrame:
    """PyPOTS-style arrays as a long table: ``X`` (n, T, D) with NaN for a missing value,
    ``times`` (n, T) or (T,) in hours (default: step t at hour t), channel ``names`` (default
    x0, x1, ...), record ``ids`` (default 0..n-1)."""
    X = sample_array(X)
    n, t, d = X.shape
    if times is None:
        times = np.broadcast_to(np.arange(t, dtype=np.float64), (n, t))
    times = float_array(times, "times")
    if times.shape == (t,):
        times = np.broadcast_to(times, (n, t))
    if times.shape != (n, t):
        raise DataError(f"times must have shape ({n}, {t}) or ({t},) to match X {X.shape}, not {times.shape}")
    names = list(names) if names is not None else [f"x{j}" for j in range(d)]
    if len(names) != d:
        raise DataError(f"{len(names)} channel names for {d} channels")
    seen: Dict[str, int] = {}
    for j, name in enumerate(map(str, names)):
        if name in seen:
            raise DataError(f"channel_names: {name!r} is given twice (channels {seen[name]} and {j}): each channel needs its own name")
        seen[name] = j
    ids = np.arange(n, dtype=np.int64) if ids is None else np.asarray(ids, dtype=np.int64)
    if ids.shape != (n,):
        raise DataError(f"ids must have shape ({n},), not {ids.shape}")
    obs = ~np.isnan(X)
    i, s, j = np.nonzero(obs)
    return pd.DataFrame(
        {
            "id": ids[i],
            "time": times[i, s],
            "variable": pd.Categorical.from_codes(j, categories=names),
            "value": X[i, s, j],
        }
    )


def float_array(a: Any, what: str) -> np.ndarray:
    """``a`` as a float64 array; a DataError unless it is a rectangular array of real numbers
    (NaN for a missing value)."""
    if a is None:
        raise DataError(f"{what} is None: give an array of numbers")
    try:
        arr = np.asarray(a)
    except ValueError as e:  # a ragged nested list
        raise DataError(f"{what} is not a rectangular array: {e}") from None
    if arr.dtype.kind == "c":
        raise DataError(f"{what} holds complex numbers (dtype {arr.dtype}): it must hold real numbers")
    if arr.dtype.kind in "mM":
        raise DataError(f"{what} holds dates or durations (dtype {arr.dtype}): give numbers (hours)")
    try:
        return arr.astype(np.float64)
    except (TypeError, ValueError) as e:
        raise DataError(f"{what} must hold numbers (NaN for a missing value): {e}") from None


def sample_array(X: Any) -> np.ndarray:
    """``X`` as a float64 array of shape (samples, time steps, channels)."""
    X = float_array(X, "X")
    if X.ndim != 3:
        raise DataError(f"X must have 3 dimensions (samples, time steps, channels), not shape {X.shape}")
    return X


def check_observed(X: np.ndarray) -> None:
    """Refuses samples of ``X`` with no observed value: odegrud cannot see such a record."""
    empty = np.flatnonzero(np.isnan(X).all(axis=(1, 2)))
    if len(empty):
        raise DataError(f"sample(s) {empty[:10].tolist()} of X have no observed value at all: odegrud cannot see such a record")
