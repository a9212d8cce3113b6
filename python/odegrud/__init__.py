"""odegrud from Python: GRU-D and neural-ODE classifiers for irregularly sampled clinical
time series, calling the same Rust code as the ``odegrud`` command line.

>>> import odegrud
>>> ds = odegrud.Dataset.from_card("datasets/synthetic/synthetic.card.yaml")
>>> run = odegrud.train("configs/synthetic/grud.yaml", data=ds, fold=0, seed=0, out="checkpoints")
>>> run.evaluate()["auroc"]                  # odegrud evaluate --json
>>> model = run.export("grud.safetensors")   # odegrud export
>>> model.predict_proba(observations_df)     # odegrud predict

See docs/python.md.
"""

from ._odegrud import (
    ConfigError,
    DataError,
    EvaluationError,
    ModelError,
    OdegrudError,
    PredictionError,
    TrainingError,
)
from ._odegrud import version as _rust_version
from ._dataset import Dataset
from ._model import Model, export_ensemble, load
from ._train import Run, TrainingInterrupted, evaluate_ensemble, train
from .classifier import Classifier

__version__ = _rust_version()

__all__ = [
    "Classifier",
    "ConfigError",
    "DataError",
    "Dataset",
    "EvaluationError",
    "Model",
    "ModelError",
    "OdegrudError",
    "PredictionError",
    "Run",
    "TrainingError",
    "TrainingInterrupted",
    "evaluate_ensemble",
    "export_ensemble",
    "load",
    "train",
]
