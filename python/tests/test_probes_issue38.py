"""Issue 38's probes of the Python package: the cases that raised a bare IndexError,
ValueError, TypeError or OverflowError, that lost a race between two threads, or that
could not fit again. Each must now be a documented odegrud exception with a message
(docs/python.md, "Errors"), or work. The cases that were already right are listed in
docs/bad_input.md ("The Python package") with the tests that cover them."""

from __future__ import annotations

import json
import subprocess
import sys
import threading

import numpy as np
import pandas as pd
import pytest

import odegrud
from conftest import ROOT, tiny_grud_config


def arrays(n=60, t=4, d=2, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, t, d))
    y = (np.arange(n) % 2).astype(float)
    X[:, :, 0] += y[:, None]
    return X, y


def frames(n=40):
    ids = np.arange(1, n + 1)
    obs = pd.DataFrame({"id": np.repeat(ids, 2), "time": np.tile([0.5, 3.0], n), "variable": ["a", "b"] * n, "value": np.arange(2.0 * n)})
    return obs, pd.DataFrame({"id": ids, "y": ids % 2})


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    X, y = arrays()
    return odegrud.Classifier("grud", hidden=4, epochs=1, out=str(tmp_path_factory.mktemp("fitted"))).fit(X, y)


# --- Classifier: arrays of the wrong shape or dtype, labels that are not 0/1 ---------------


def test_fit_on_arrays_of_the_wrong_shape_is_a_data_error_naming_the_shape(tmp_path):
    """Was: IndexError (tuple index out of range) for 2-d, 1-d, 0-d X and for None."""
    X, y = arrays()
    clf = odegrud.Classifier("grud", epochs=1, out=str(tmp_path))
    with pytest.raises(odegrud.DataError, match=r"X must have 3 dimensions \(samples, time steps, channels\), not shape \(60, 4\)"):
        clf.fit(X[:, :, 0], y)
    with pytest.raises(odegrud.DataError, match=r"not shape \(60,\)"):
        clf.fit(X[:, 0, 0], y)
    with pytest.raises(odegrud.DataError, match=r"not shape \(\)"):
        clf.fit(3.0, y)
    with pytest.raises(odegrud.DataError, match=r"X is None"):
        clf.fit(None, y)


def test_predict_on_arrays_of_the_wrong_shape_is_a_data_error(fitted):
    """Was: numpy's AxisError (axis 2 is out of bounds)."""
    X, _ = arrays()
    with pytest.raises(odegrud.DataError, match=r"X must have 3 dimensions .*not shape \(60, 4\)"):
        fitted.predict_proba(X[:, :, 0])
    with pytest.raises(odegrud.DataError, match=r"X must have 3 dimensions"):
        fitted.predict(X[0, 0])


def test_arrays_that_do_not_hold_real_numbers_are_a_data_error(tmp_path, fitted):
    """Was: ValueError (could not convert string to float; inhomogeneous shape), or complex
    numbers taken silently without their imaginary part."""
    X, y = arrays()
    clf = odegrud.Classifier("grud", epochs=1, out=str(tmp_path))
    with pytest.raises(odegrud.DataError, match=r"X must hold numbers .*'x'"):
        clf.fit(np.full(X.shape, "x"), y)
    with pytest.raises(odegrud.DataError, match=r"X holds complex numbers"):
        clf.fit(X + 1j, y)
    with pytest.raises(odegrud.DataError, match=r"X is not a rectangular array"):
        clf.fit([[[1.0]], [[1.0], [2.0]]], [0, 1])
    with pytest.raises(odegrud.DataError, match=r"y must hold numbers .*'no'"):
        clf.fit(X, np.where(y == 1, "yes", "no"))
    with pytest.raises(odegrud.DataError, match=r"times must hold numbers"):
        clf.fit(X, y, times=np.array(["a"] * X.shape[1]))
    with pytest.raises(odegrud.DataError, match=r"X must hold numbers"):
        fitted.predict_proba(np.full(X.shape, "x"))


def test_labels_that_are_not_0_or_1_are_a_data_error_naming_the_sample(tmp_path):
    """Was: the reader's error on the outcomes file the package wrote ("outcomes.csv line 4,
    column "y": label "2.0" ..."): now it names y, the sample and the values found."""
    X, _ = arrays()
    clf = odegrud.Classifier("grud", epochs=1, out=str(tmp_path))
    with pytest.raises(odegrud.DataError, match=r"y must be 0 or 1 \(NaN for a missing label\): sample 2 is 2(\.0)?; y holds 0, 1, 2"):
        clf.fit(X, np.arange(len(X)) % 3)
    with pytest.raises(odegrud.DataError, match=r"y must be 0 or 1 .*sample 0 is -1"):
        clf.fit(X, np.where(np.arange(len(X)) % 2 == 1, 1, -1))


def test_repeated_channel_names_and_samples_without_values_are_data_errors(tmp_path):
    """Was: ValueError (Categorical categories must be unique); a sample with nothing observed
    was the reader's "outcomes.csv line 2 ... unknown id 0" on files the user never wrote."""
    X, y = arrays()
    clf = odegrud.Classifier("grud", epochs=1, out=str(tmp_path))
    with pytest.raises(odegrud.DataError, match=r"channel_names: 'a' is given twice"):
        clf.fit(X, y, channel_names=["a", "a"])
    X2 = X.copy()
    X2[[0, 7]] = np.nan
    with pytest.raises(odegrud.DataError, match=r"sample\(s\) \[0, 7\] of X have no observed value at all"):
        clf.fit(X2, y)


# --- Dataset.from_long: frames and cards of the wrong kind --------------------------------


def test_a_card_that_is_not_a_dict_of_plain_values_is_a_data_error(tmp_path):
    """Was: ValueError (dictionary update sequence) or TypeError (not JSON serializable)."""
    obs, outcomes = frames()
    with pytest.raises(odegrud.DataError, match=r"card must be a dict .*not list"):
        odegrud.Dataset.from_long(obs, outcomes, card=["labels"], path=tmp_path / "a")
    with pytest.raises(odegrud.DataError, match=r"card\['columns'\] must be a dict .*not list"):
        odegrud.Dataset.from_long(obs, outcomes, card={"columns": ["id"]}, path=tmp_path / "b")
    with pytest.raises(odegrud.DataError, match=r"card\['name'\]: .*object is not JSON serializable"):
        odegrud.Dataset.from_long(obs, outcomes, card={"name": object()}, path=tmp_path / "c")


def test_a_path_that_is_a_file_is_a_data_error(tmp_path):
    """Was: FileExistsError."""
    obs, outcomes = frames()
    (tmp_path / "file").write_text("x")
    with pytest.raises(odegrud.DataError, match=r"path .*file.*cannot hold the dataset"):
        odegrud.Dataset.from_long(obs, outcomes, path=tmp_path / "file")


def test_repeated_or_nested_column_names_are_a_data_error(tmp_path):
    """Was: AttributeError ('DataFrame' object has no attribute 'dtype') for a repeated
    column, TypeError for MultiIndex columns."""
    obs, outcomes = frames()
    with pytest.raises(odegrud.DataError, match=r"observations has the column 'value' twice"):
        odegrud.Dataset.from_long(pd.concat([obs, obs[["value"]]], axis=1), outcomes, path=tmp_path / "a")
    nested = obs.copy()
    nested.columns = pd.MultiIndex.from_tuples([(c, "x") for c in obs.columns])
    with pytest.raises(odegrud.DataError, match=r"observations has MultiIndex columns"):
        odegrud.Dataset.from_long(nested, outcomes, path=tmp_path / "b")


def test_complex_values_and_infinite_times_are_data_errors(tmp_path):
    """Was: complex values read without their imaginary part (a ComplexWarning only); an
    infinite time an OverflowError (cannot convert float infinity to integer)."""
    obs, outcomes = frames()
    with pytest.raises(odegrud.DataError, match=r"observations column 'value' has dtype complex128: it must hold real numbers"):
        odegrud.Dataset.from_long(obs.assign(value=obs["value"] + 1j), outcomes, path=tmp_path / "a")
    t = obs.copy()
    t.loc[5, "time"] = np.inf
    with pytest.raises(odegrud.DataError, match=r"(?s)observations.csv line 7, column \"time\".*row 5, index 5"):
        odegrud.Dataset.from_long(t, outcomes, path=tmp_path / "b")


def test_an_id_beyond_int64_is_named_with_its_own_value(tmp_path):
    """Was: cast to int64 with a RuntimeWarning, and the reader then named the id
    -9223372036854775808, a number the frame does not hold."""
    obs, outcomes = frames()
    big = obs.copy()
    big["id"] = big["id"].astype(np.uint64)
    big.loc[3, "id"] = np.uint64(2**63 + 5)
    with pytest.raises(odegrud.DataError, match=r"observations row 3 \(index 3\), column 'id': 9223372036854775813 is not a whole number from 0 to 4294967295"):
        odegrud.Dataset.from_long(big, outcomes, path=tmp_path)


def test_a_bad_label_names_the_row_of_the_outcomes_frame(tmp_path):
    """The reader's error on outcomes.csv (a label 2) now says which row of the frame that is,
    as it did for the observations frame."""
    obs, outcomes = frames()
    outcomes.index = [f"r{i}" for i in range(len(outcomes))]
    outcomes.iloc[4, 1] = 2
    with pytest.raises(odegrud.DataError, match=r"(?s)outcomes.csv line 6, column \"y\": label \"2(\.0)?\".*line 6 of outcomes.csv is row 4, index 'r4', of the outcomes frame"):
        odegrud.Dataset.from_long(obs, outcomes, path=tmp_path)


def test_boolean_label_columns_read_as_0_and_1(tmp_path):
    """Was: "outcomes column 'y' has dtype bool: it must hold numbers"."""
    obs, outcomes = frames()
    as_bool = outcomes.assign(y=outcomes["y"].astype(bool))
    a = odegrud.Dataset.from_long(obs, as_bool, path=tmp_path / "bool")
    b = odegrud.Dataset.from_long(obs, outcomes, path=tmp_path / "int")
    assert (tmp_path / "bool" / "outcomes.csv").read_text() == (tmp_path / "int" / "outcomes.csv").read_text()
    nullable = outcomes.assign(y=outcomes["y"].astype(bool).astype("boolean"))
    odegrud.Dataset.from_long(obs, nullable, path=tmp_path / "nullable")
    assert (tmp_path / "nullable" / "outcomes.csv").read_text() == (tmp_path / "int" / "outcomes.csv").read_text()
    del a, b
    with pytest.raises(odegrud.DataError, match=r"observations column 'id' has dtype bool"):
        odegrud.Dataset.from_long(obs.assign(id=obs["id"] > 0), outcomes, path=tmp_path / "boolid")


# --- Two threads at once -------------------------------------------------------------------


def test_two_threads_writing_the_same_dataset_at_once_both_read_it(tmp_path):
    """Was: one thread read the card or a table while the other rewrote it ("dataset card
    ...: unexpected end of input at line 1, column 1"): from_long of the same frames in two
    threads (as two Classifier.fit on the same arrays) lands in one folder."""
    rng = np.random.default_rng(0)
    n = 3000
    obs = pd.DataFrame({"id": np.repeat(np.arange(n), 4), "time": np.tile([0.5, 1.0, 2.0, 3.0], n), "variable": ["a", "b"] * (2 * n), "value": rng.normal(size=4 * n)})
    outcomes = pd.DataFrame({"id": np.arange(n), "y": np.arange(n) % 2})
    for round in range(3):
        errors, results = [], []
        start = threading.Barrier(4)

        def read():
            start.wait()
            try:
                results.append(odegrud.Dataset.from_long(obs, outcomes, path=tmp_path / "shared").records)
            except Exception as e:  # noqa: BLE001 -- the test reports every failure
                errors.append(e)

        threads = [threading.Thread(target=read) for _ in range(4)]
        [t.start() for t in threads]
        [t.join(timeout=300) for t in threads]
        assert not errors, f"round {round}: {errors}"
        assert results == [n] * 4
    assert not [p.name for p in (tmp_path / "shared").iterdir() if ".tmp" in p.name]


def test_two_threads_training_into_one_output_folder_share_its_cache(tmp_path, synthetic_card):
    """Was: both wrote the data cache through one temporary file (its name is the process id),
    and one or both failed ("writing HDF5 cache ...: unable to truncate a file which is
    already open", "No such file or directory")."""
    cfg = tiny_grud_config(tmp_path, synthetic_card, epochs=1)
    errors, runs = [], []
    start = threading.Barrier(3)

    def fit(i):
        start.wait()
        try:
            runs.append(odegrud.train(cfg, set={"output.run_name": f"thread{i}"}, out=tmp_path / "runs", progress=False))
        except Exception as e:  # noqa: BLE001
            errors.append(e)

    threads = [threading.Thread(target=fit, args=(i,)) for i in range(3)]
    [t.start() for t in threads]
    [t.join(timeout=600) for t in threads]
    assert not errors, errors
    assert len({json.dumps(r.summary["test"], sort_keys=True) for r in runs}) == 1, "the same config gives the same result"


def test_two_classifiers_fitting_at_once_into_one_out_folder(tmp_path):
    """Was: a DataError from the cache race, or a TrainingError, as both fits wanted one run folder."""
    X, y = arrays(n=80)
    errors, fits = [], []
    start = threading.Barrier(2)

    def fit():
        start.wait()
        try:
            fits.append(odegrud.Classifier("grud", hidden=4, epochs=1, out=str(tmp_path)).fit(X, y))
        except Exception as e:  # noqa: BLE001
            errors.append(e)

    threads = [threading.Thread(target=fit) for _ in range(2)]
    [t.start() for t in threads]
    [t.join(timeout=600) for t in threads]
    assert not errors, errors
    assert fits[0].run_.dir != fits[1].run_.dir
    assert np.array_equal(fits[0].predict_proba(X), fits[1].predict_proba(X))


# --- Fitting again: after a fit, after Ctrl-C -----------------------------------------------


def test_a_classifier_fits_again_into_the_same_out_folder(tmp_path):
    """Was: TrainingError "run folder ... already holds a checkpoint: pass --resume" on the
    second fit (scikit-learn refits, and GridSearchCV's clones share `out`)."""
    X, y = arrays()
    est = odegrud.Classifier("grud", hidden=4, epochs=1, out=str(tmp_path))
    first = est.fit(X, y).run_.dir
    second = est.fit(X, y).run_.dir
    assert first != second and first.parent == second.parent == tmp_path
    assert (second / "summary.json").is_file()


INTERRUPTED_FIT = """
import os, signal, sys, threading, time
from pathlib import Path
import numpy as np, odegrud

out = Path(sys.argv[1])
rng = np.random.default_rng(0)
X = rng.normal(size=(600, 24, 3)); y = (np.arange(600) % 2).astype(float); X[:, :, 0] += y[:, None]

def interrupt_after_an_epoch():
    while not any(p.stat().st_size > 0 for p in out.glob("*/metrics.jsonl")):
        time.sleep(0.02)
    os.kill(os.getpid(), signal.SIGINT)

threading.Thread(target=interrupt_after_an_epoch, daemon=True).start()
est = odegrud.Classifier("grud", hidden=16, epochs=500, patience=500, out=str(out))
try:
    est.fit(X, y)
    print("FINISHED")
except odegrud.TrainingInterrupted as e:
    print("INTERRUPTED", e.epochs_done, flush=True)
est.set_params(epochs=2)
est.fit(X, y)
print("REFITTED", est.run_.dir.name, est.predict_proba(X).shape)
"""


def test_ctrl_c_during_fit_then_fit_again_in_the_same_process(tmp_path):
    """Ctrl-C (SIGINT) during Classifier.fit raises TrainingInterrupted; fit then starts a new
    run (was: TrainingError, the interrupted run's folder holding a checkpoint)."""
    out = tmp_path / "out"
    out.mkdir()
    done = subprocess.run([sys.executable, "-c", INTERRUPTED_FIT, str(out)], capture_output=True, text=True, cwd=ROOT, timeout=540)
    assert done.returncode == 0, done.stderr[-3000:]
    lines = done.stdout.splitlines()
    assert lines[0].startswith("INTERRUPTED"), done.stdout
    assert lines[1].startswith("REFITTED") and lines[1].endswith("(600, 2)"), done.stdout
