"""`Dataset`: a prepared dataset, from DataFrames, a dataset card or PhysioNet files."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Union

import numpy as np
import pandas as pd

from . import _frames, _odegrud
from ._odegrud import DataError

PathLike = Union[str, "os.PathLike[str]"]


@dataclass(frozen=True)
class Dataset:
    """A dataset odegrud can train on, checked and summarised by the Rust reader.

    Made by :meth:`from_long` (DataFrames), :meth:`from_card` (a dataset card file, see
    docs/own_data.md) or :meth:`from_physionet` (PhysioNet 2012 files). Pass it to
    :func:`odegrud.train` as ``data=``: the run then reads it as ``odegrud train`` reads
    ``data.card`` (or ``data.dir``), so a run from Python is reproducible from the CLI.
    """

    #: The dataset card (``None`` for PhysioNet data).
    card_path: Optional[Path]
    #: The PhysioNet folder (``None`` for card data).
    physionet_dir: Optional[Path]
    #: The PhysioNet set letter ("a", "b", "c").
    physionet_set: str
    #: Labelled records.
    records: int
    #: Input channel names, in column order.
    channels: List[str]
    #: Task (label) names.
    tasks: List[str]
    #: Positive labels per task.
    positives: List[int]
    #: Cross-validation folds.
    folds: int
    _summary: Dict[str, Any] = field(repr=False, default_factory=dict)

    @property
    def online(self) -> bool:
        """Whether the labels are per-time (label rows at times; ``data.problem: card_online``)."""
        return self._summary.get("label_rows") is not None

    @property
    def label_rows(self) -> Optional[int]:
        """Per-time labels: how many label rows (``None`` for one label per record)."""
        return self._summary.get("label_rows")

    @classmethod
    def _from_summary(cls, summary: str, card: Optional[Path], dir: Optional[Path], set: str) -> "Dataset":
        s = json.loads(summary)
        return cls(card, dir, set, s["records"], s["channels"], s["tasks"], s["positives"], s["folds"], s)

    @classmethod
    def from_card(cls, path: PathLike, lenient: bool = False) -> "Dataset":
        """A long-format dataset described by a dataset card (YAML): ``odegrud prepare --card``."""
        card = Path(path).resolve()
        return cls._from_summary(_odegrud.prepare_card(str(card), lenient), card, None, "a")

    @classmethod
    def from_physionet(cls, dir: Optional[PathLike] = None, set: str = "a", lenient: bool = False) -> "Dataset":
        """PhysioNet 2012: ``dir`` holds ``set-<set>.tar.gz`` (or ``set-<set>/``) and
        ``Outcomes-<set>.txt``; default ``$PHYSIONET_DIR``."""
        folder = dir if dir is not None else os.environ.get("PHYSIONET_DIR")
        if folder is None:
            raise DataError("from_physionet: give dir=, or set PHYSIONET_DIR to the folder with set-a.tar.gz and Outcomes-a.txt")
        folder = Path(folder).resolve()
        return cls._from_summary(_odegrud.prepare_physionet(str(folder), set, lenient), None, folder, set)

    @classmethod
    def from_long(
        cls,
        observations: Any,
        outcomes: Any,
        statics: Any = None,
        card: Optional[Mapping[str, Any]] = None,
        path: Optional[PathLike] = None,
        lenient: bool = False,
    ) -> "Dataset":
        """A dataset from DataFrames (pandas, or pyarrow Tables) in the long layout of
        docs/own_data.md.

        - ``observations``: one observation a row, columns id, time, variable, value (or the
          names in ``card["columns"]``); a NaN value is no observation. Times are numbers in
          ``card["time_unit"]`` (default hours) since the record's start, or timedeltas.
        - ``outcomes``: id and one 0/1 column per task (``card["labels"]``, default every
          column but the id); NaN is a missing label. With a time column (the
          observations' time column name, ``card["columns"]["time"]``), the labels are
          per-time: several rows per id, one per label time, each predicted from what was
          observed before it (the card gets ``online: true``; :meth:`overrides` then sets
          ``data.problem=card_online``; docs/online.md).
        - ``statics``: optional, id and one column per static variable (entered at time 0).
        - ``card``: the dataset card's keys besides ``files`` (docs/own_data.md):
          ``window_hours`` (default: the last time rounded up), ``labels``, ``variables``,
          ``time_unit``, ``columns``, ``name``, ``drop_outside_window``, ...

        The tables and the card are written to ``path`` (default: a folder named by their
        digest under ``$ODEGRUD_DATA`` or the system's temporary folder), then read by the
        same reader as the CLI's.
        """
        obs = _frames.as_pandas(observations, "observations")
        outc = _frames.as_pandas(outcomes, "outcomes")
        stat = None if statics is None else _frames.as_pandas(statics, "statics")
        if card is not None and not isinstance(card, Mapping):
            raise DataError(f"card must be a dict of dataset-card keys (docs/own_data.md: labels, window_hours, columns, ...), not {type(card).__name__}")
        spec: Dict[str, Any] = dict(card or {})
        if "files" in spec:
            raise DataError("card: leave out 'files': from_long writes the tables itself (give path= to choose where)")
        if not isinstance(spec.get("columns") or {}, Mapping):
            raise DataError(f"card['columns'] must be a dict such as {{'id': 'stay_id', 'time': 'minute'}}, not {type(spec['columns']).__name__}")
        columns = {**_frames.DEFAULT_COLUMNS, **dict(spec.get("columns") or {})}
        spec["columns"] = columns
        spec.setdefault("name", "dataframe")
        spec.setdefault("time_unit", "hours")
        id_name = columns["id"]
        if columns["time"] in outc.columns:
            spec.setdefault("online", True)
        label_columns = [c for c in outc.columns if c != id_name and not (spec.get("online") and c == columns["time"])]
        if "labels" not in spec:
            spec["labels"] = [str(c) for c in label_columns]
        if "window_hours" not in spec:
            spec["window_hours"] = _default_window(obs, columns["time"], spec["time_unit"])
        if pd.api.types.is_timedelta64_dtype(obs[columns["time"]]) if columns["time"] in obs.columns else False:
            spec["time_unit"] = "hours"
        _frames.card_yaml(spec)  # a value no card can hold is refused before a folder is made
        folder = Path(path) if path is not None else _frames.default_folder(str(spec["name"]), _frames.frames_digest(obs, outc, stat, card=spec))
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise DataError(f"path {folder} cannot hold the dataset's files: {e.strerror or e} (give path= a folder, or a name to create)") from None
        files = {"observations": "observations.csv", "outcomes": "outcomes.csv"}
        if stat is not None:
            files["statics"] = "statics.csv"
        spec["files"] = files
        card_text = _frames.card_yaml(spec)
        # Each file is written beside its place and renamed over it, and one thread at a
        # time writes and reads the folder: two fits on the same frames share the folder.
        with _frames.folder_lock(folder):
            if stat is not None:
                _frames.write_wide(stat, id_name, folder / "statics.csv", "statics")
            _frames.write_wide(outc, id_name, folder / "outcomes.csv", "outcomes")
            kept = _frames.write_observations(obs, columns, folder / "observations.csv")
            card_file = folder / "card.yaml"
            with _frames.replaced(card_file) as tmp:
                tmp.write_text(card_text)
            try:
                return cls.from_card(card_file, lenient)
            except DataError as e:
                message = _frames.line_to_row(str(e), "observations.csv", kept, obs.index, "observations")
                message = _frames.line_to_row(message, "outcomes.csv", np.arange(len(outc)), outc.index, "outcomes")
                if stat is not None:
                    message = _frames.line_to_row(message, "statics.csv", np.arange(len(stat)), stat.index, "statics")
                raise DataError(message) from None

    def overrides(self) -> List[str]:
        """The ``--set`` overrides that make a config read this dataset."""
        if self.card_path is not None:
            return [f"data.card={self.card_path}", f"data.problem={'card_online' if self.online else 'card'}"]
        return [f"data.dir={self.physionet_dir}", f"data.set={self.physionet_set}"]


def _default_window(obs: pd.DataFrame, time_column: str, unit: str) -> float:
    """The last observation time in hours, rounded up to a whole hour (at least 1)."""
    import math

    if time_column not in obs.columns or len(obs) == 0:
        return 48.0
    t = obs[time_column]
    if pd.api.types.is_timedelta64_dtype(t):
        hours = t.max().total_seconds() / 3600.0
    else:
        # Finite times only: an infinite one is the reader's error, naming its row.
        numbers = pd.to_numeric(t, errors="coerce")
        last = numbers[np.isfinite(numbers.to_numpy(dtype=np.float64, na_value=np.nan))].max() if pd.api.types.is_numeric_dtype(numbers) else np.nan
        scale = {"hours": 1.0, "minutes": 1 / 60.0, "seconds": 1 / 3600.0}.get(unit)
        if scale is None or pd.isna(last):
            return 48.0
        hours = float(last) * scale
    if not math.isfinite(hours):
        return 48.0
    return float(max(1, math.ceil(hours)))
