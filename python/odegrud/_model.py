"""`load` and `Model`: an exported model file (``odegrud export``) and ``odegrud predict``."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Union

import numpy as np
import pandas as pd

from . import _frames, _odegrud
from ._odegrud import DataError

PathLike = Union[str, "os.PathLike[str]"]


def load(path: PathLike) -> "Model":
    """An exported model file (``odegrud export``); its checksum is checked (ModelError)."""
    return Model(path)


def export_ensemble(runs: Sequence[Any], path: PathLike) -> "Model":
    """``odegrud export --run A --run B ...``: the best models of several finished runs (``Run``
    objects or run folders reading the same data) as one file whose predictions are the mean
    of theirs, loaded."""
    folders = [str(getattr(r, "dir", r)) for r in runs]
    _odegrud.export_ensemble(folders, str(path))
    return load(path)


class Model:
    """A trained model from its exported file; predicts as ``odegrud predict`` does."""

    def __init__(self, path: PathLike):
        self.path = Path(path)
        info = json.loads(_odegrud.model_card(str(self.path)))
        #: The model card (config, channels, normalisation, tasks, training data, provenance);
        #: for an ensemble file (``odegrud export --run A --run B ...``) its first member's.
        self.card: Dict[str, Any] = info["card"]
        #: Every member's card: one for a single model; an ensemble predicts their mean.
        self.members: List[Dict[str, Any]] = info["members"]
        #: The dataset card the model was trained on (``None`` for PhysioNet models).
        self.dataset_card: Optional[Dict[str, Any]] = info["dataset"]
        #: Record ids of the rows of the last :meth:`predict_proba`, in order.
        self.last_ids: Optional[np.ndarray] = None
        #: The label times (hours) of the rows of the last prediction of a model of per-time labels.
        self.last_times: Optional[np.ndarray] = None

    def __repr__(self) -> str:
        members = f", members={len(self.members)}" if len(self.members) > 1 else ""
        return f"Model({str(self.path)!r}, kind={self.kind!r}, tasks={self.tasks}{members})"

    @property
    def kind(self) -> str:
        return str(self.card["config"]["model"]["kind"])

    @property
    def tasks(self) -> List[str]:
        return list(self.card["task_names"])

    @property
    def channels(self) -> List[str]:
        return list(self.card["channels"])

    @property
    def online(self) -> bool:
        """Whether the model predicts at label times (trained on per-time labels)."""
        return str(self.card["config"]["data"]["problem"]).endswith("_online")

    def predict_proba(self, observations: Any, statics: Any = None, lenient: bool = False, label_times: Any = None) -> np.ndarray:
        """Probabilities, shape (n_records, n_tasks), rows sorted by record id (in
        :attr:`last_ids`).

        ``observations``: a DataFrame (or pyarrow Table) in the long layout (for a model
        trained on a dataset card: that card's column names and time unit; for a PhysioNet
        model: id, time in hours, variable, value with PhysioNet's parameter names), or a
        path that ``odegrud predict --record`` reads. ``statics``: optional, id and one column
        per static variable, entered at time 0.

        A model of per-time labels (:attr:`online`) takes ``label_times``: a frame (or a
        path) with the id and time columns of the card, one row per prediction; it then
        returns (n_rows, n_tasks), one row per label time in record order, then time order
        (ids in :attr:`last_ids`, times in hours in :attr:`last_times`), each from the events
        before its time (``odegrud predict --label-times``). Without it, one row per record:
        the risk after the record's last step.
        """
        if label_times is not None:
            return self._predict_at_times(observations, statics, lenient, label_times)
        with tempfile.TemporaryDirectory(prefix="odegrud-predict-") as tmp:
            if isinstance(observations, (str, os.PathLike)):
                if statics is not None:
                    raise DataError("statics= goes with a DataFrame of observations, not with a path")
                path = Path(observations)
            elif self.dataset_card is not None:
                path = self._write_card_observations(observations, statics, Path(tmp))
            else:
                path = self._write_physionet_records(observations, statics, Path(tmp))
            _, ids, probs = _odegrud.predict(str(self.path), str(path), lenient)
        self.last_ids = np.asarray(ids, dtype=np.int64)
        return np.asarray(probs, dtype=np.float64).reshape(len(ids), len(self.tasks))

    def predict_frame(self, observations: Any, statics: Any = None, lenient: bool = False, label_times: Any = None) -> pd.DataFrame:
        """:meth:`predict_proba` as a DataFrame indexed by record id (and, for a model of
        per-time labels, time), one column per task."""
        p = self.predict_proba(observations, statics, lenient, label_times)
        if label_times is not None:
            index = pd.MultiIndex.from_arrays([self.last_ids, self.last_times], names=["record_id", "time"])
            return pd.DataFrame(p, index=index, columns=self.tasks)
        return pd.DataFrame(p, index=pd.Index(self.last_ids, name="record_id"), columns=self.tasks)

    def _predict_at_times(self, observations: Any, statics: Any, lenient: bool, label_times: Any) -> np.ndarray:
        if not self.online:
            raise DataError("label_times= is for a model of per-time labels (trained with data.problem card_online); this one predicts one row per record")
        with tempfile.TemporaryDirectory(prefix="odegrud-predict-") as tmp:
            if isinstance(observations, (str, os.PathLike)):
                if statics is not None:
                    raise DataError("statics= goes with a DataFrame of observations, not with a path")
                path = Path(observations)
            else:
                path = self._write_card_observations(observations, statics, Path(tmp))
            if isinstance(label_times, (str, os.PathLike)):
                times_path = Path(label_times)
            else:
                columns = self._columns()
                frame = _frames.as_pandas(label_times, "label_times")
                _frames._need_columns(frame, [columns["id"], columns["time"]], "label_times")
                times_path = Path(tmp) / "label_times.csv"
                _frames.write_wide(frame[[columns["id"], columns["time"]]], columns["id"], times_path, "label_times")
            _, ids, times, probs = _odegrud.predict_at_times(str(self.path), str(path), str(times_path), lenient)
        self.last_ids = np.asarray(ids, dtype=np.int64)
        self.last_times = np.asarray(times, dtype=np.float64)
        return np.asarray(probs, dtype=np.float64).reshape(len(ids), len(self.tasks))

    def _columns(self) -> Dict[str, str]:
        return {**_frames.DEFAULT_COLUMNS, **(self.dataset_card or {}).get("columns", {})}

    def _with_statics(self, obs: pd.DataFrame, statics: Any, columns: Dict[str, str]) -> pd.DataFrame:
        if statics is None:
            return obs
        stat = _frames.as_pandas(statics, "statics")
        idc = columns["id"]
        if idc not in stat.columns:
            raise DataError(f"statics has no column {idc!r} (its columns: {', '.join(map(str, stat.columns))})")
        long = stat.melt(id_vars=[idc], var_name=columns["variable"], value_name=columns["value"])
        long[columns["time"]] = 0
        return pd.concat([long[[idc, columns["time"], columns["variable"], columns["value"]]], obs], ignore_index=True)

    def _write_card_observations(self, observations: Any, statics: Any, tmp: Path) -> Path:
        columns = self._columns()
        obs = _frames.as_pandas(observations, "observations")
        obs = self._with_statics(obs, statics, columns)
        path = tmp / "observations.csv"
        kept = _frames.write_observations(obs, columns, path)
        self._kept, self._index = kept, obs.index
        return path

    def _write_physionet_records(self, observations: Any, statics: Any, tmp: Path) -> Path:
        """PhysioNet record files (``Time,Parameter,Value`` with hh:mm times) from a long frame."""
        columns = dict(_frames.DEFAULT_COLUMNS)
        obs = self._with_statics(_frames.as_pandas(observations, "observations"), statics, columns)
        for c in columns.values():
            if c not in obs.columns:
                raise DataError(f"observations has no column {c!r} (its columns: {', '.join(map(str, obs.columns))})")
        ids = _frames.id_column(obs, "id", "observations")
        hours = _frames.numeric_column(obs, "time", "observations")
        values = _frames.numeric_column(obs, "value", "observations")
        minutes = np.floor(hours * 60.0 + 1e-9).astype(np.int64)
        folder = tmp / "records"
        folder.mkdir()
        frame = pd.DataFrame({"id": ids, "min": minutes, "var": obs["variable"].astype(str).to_numpy(), "value": values})
        frame = frame[~np.isnan(values)]
        for rid, rows in frame.groupby("id", sort=True):
            lines = ["Time,Parameter,Value", f"00:00,RecordID,{rid}"]
            # repr: a float's shortest round-trip text, as the record files hold it.
            lines += [f"{m // 60:02d}:{m % 60:02d},{v},{x!r}" for m, v, x in zip(rows["min"].tolist(), rows["var"].tolist(), rows["value"].tolist())]
            (folder / f"{rid}.txt").write_text("\n".join(lines) + "\n")
        return folder
