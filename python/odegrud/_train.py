"""`train` and `Run`: ``odegrud train`` and ``odegrud evaluate`` from Python."""

from __future__ import annotations

import json
import logging
import os
import tempfile
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Union

from . import _odegrud
from ._dataset import Dataset
from ._odegrud import ConfigError

log = logging.getLogger("odegrud")

PathLike = Union[str, "os.PathLike[str]"]


class TrainingInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped :func:`train` after the batch under way: every finished epoch is in the
    run's checkpoint, and ``train(..., resume=True)`` (or ``odegrud train --resume``) goes on
    from there to the result an uninterrupted run gives."""

    def __init__(self, run_dir: Path, epochs_done: int):
        super().__init__(
            f"training stopped after {epochs_done} finished epoch(s); resume with "
            f"odegrud.train(..., resume=True) or odegrud train --resume (run folder {run_dir})"
        )
        self.run_dir = run_dir
        self.epochs_done = epochs_done


def _override_text(key: str, value: Any) -> str:
    if isinstance(value, bool):
        value = "true" if value else "false"
    elif isinstance(value, (list, tuple)):
        value = json.dumps(list(value))
    elif value is None:
        value = "null"
    return f"{key}={value}"


def _overrides(set: Union[None, Mapping[str, Any], Sequence[str]]) -> List[str]:
    if set is None:
        return []
    if isinstance(set, Mapping):
        return [_override_text(k, v) for k, v in set.items()]
    if isinstance(set, str):
        raise ConfigError(f"set={set!r}: give a dict {{'optimizer.lr': 5e-4}} or a list of 'section.key=value' strings")
    return list(set)


def _config_file(config: Union[PathLike, Mapping[str, Any]]) -> Path:
    """A config path as given, or a dict written as a YAML file (JSON is YAML)."""
    if isinstance(config, Mapping):
        fd, name = tempfile.mkstemp(prefix="odegrud-config-", suffix=".yaml")
        with os.fdopen(fd, "w") as f:
            json.dump(dict(config), f, indent=2)
        return Path(name)
    return Path(config)


def _epochs_in(run_dir: Path) -> List[Dict[str, Any]]:
    metrics = run_dir / "metrics.jsonl"
    if not metrics.exists():
        return []
    return [json.loads(line) for line in metrics.read_text().splitlines() if line.strip()]


class _Progress:
    """The trainer's reports: a tqdm bar over batches when tqdm is installed (and
    ``progress`` is true), one log line per epoch otherwise."""

    def __init__(self, enabled: bool, label: str, epochs: int):
        self.enabled, self.label, self.epochs = enabled, label, epochs
        self.bar = None
        self.tqdm = None
        if enabled:
            try:
                from tqdm.auto import tqdm

                self.tqdm = tqdm
            except ImportError:
                pass

    def __call__(self, kind: str, *values: Any) -> None:
        if kind == "batch":
            done, total, epoch, loss = values
            if self.tqdm is not None:
                if self.bar is None:
                    self.bar = self.tqdm(total=total, unit="batch", desc=self.label)
                self.bar.update(done - self.bar.n)
                self.bar.set_postfix(epoch=epoch + 1, loss=f"{loss:.4f}", refresh=False)
        elif kind == "epoch":
            record = json.loads(values[0])
            if self.bar is not None:
                self.bar.set_postfix(epoch=record["epoch"] + 1, val_auroc=f"{record['val_auroc']:.4f}")
            elif self.enabled:
                log.info("epoch %d/%d: val AUROC %.4f, train loss %.4f", record["epoch"] + 1, self.epochs, record["val_auroc"], record["train_loss"])

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def train(
    config: Union[PathLike, Mapping[str, Any]],
    data: Optional[Dataset] = None,
    set: Union[None, Mapping[str, Any], Sequence[str]] = None,
    fold: Optional[int] = None,
    seed: Optional[int] = None,
    out: Optional[PathLike] = None,
    resume: bool = False,
    progress: bool = True,
) -> "Run":
    """Trains one model on one fold: ``odegrud train --config CONFIG [--set K=V]... [--fold F]
    [--seed S] [--out DIR] [--resume]``.

    ``config`` is a YAML file (configs/) or a dict of the same sections; ``data`` a
    :class:`Dataset` the config should read instead of its own ``data`` source; ``set``
    overrides as ``{"optimizer.lr": 5e-4}`` or ``["optimizer.lr=5e-4"]``. The run folder is
    ``<out or output.dir>/<run name>``, as on the command line, and holds the same files.

    The GIL is released while Rust trains. Progress: a tqdm bar over batches when tqdm is
    installed, else a log line per epoch on the ``odegrud`` logger. Ctrl-C stops after the
    batch under way and raises :class:`TrainingInterrupted`; ``resume=True`` continues the run.

    Raises ConfigError (the config or an override), DataError (the data), TrainingError
    (the run folder cannot start or resume; training failed).
    """
    overrides = _overrides(set)
    if data is not None:
        overrides = data.overrides() + overrides
    if fold is not None:
        overrides.append(f"training.fold={fold}")
    if seed is not None:
        overrides.append(f"training.seed={seed}")
    if out is not None:
        overrides.append(f"output.dir={out}")
    session = _odegrud.TrainSession(str(_config_file(config)), overrides, resume)
    run_dir = Path(session.run_dir)
    bar = _Progress(progress, run_dir.name, session.epochs)
    try:
        summary = session.train(bar)
    except _odegrud.TrainingStopped as stopped:
        raise TrainingInterrupted(run_dir, stopped.args[1]) from None
    finally:
        bar.close()
    return Run(run_dir, json.loads(summary))


class Run:
    """A finished run folder (``odegrud train``'s output)."""

    def __init__(self, dir: PathLike, summary: Optional[Dict[str, Any]] = None):
        self.dir = Path(dir)
        if summary is None:
            path = self.dir / "summary.json"
            if not path.exists():
                raise _odegrud.ModelError(f"{self.dir} holds no summary.json: it is not a finished run folder")
            summary = json.loads(path.read_text())
        #: ``summary.json``: the test-fold metrics, best epoch, timings, provenance.
        self.summary: Dict[str, Any] = summary

    def __repr__(self) -> str:
        test = self.summary.get("test", {})
        return f"Run({str(self.dir)!r}, model={self.summary.get('model')!r}, test AUROC={test.get('mean_auroc')})"

    @property
    def history(self) -> List[Dict[str, Any]]:
        """One record per epoch (``metrics.jsonl``)."""
        return _epochs_in(self.dir)

    def evaluate(
        self,
        records: Optional[PathLike] = None,
        outcomes: Optional[PathLike] = None,
        exclude_trained: bool = False,
        bootstrap: int = 1000,
    ) -> Dict[str, Any]:
        """``odegrud evaluate --run DIR --json``: the test fold, or every record of another
        set (``records`` and ``outcomes``); the same dict as the CLI's JSON."""
        return _evaluate_json([self.dir], records, outcomes, exclude_trained, bootstrap)

    def export(self, path: PathLike) -> "Model":
        """``odegrud export``: the best model as one self-contained file, loaded."""
        from ._model import load

        _odegrud.export(str(self.dir), str(path))
        return load(path)


def evaluate_ensemble(
    runs: Sequence[Any],
    records: Optional[PathLike] = None,
    outcomes: Optional[PathLike] = None,
    exclude_trained: bool = False,
    bootstrap: int = 1000,
) -> Dict[str, Any]:
    """``odegrud evaluate --run A --run B ... --json``: the mean of several runs' probabilities
    (``Run`` objects or run folders) scored on the records they share: a fold's seeds on its
    test fold, or any runs on another set (``records`` and ``outcomes``)."""
    return _evaluate_json([getattr(r, "dir", r) for r in runs], records, outcomes, exclude_trained, bootstrap)


def _evaluate_json(
    dirs: Sequence[PathLike],
    records: Optional[PathLike],
    outcomes: Optional[PathLike],
    exclude_trained: bool,
    bootstrap: int,
) -> Dict[str, Any]:
    """``odegrud evaluate --run D... --json`` of the run folders ``dirs``, parsed."""
    text = _odegrud.evaluate(
        [str(d) for d in dirs],
        None if records is None else str(records),
        None if outcomes is None else str(outcomes),
        exclude_trained,
        bootstrap,
    )
    return json.loads(text)
