"""`Classifier`: scikit-learn style ``fit`` / ``predict_proba`` on PyPOTS-style arrays."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

import numpy as np
import pandas as pd

from . import _frames
from ._dataset import Dataset
from ._model import Model
from ._odegrud import DataError, TrainingError
from ._train import Run, train


class Classifier:
    """A GRU-D, ODE or tree classifier on arrays ``X`` of shape (n, T, D), NaN = missing.

    ``fit`` turns the arrays into a long-format dataset and trains one odegrud run on
    fold 0 of its stratified 5-fold split: 3/5 of the samples train, 1/5 is the validation
    split early stopping and model selection use, and 1/5 is held out (its AUROC is in
    :attr:`heldout_metrics_`). Everything is the CLI's: :attr:`run_` is an ordinary run
    folder, :attr:`model_` an exported model file. Each ``fit`` trains a new run folder
    ``<out>/<kind>-seed<seed>-<random>`` (``out`` default: a new temporary folder), so
    fitting again, after Ctrl-C, or several clones at once in one ``out`` never collide.

    Bad arrays raise :class:`odegrud.DataError` naming the array: a shape other than
    (n, T, D), values that are not real numbers, labels other than 0, 1 or NaN, a sample
    with nothing observed, repeated channel names.

    ``kind``: any ``model.kind`` (grud, gru_mean, gru_forward, gru_simple, ode_grud,
    ext_ode_grud, ode_rnn, latent_ode_rnn, latent_ode_ode, latent_ode_poisson, gbdt);
    ``model_options``: further ``model.*`` keys (e.g. ``solver={"method": "rk4"}``).
    """

    def __init__(
        self,
        kind: str = "grud",
        hidden: Optional[int] = None,
        dropout: Optional[float] = None,
        lr: float = 1e-3,
        epochs: int = 30,
        batch_size: int = 64,
        patience: int = 5,
        seed: int = 0,
        resolution_minutes: int = 60,
        out: Optional[str] = None,
        progress: bool = False,
        **model_options: Any,
    ):
        self.kind = kind
        self.hidden = hidden
        self.dropout = dropout
        self.lr = lr
        self.epochs = epochs
        self.batch_size = batch_size
        self.patience = patience
        self.seed = seed
        self.resolution_minutes = resolution_minutes
        self.out = out
        self.progress = progress
        self.model_options = model_options

    # scikit-learn's estimator protocol (clone, GridSearchCV).
    def get_params(self, deep: bool = True) -> Dict[str, Any]:
        params = {k: getattr(self, k) for k in ("kind", "hidden", "dropout", "lr", "epochs", "batch_size", "patience", "seed", "resolution_minutes", "out", "progress")}
        params.update(self.model_options)
        return params

    def set_params(self, **params: Any) -> "Classifier":
        for k, v in params.items():
            if hasattr(self, k) and k != "model_options":
                setattr(self, k, v)
            else:
                self.model_options[k] = v
        return self

    def _config(self, dataset: Dataset, out: Path) -> Dict[str, Any]:
        model: Dict[str, Any] = {"kind": self.kind, **self.model_options}
        if self.hidden is not None:
            model["hidden"] = self.hidden
        if self.dropout is not None:
            model["dropout"] = self.dropout
        return {
            "data": {"card": str(dataset.card_path), "problem": "card_online" if dataset.online else "card", "resolution_minutes": self.resolution_minutes},
            "model": model,
            "optimizer": {"lr": self.lr},
            "training": {"epochs": self.epochs, "batch_size": self.batch_size, "patience": self.patience, "seed": self.seed, "fold": 0},
            "output": {"dir": str(out)},
        }

    def fit(
        self,
        X: np.ndarray,
        y: np.ndarray,
        times: Optional[np.ndarray] = None,
        channel_names: Optional[Sequence[str]] = None,
        label_times: Optional[np.ndarray] = None,
    ) -> "Classifier":
        """Trains on ``X`` (n, T, D) with NaN for missing values, binary labels ``y`` (n,) or
        (n, K) for K tasks, and optional ``times`` (n, T) or (T,) in hours (default: step t
        at hour t).

        Per-time labels (one task, predicted at several times of each sample from one pass):
        ``label_times`` (n, L) or (L,) in hours and ``y`` (n, L), the label at each of them;
        NaN in either is no label row. Each label reads the observations before its time
        (docs/online.md); the run is ``data.problem: card_online``."""
        X = _frames.sample_array(X)
        if label_times is None:
            at, outcomes = None, _stay_outcomes(X.shape, y)
        else:
            at, labels = _label_rows(X.shape[0], y, label_times)
            keep = ~(np.isnan(at) | np.isnan(labels))
            outcomes = pd.DataFrame({"id": np.nonzero(keep)[0], "time": at[keep], "y": labels[keep]})
        tasks = [str(c) for c in outcomes.columns if c not in ("id", "time")]
        names = list(channel_names) if channel_names is not None else [f"x{j}" for j in range(X.shape[2])]
        obs = _frames.long_from_arrays(X, times, names)
        _frames.check_observed(X)
        # The window reaches the last observation, and the last label time of per-time labels.
        last = float(obs["time"].max()) if len(obs) else 1.0
        if at is not None and len(outcomes):
            last = max(last, float(outcomes["time"].max()))
        card: Dict[str, Any] = {
            "name": "arrays" if at is None else "arrays_online",
            "time_unit": "hours",
            "window_hours": float(max(1, math.ceil(last))),
            "labels": tasks,
            "variables": [{"name": n} for n in names],
        }
        if at is not None:
            card["online"] = True
        self.label_times_ = at
        dataset = Dataset.from_long(obs, outcomes, card=card)
        out = Path(self.out) if self.out is not None else Path(tempfile.mkdtemp(prefix="odegrud-fit-"))
        # Each fit is a new run folder in `out` (claimed by creating it): fitting again, after
        # Ctrl-C, or clones (GridSearchCV) fitting at once in one `out` never meet a run folder
        # that holds another fit's checkpoint. The data cache in `out/cache/` is shared.
        try:
            out.mkdir(parents=True, exist_ok=True)
            run_dir = Path(tempfile.mkdtemp(prefix=f"{self.kind}-seed{self.seed}-", dir=out))
        except OSError as e:
            raise TrainingError(f"out={str(out)!r} cannot hold the run folder: {e.strerror or e}") from None
        config = self._config(dataset, out)
        config["output"]["run_name"] = run_dir.name
        try:
            self.run_: Run = train(config, progress=self.progress)
        except BaseException:
            if not any(run_dir.iterdir()):  # refused before it started: leave no empty folder
                run_dir.rmdir()
            raise
        self.model_: Model = self.run_.export(out / f"{self.run_.dir.name}.safetensors")
        self.dataset_ = dataset
        self.tasks_: List[str] = tasks
        self.window_hours_ = card["window_hours"]
        self.channel_names_ = names
        self.classes_ = np.array([0, 1])
        self.heldout_metrics_: Dict[str, Any] = self.run_.summary["test"]
        return self

    def predict_proba(self, X: np.ndarray, times: Optional[np.ndarray] = None, label_times: Optional[np.ndarray] = None) -> np.ndarray:
        """For one task, scikit-learn's (n, 2) array [P(y=0), P(y=1)]; for K tasks, (n, K)
        probabilities of each task. Rows follow ``X``'s samples.

        Fitted on per-time labels: ``label_times`` (n, L) or (L,) hours is required, and the
        result is (n, L), the probability of a positive label at each label time (NaN where
        the label time is NaN), from one pass over each sample."""
        if not hasattr(self, "model_"):
            raise DataError("this Classifier is not fitted yet: call fit(X, y) first")
        if getattr(self, "label_times_", None) is not None or label_times is not None:
            return self._predict_at_times(X, times, label_times)
        X = _frames.sample_array(X)
        obs = _frames.long_from_arrays(X, times, self.channel_names_)
        _frames.check_observed(X)
        p = self.model_.predict_proba(obs)
        order = np.argsort(self.model_.last_ids)
        p = p[order]
        return np.column_stack([1.0 - p[:, 0], p[:, 0]]) if p.shape[1] == 1 else p

    def _predict_at_times(self, X: np.ndarray, times: Optional[np.ndarray], label_times: Optional[np.ndarray]) -> np.ndarray:
        if getattr(self, "label_times_", None) is None:
            raise DataError("label_times= is for a Classifier fitted on per-time labels (fit(X, y, label_times=...))")
        if label_times is None:
            raise DataError("this Classifier was fitted on per-time labels: give label_times= (n, L) or (L,) hours")
        X = _frames.sample_array(X)
        obs = _frames.long_from_arrays(X, times, self.channel_names_)
        _frames.check_observed(X)
        at = _times_array(X.shape[0], label_times)
        sample, step = np.nonzero(~np.isnan(at))
        # Rows sorted by sample, then time: the order the model returns its rows in.
        order = np.lexsort((at[sample, step], sample))
        sample, step = sample[order], step[order]
        frame = pd.DataFrame({"id": sample, "time": at[sample, step]})
        p = self.model_.predict_proba(obs, label_times=frame)
        if len(p) != len(frame) or not np.array_equal(self.model_.last_ids, sample):
            raise DataError(f"{len(frame)} label times given, {len(p)} predicted: every label time needs its sample's observations")
        out = np.full(at.shape, np.nan)
        out[sample, step] = p[:, 0]
        return out

    def predict(self, X: np.ndarray, times: Optional[np.ndarray] = None) -> np.ndarray:
        """0/1 predictions at probability 0.5: (n,) for one task, (n, K) for K."""
        p = self.predict_proba(X, times)
        return (p[:, 1] >= 0.5).astype(int) if len(self.tasks_) == 1 else (p >= 0.5).astype(int)


def _stay_outcomes(shape: Any, y: Any) -> pd.DataFrame:
    """One row per sample of X (of ``shape``): ``id`` and its K labels (``y`` (n,) or (n, K);
    NaN: missing)."""
    n = shape[0]
    labels = _frames.float_array(y, "y")
    given = labels.shape
    if labels.ndim == 1:
        labels = labels[:, None]
    if labels.ndim != 2 or labels.shape[0] != n:
        raise DataError(f"y must have shape ({n},) or ({n}, K) to match X {shape}, not {given}")
    _check_labels(labels)
    tasks = ["y"] if labels.shape[1] == 1 else [f"y{k}" for k in range(labels.shape[1])]
    return pd.DataFrame({"id": np.arange(n), **{t: labels[:, k] for k, t in enumerate(tasks)}})


def _times_array(n: int, label_times: Any) -> np.ndarray:
    """Label times as an (n, L) array of hours (NaN: no label row)."""
    at = _frames.float_array(label_times, "label_times")
    if at.ndim == 1:
        at = np.broadcast_to(at, (n, at.shape[0])).copy()
    if at.ndim != 2 or at.shape[0] != n:
        raise DataError(f"label_times must have shape ({n}, L) or (L,), not {np.shape(label_times)}")
    return at


def _label_rows(n: int, y: Any, label_times: Any):
    """Per-time labels as two (n, L) arrays, label times (hours) and labels; NaN is no row."""
    at = _times_array(n, label_times)
    labels = _frames.float_array(y, "y")
    if labels.shape != at.shape:
        raise DataError(f"y must have shape {at.shape} (one label per label time), not {labels.shape}")
    _check_labels(labels)
    return at, labels


def _check_labels(labels: np.ndarray) -> None:
    """Binary labels only: 0 or 1, NaN for a missing one (the first bad sample named)."""
    bad = ~(np.isnan(labels) | (labels == 0) | (labels == 1))
    if bad.any():
        sample, task = (int(i) for i in np.argwhere(bad)[0])
        found = np.unique(labels[~np.isnan(labels)])
        shown = ", ".join(f"{v:g}" for v in found[:10]) + (", ..." if len(found) > 10 else "")
        where = f"sample {sample}" if labels.shape[1] == 1 else f"sample {sample}, task {task}"
        raise DataError(f"y must be 0 or 1 (NaN for a missing label): {where} is {labels[sample, task]:g}; y holds {shown}")
